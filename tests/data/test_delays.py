"""Deciding sooner: the after features rebuilt from the 4 Hz samples heard by the delay."""

import dataclasses

import numpy as np
import pytest

from topicutils.data.dataset import load_utterances
from topicutils.data.delays import AFTER_COLUMNS, at_delay, rebuild_agreement, rebuilt_after, statistic
from topicutils.data.features import FEATURE_COLUMNS, SEQUENCE_OFFSETS
from topicutils.data.sequences import load_sequences


@pytest.fixture(scope="module")
def data(real_data):
    utterances = load_utterances(real_data)
    return utterances, load_sequences(utterances, real_data)


@pytest.mark.parametrize("delay", [0.5, 1.0, 1.5])
def test_a_sample_after_the_delay_moves_nothing_and_one_before_it_does(data, delay):
    _, sequences = data
    offsets = np.asarray(SEQUENCE_OFFSETS)
    later = sequences.values.copy()
    later[:, offsets > delay] = np.random.default_rng(0).normal(size=later[:, offsets > delay].shape)
    before = rebuilt_after(sequences, delay)
    np.testing.assert_array_equal(rebuilt_after(dataclasses.replace(sequences, values=later), delay), before)
    heard = sequences.values.copy()
    heard[:, offsets == delay] += 10.0
    assert not np.allclose(rebuilt_after(dataclasses.replace(sequences, values=heard), delay), before, equal_nan=True)


def test_at_once_nothing_after_the_end_is_heard_and_at_a_quarter_second_one_sample(data):
    _, sequences = data
    assert rebuilt_after(sequences, 0.0).isna().all().all()
    quarter = rebuilt_after(sequences, 0.25)
    grads = [c for c in AFTER_COLUMNS if statistic(c) == "std"]
    assert (quarter[grads].dropna() == 0).all().all()  # one sample has no spread


def test_at_two_seconds_the_rebuild_tracks_the_datasets_after_features(data):
    utterances, sequences = data
    agreement = rebuild_agreement(utterances, sequences).set_index("feature")
    positions = [c for c in agreement.index if c.startswith("kinect_") and "_grad" not in c and "spine_x" not in c]
    assert (agreement.loc[positions, "correlation"] > 0.98).all()
    assert agreement.loc["acoustic_energy_mean_after", "correlation"] > 0.95
    assert agreement.loc["acoustic_energy_min_after", "equal_share"] > 0.7  # the minimum is often the same sample
    assert (agreement["correlation"] > 0.55).all()


def test_only_the_after_features_change_with_the_delay(data):
    utterances, sequences = data
    table = at_delay(utterances, sequences, 1.0)
    before = [c for c in FEATURE_COLUMNS if c not in AFTER_COLUMNS]
    assert table[before].equals(utterances[before]) and not table[list(AFTER_COLUMNS)].equals(
        utterances[list(AFTER_COLUMNS)])
    with pytest.raises(ValueError, match="delay"):
        rebuilt_after(sequences, 3.0)
    with pytest.raises(ValueError, match="not an after feature"):
        statistic("acoustic_duration")


def test_the_sequences_heard_by_a_delay_miss_the_later_samples(data):
    from topicutils.data.delays import heard_sequences

    _, sequences = data
    heard = heard_sequences(sequences, 1.0)
    offsets = np.asarray(SEQUENCE_OFFSETS)
    assert np.isnan(heard.values[:, offsets > 1.0]).all()
    np.testing.assert_array_equal(heard.values[:, offsets <= 1.0], sequences.values[:, offsets <= 1.0])
