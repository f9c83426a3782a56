"""The sequential features: shape, alignment with the table, gaps, cache and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from topicutils.data import sequences as sequences_module
from topicutils.data.dataset import DatasetError, load_utterances
from topicutils.data.features import SEQUENCE_SIGNALS
from topicutils.data.sequences import load_sequences
from topicutils.report.describe import stamp_offsets

from conftest import SMALL_SESSIONS, json_of


@pytest.fixture(scope="module")
def utterances(real_data):
    return load_utterances(real_data)


def test_shape_and_row_alignment(real_data, utterances):
    seq = load_sequences(utterances, real_data)
    assert seq.values.shape == (len(utterances), 17, len(SEQUENCE_SIGNALS)) == (2613, 17, 47)
    assert (seq.keys.to_numpy() == utterances[["session", "utterance"]].to_numpy()).all()
    # acoustic samples run from 2 s before to 2 s after the utterance's end at 4 Hz; the
    # Kinect's are stamped about 0.5 s earlier (see stamp_offsets)
    offsets = stamp_offsets(seq, utterances)
    np.testing.assert_allclose(offsets["acoustic"], np.arange(-2, 2.01, 0.25), atol=0.02)
    np.testing.assert_allclose(offsets["kinect"], np.arange(-2.5, 1.51, 0.25), atol=0.02)


def test_a_subset_in_any_order_gets_its_own_rows(real_data, utterances):
    full = load_sequences(utterances, real_data)
    subset = utterances.sample(50, random_state=0)
    part = load_sequences(subset, real_data)
    np.testing.assert_array_equal(part.values, full.values[subset.index.to_numpy()])


def test_known_gaps_are_kept_as_nan(real_data, utterances):
    seq = load_sequences(utterances, real_data)
    incomplete = utterances[~seq.complete]
    assert len(incomplete) == 2
    assert set(incomplete["session"]) == {"2022-06-30_11-13-24", "2022-08-09_15-35-15"}


def test_second_load_reads_the_cache(small_data, monkeypatch):
    table = load_utterances(small_data)
    first = load_sequences(table, small_data)
    monkeypatch.setattr(sequences_module, "read_sequence_file", lambda path: pytest.fail("parsed again"))
    np.testing.assert_array_equal(load_sequences(table, small_data).values, first.values)


def test_an_edited_file_invalidates_the_cache(small_data):
    table = load_utterances(small_data)
    load_sequences(table, small_data)
    _edit_json(small_data, lambda entries: entries[0].__setitem__("acoustic_energy_max", [1.0] * 17))
    assert (load_sequences(table, small_data).values[0, :, SEQUENCE_SIGNALS.index("acoustic_energy_max")] == 1).all()


def _edit_json(root, edit):
    path = json_of(root)
    entries = json.loads(path.read_text())
    edit(entries)
    path.write_text(json.dumps(entries))
    return path


def test_swapped_entries_are_caught_by_their_timestamps(small_data):
    path = _edit_json(small_data, lambda e: e.__setitem__(slice(3, 5), [e[4], e[3]]))
    with pytest.raises(DatasetError, match=rf"{path.name}, entry 3 does not match line 5"):
        load_sequences(load_utterances(small_data), small_data)


def test_a_missing_entry_is_caught(small_data):
    path = _edit_json(small_data, lambda e: e.pop())
    with pytest.raises(DatasetError, match=rf"{path.name} has \d+ entries but .* has \d+ rows"):
        load_sequences(load_utterances(small_data), small_data)


def test_wrong_length_array_names_entry_and_key(small_data):
    path = _edit_json(small_data, lambda e: e[2].__setitem__("kinect_spine_y_speaker", [0.0] * 16))
    with pytest.raises(DatasetError, match=rf"{path.name}, entry 2, key 'kinect_spine_y_speaker': 16 samples"):
        load_sequences(load_utterances(small_data), small_data)


def test_missing_required_key_is_named(small_data):
    path = _edit_json(small_data, lambda e: e[1].pop("acoustic_pitch_mean"))
    with pytest.raises(DatasetError, match=rf"{path.name}, entry 1: missing key\(s\) \['acoustic_pitch_mean'\]"):
        load_sequences(load_utterances(small_data), small_data)


def test_null_array_becomes_nan_and_flags_the_row(small_data):
    _edit_json(small_data, lambda e: e[5].__setitem__("acoustic_pitch_max", None))
    table = load_utterances(small_data)
    seq = load_sequences(table, small_data)
    row = int(np.flatnonzero((table["session"] == SMALL_SESSIONS[0]) & (table["utterance"] == 5))[0])
    assert np.isnan(seq.values[row, :, SEQUENCE_SIGNALS.index("acoustic_pitch_max")]).all()
    assert not seq.complete[row]


def test_table_from_another_folder_is_refused(small_data):
    table = load_utterances(small_data)
    table.loc[0, "end"] += 5
    with pytest.raises(DatasetError, match="end time differs"):
        load_sequences(table, small_data)
