"""The loader on the real data, and every kind of bad input on damaged copies of it."""

from __future__ import annotations

import logging

import pandas as pd
import pytest

from topicutils.data.dataset import (
    PAPER_EXCLUDED_SESSIONS,
    PAPER_VARIANT,
    DatasetError,
    load_utterances,
    read_session,
    session_ids,
)
from topicutils.data.features import FEATURE_COLUMNS, LABELS, UTTERANCE_INFO

from conftest import SMALL_SESSIONS, csv_of, json_of


@pytest.fixture(scope="module")
def utterances(real_data):
    return load_utterances(real_data)


def test_the_public_data_has_its_known_size(utterances):
    assert utterances["session"].nunique() == 26
    assert len(utterances) == 2613  # 2,615 rows less the two unlabelled first utterances
    sessions = utterances.groupby("session")["group_size"].first().value_counts()
    assert sessions.to_dict() == {2: 16, 3: 10}


def test_label_is_an_ordered_categorical_of_the_three_classes(utterances):
    assert list(utterances["label"].cat.categories) == list(LABELS)
    assert utterances["label"].cat.ordered
    assert utterances["label"].notna().all()
    assert (utterances["label"] == "needed").gt(utterances["label"] == "appropriate").sum() > 0
    assert pd.Series(LABELS, dtype=utterances["label"].dtype).is_monotonic_increasing


def test_group_size_and_participant_come_from_the_speaker_ids(utterances):
    three = utterances.groupby("session")["active"].max().eq(2)
    assert (utterances["group_size"] == utterances["session"].map(three).map({True: 3, False: 2})).all()
    assert (utterances["participant"] == utterances["session"] + "/" + utterances["active"].astype(str)).all()


def test_features_and_utterance_info_are_disjoint(utterances):
    assert len(FEATURE_COLUMNS) == 88
    assert not set(FEATURE_COLUMNS) & set(UTTERANCE_INFO)
    assert set(FEATURE_COLUMNS) | set(UTTERANCE_INFO) <= set(utterances.columns)


def test_paper_variant_matches_the_papers_three_person_count(real_data, caplog):
    with caplog.at_level(logging.INFO, logger="topicutils.data.dataset"):
        paper = load_utterances(real_data, **PAPER_VARIANT)
    assert not paper["session"].isin(PAPER_EXCLUDED_SESSIONS).any()
    assert (paper.groupby("group_size").size() == pd.Series({2: 1530, 3: 930})).all()
    assert not paper[list(FEATURE_COLUMNS)].isna().any().any()
    assert "excluded 1 session(s)" in caplog.text and "dropped 1 labelled row(s)" in caplog.text


def test_unlabelled_rows_are_kept_only_on_request(real_data):
    everything = load_utterances(real_data, include_unlabelled=True)
    assert len(everything) == 2615
    assert (everything.loc[everything["label"].isna(), "annotation"] == "none").all()


def test_loading_is_deterministic(real_data, utterances):
    pd.testing.assert_frame_equal(load_utterances(real_data), utterances)


def test_unknown_excluded_session_is_an_error(small_data):
    with pytest.raises(DatasetError, match="not-a-session"):
        load_utterances(small_data, exclude_sessions=("not-a-session",))


def _edit_csv(root, edit):
    path = csv_of(root)
    table = edit(pd.read_csv(path, dtype=str, keep_default_na=False))
    table.to_csv(path, index=False)
    return path


def _set(table, row, column, value):
    table.loc[row, column] = value
    return table


def test_missing_json_names_the_file(small_data):
    json_of(small_data).unlink()
    with pytest.raises(DatasetError, match=f"missing file.*{SMALL_SESSIONS[0]}_features_sequential.json"):
        session_ids(small_data)


def test_missing_csv_names_the_file(small_data):
    csv_of(small_data).unlink()
    with pytest.raises(DatasetError, match=f"missing file.*{SMALL_SESSIONS[0]}_features_aggregated.csv"):
        load_utterances(small_data)


def test_missing_column_is_named(small_data):
    path = _edit_csv(small_data, lambda t: t.drop(columns="acoustic_pitch_max_before"))
    with pytest.raises(DatasetError, match=rf"{path.name}.*missing \['acoustic_pitch_max_before'\]"):
        load_utterances(small_data)


def test_extra_column_is_named(small_data):
    path = _edit_csv(small_data, lambda t: t.assign(transcript="hello"))
    with pytest.raises(DatasetError, match=rf"{path.name}.*unexpected \['transcript'\]"):
        load_utterances(small_data)


def test_unknown_label_names_file_line_and_value(small_data):
    path = _edit_csv(small_data, lambda t: _set(t, 4, "annotation", "maybe"))
    with pytest.raises(DatasetError, match=rf"{path.name}, line 6, column 'annotation': unknown label 'maybe'"):
        load_utterances(small_data)


def test_non_numeric_cell_names_file_line_and_column(small_data):
    path = _edit_csv(small_data, lambda t: _set(t, 2, "acoustic_energy_max_before", "loud"))
    with pytest.raises(DatasetError, match=rf"{path.name}, line 4, column 'acoustic_energy_max_before': 'loud' is not a number"):
        load_utterances(small_data)


@pytest.mark.parametrize("value", ["inf", "-inf", "Infinity"])
def test_an_infinite_cell_names_file_line_and_column(small_data, value):
    path = _edit_csv(small_data, lambda t: _set(t, 3, "kinect_head_to_robot_speaker_after", value))
    with pytest.raises(DatasetError, match=rf"{path.name}, line 5, column 'kinect_head_to_robot_speaker_after': "
                                           rf"'{value}' is not a finite number"):
        load_utterances(small_data)


@pytest.mark.parametrize("start, end", [("start", "end"), ("start_0", "end_0")])
def test_an_utterance_that_ends_before_it_starts_is_named(small_data, start, end):
    path = _edit_csv(small_data, lambda t: _set(t, 5, end, str(float(t.at[5, start]) - 1.5)))
    with pytest.raises(DatasetError, match=rf"{path.name}, line 7, column '{end}': the utterance ends .* before it starts"):
        load_utterances(small_data)


@pytest.mark.parametrize("column", ["acoustic_duration", "duration_pause", "amount_speech"])
def test_a_negative_length_of_time_is_named(small_data, column):
    path = _edit_csv(small_data, lambda t: _set(t, 2, column, "-0.25"))
    with pytest.raises(DatasetError, match=rf"{path.name}, line 4, column '{column}': -0.25 is negative"):
        load_utterances(small_data)


def test_an_empty_file_is_named(small_data):
    path = csv_of(small_data)
    path.write_text("")
    with pytest.raises(DatasetError, match=rf"{path.name}: the file is empty"):
        read_session(path)


def test_unknown_speaker_id_is_named(small_data):
    _edit_csv(small_data, lambda t: _set(t, 0, "active", "7"))
    with pytest.raises(DatasetError, match="line 2, column 'active': speaker id 7 is"):
        load_utterances(small_data)


def test_unreadable_file_is_named(small_data):
    path = csv_of(small_data)
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DatasetError, match=path.name):
        read_session(path)


def test_empty_cells_stay_missing_and_nothing_is_dropped_silently(small_data):
    _edit_csv(small_data, lambda t: _set(t, 3, "kinect_head_to_robot_speaker_before", ""))
    table = load_utterances(small_data)
    row = table[(table["session"] == SMALL_SESSIONS[0]) & (table["utterance"] == 3)]
    assert len(row) == 1 and row["kinect_head_to_robot_speaker_before"].isna().all()
