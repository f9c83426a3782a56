import numpy as np
import pandas as pd
import pytest

from topicutils.data.features import SEQUENCE_SIGNALS
from topicutils.data.sequences import wide_sequences
from topicutils.experiments.runner import Cell, ExperimentRunner
from topicutils.protocol.splits import PaperSplit
from topicutils.studies.importance import (
    before_after_share,
    mean_abs,
    ranking_agreement,
    recurrent_shap,
    selection_stability,
    time_profile,
    tree_shap,
)

from conftest import synthetic_utterances


@pytest.fixture(scope="module")
def runner():
    table = synthetic_utterances(signal=3.0)
    rng = np.random.default_rng(0)
    values = rng.normal(size=(len(table), 17, len(SEQUENCE_SIGNALS)))
    values[:, 12:, SEQUENCE_SIGNALS.index("acoustic_energy_max")] += 3.0 * table["label"].cat.codes.to_numpy()[:, None]
    return ExperimentRunner(table, PaperSplit(n_repeats=1, min_holdout_per_class=3), quick=True, n_select=1, cv=3,
                            n_jobs=1, use_cache=False, sequences=wide_sequences(values, SEQUENCE_SIGNALS))


def test_tree_shap_adds_up_to_the_forests_probabilities_and_finds_the_planted_feature(runner):
    forest = runner.fitted(Cell("all", 0, "RF"), "three_class").members[0]
    view, X, _ = runner.task_data("all", 0, "three_class", runner.columns("all"))
    rows = X.iloc[view.evaluate["test"]]
    values, prepared, expected = tree_shap(forest, rows)
    assert values.shape == (len(rows), 88, 3)
    np.testing.assert_allclose(values.sum(axis=1) + expected, forest[-1].predict_proba(prepared.to_numpy()), atol=1e-8)
    importance = mean_abs(values, prepared.columns, forest[-1].classes_)
    assert importance.index[0] == "acoustic_energy_max_before"
    agreement = ranking_agreement(importance, ["acoustic_energy_max_before", "not-a-feature"])
    assert agreement["SHAP rank"].tolist() == [1, -1]


def test_recurrent_shap_spreads_over_time_where_the_signal_is(runner):
    gru = runner.fitted(Cell("all", 0, "GRU"), "three_class").members[0]
    view, X, _ = runner.task_data("all", 0, "three_class", runner.columns("all", "sequence"))
    values, signals = recurrent_shap(gru, X.iloc[view.train[:40]], X.iloc[view.evaluate["test"]])
    assert values.shape == (len(view.evaluate["test"]), 17, len(SEQUENCE_SIGNALS), 3)
    per_signal = mean_abs(values.sum(axis=1), signals, gru[-1].classes_)
    assert per_signal.index[0] == "acoustic_energy_max"
    profile = time_profile(values, gru[-1].classes_)
    assert len(profile) == 17 and profile.index[0] == -2.0
    assert (before_after_share(profile) < 0.5).all()  # the planted signal lies after the end


def test_selection_stability_counts_seeds():
    curves = pd.DataFrame({"task": "t", "seed": [0, 0, 1, 1], "step": [1, 2, 1, 2], "feature": ["a", "b", "a", "c"],
                           "score": 0.5})
    table = selection_stability(curves, k=1).set_index("feature")
    assert table.loc["a", "share"] == 1.0 and "b" not in table.index
    assert selection_stability(curves, k=2).set_index("feature").loc["b", "share"] == 0.5
