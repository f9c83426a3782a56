"""The session-wise study: no session on both sides of any fold, chance on shuffled labels,
predictions kept and chained, the operating threshold chosen without the held-out session."""

from __future__ import annotations

import gc
import json
import tracemalloc

import numpy as np
import pandas as pd
import pytest
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.model_selection import LeaveOneGroupOut

from topicutils.experiments.runner import QUICK_FOLDS, TWO_STEP, ExperimentRunner, grid
from topicutils.protocol.splits import SessionSplit
from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED
from topicutils.studies.generalization import (
    blend,
    decisions,
    held_out,
    kfold_splitters,
    prediction_table,
    repeated_summary,
    resampled_before_folds_cv,
    run_study,
    scores_of,
    session_runner,
)
from topicutils.studies.operating import change_precision, cost_threshold, operating_points
from topicutils.studies.sessionwise import pooled_scores, row_metrics, session_scores
from topicutils.tuning import search, selection

from conftest import synthetic_sequences, synthetic_utterances


def _runner(table, **settings) -> ExperimentRunner:
    settings = dict(quick=True, n_select=1, cv=3, n_jobs=1, inner="session", keep_predictions=True) | settings
    return ExperimentRunner(table, SessionSplit(LeaveOneGroupOut()), **settings)


@pytest.mark.usefixtures("real_data")
def test_the_session_runner_holds_out_each_session_and_tunes_on_the_papers_inner_folds():
    quick, full = session_runner("public", quick=True), session_runner("public")
    assert len(full.splits("all")) == full.utterances["session"].nunique() == 26
    assert (quick.cv, full.cv) == (QUICK_FOLDS, 5)  # fewer inner folds when quick


def test_no_session_is_on_both_sides_of_an_outer_or_inner_fold(monkeypatch):
    table = synthetic_utterances(n_sessions=6, signal=3.0)
    runner = _runner(table)
    sessions = runner.rows("all")["session"].to_numpy()
    seen = {"inner": 0, "selection": 0}
    real_prepare, real_folds = search.FoldGridSearchCV.prepare, selection.balanced_folds

    def spy_prepare(self, X, y, store=None):  # the tuning CV's folds, within a split's training rows
        for train, val in self.cv:
            inner_sessions = table["session"].to_numpy()[X.index.to_numpy()]
            assert not set(inner_sessions[train]) & set(inner_sessions[val])
            seen["inner"] += 1
        return real_prepare(self, X, y)

    def spy_folds(y, cv=5, random_state=0, balance=True, groups=None):
        assert groups is not None
        for train, val in real_folds(y, cv, random_state, balance, groups):
            assert not set(groups[train]) & set(groups[val])
            seen["selection"] += 1
        return real_folds(y, cv, random_state, balance, groups)

    monkeypatch.setattr(search.FoldGridSearchCV, "prepare", spy_prepare)
    monkeypatch.setattr(selection, "balanced_folds", spy_folds)
    for split in runner.splits("all"):
        held = set(sessions[split.evaluate["holdout"]])
        assert len(held) == 1 and not held & set(sessions[split.train])
    runner.run(grid(["all"], ["DT"], runner.split_indices(), tasks=("step1",)), progress=False)
    assert seen["inner"] == 6 * 3 and seen["selection"] == 6 * 3


def test_a_stratified_runner_keeps_the_papers_folds():
    table = synthetic_utterances(n_sessions=4)
    grouped, plain = _runner(table), _runner(table, inner="stratified")
    sessions = grouped.rows("all")["session"].to_numpy()[grouped.splits("all")[0].train]
    shared = [set(sessions[t]) & set(sessions[v]) for t, v in plain.inner_folds("all", 0, "step1")]
    assert all(shared)  # utterance folds mix the sessions
    assert not any(set(sessions[t]) & set(sessions[v]) for t, v in grouped.inner_folds("all", 0, "step1"))
    with pytest.raises(ValueError, match="inner must be one of"):
        _runner(table, inner="sessions")
    with pytest.raises(ValueError, match="unknown models"):
        _runner(table, grids={"XGB": {}})


def test_predictions_cover_every_held_out_row_and_chain_the_two_steps():
    table = synthetic_utterances(n_sessions=4, signal=3.0)
    runner = _runner(table)
    cells = grid(["all"], ["RF"], runner.split_indices(), tasks=("three_class", "step1", "step2"))
    results = runner.run(cells, progress=False)
    predictions = prediction_table(runner, cells)
    assert set(predictions["task"]) == {"three_class", "step1", "step2", TWO_STEP}
    three = predictions[predictions["task"] == "three_class"]
    assert len(three) == len(table) and three["utterance_row"].is_unique  # each session once, all its rows
    assert (three["session"] == three["holdout_session"]).all()
    chained = predictions[predictions["task"] == TWO_STEP]
    scores = scores_of(chained, ["not appropriate", "appropriate", "needed"])
    np.testing.assert_allclose(scores.sum(axis=1), 1, atol=1e-5)
    step1 = predictions[predictions["task"] == "step1"].set_index("utterance_row")
    np.testing.assert_allclose(scores[:, 0], step1.loc[chained["utterance_row"], "p[not appropriate]"], atol=1e-6)
    assert ((chained["pred"] == "not appropriate") == (scores[:, 0] >= 0.5)).all()
    # the runner's own per-member scores agree with the ensemble on an easy task
    member_mean = results[results["task"] == "three_class"]["f1_macro"].mean()
    ensemble = session_scores(predictions).query("task == 'three_class'")["f1_macro"].mean()
    assert ensemble == pytest.approx(member_mean, abs=0.1) and ensemble > 0.8
    oof = prediction_table(runner, cells, oof=True)
    for session, part in oof[oof["task"] == "step1"].groupby("holdout_session"):
        assert session not in set(part["session"]) and part["utterance_row"].is_unique
    # a blend of a model with itself is that model; with a model scored elsewhere, an error
    twin = blend(pd.concat([predictions, predictions.assign(model="RF2")]), ["RF", "RF2"])
    pd.testing.assert_frame_equal(twin.drop(columns="model"), predictions.drop(columns="model"), check_dtype=False)
    with pytest.raises(ValueError, match="not all scored on the same rows"):
        blend(pd.concat([predictions, predictions.iloc[:5].assign(model="DT")]), ["RF", "DT"])


def test_shuffled_labels_score_at_chance_on_unseen_sessions():
    table = synthetic_utterances(n_sessions=6, signal=3.0)
    shuffled = table.assign(label=table["label"].sample(frac=1, random_state=1).to_numpy())
    runner = _runner(shuffled)
    cells = grid(["all"], ["RF"], runner.split_indices(), tasks=("step1",))
    runner.run(cells, progress=False)
    scores = session_scores(prediction_table(runner, cells))
    assert abs(scores["roc_auc"].mean() - 0.5) < 0.08
    real = _runner(table)
    real.run(cells, progress=False)
    assert session_scores(prediction_table(real, cells))["roc_auc"].mean() > 0.9


def test_the_cost_threshold_on_a_hand_computed_case():
    is_change = np.array([0, 0, 0, 1, 0, 1, 1], dtype=bool)
    score = np.array([0.1, 0.2, 0.3, 0.4, 0.6, 0.7, 0.9])
    # at 0.4: 1 untimely (0.6) and no missed change; at 0.7: no untimely, 1 missed (0.4)
    assert cost_threshold(is_change, score, cost_untimely=2.0) == 0.7
    assert cost_threshold(is_change, score, cost_untimely=0.5) == 0.4
    assert cost_threshold(is_change, score, cost_untimely=100.0) == 0.7
    assert cost_threshold(np.zeros(3, bool), [0.2, 0.5, 0.9]) == np.inf  # nothing to catch: never change
    with pytest.raises(ValueError, match="finite"):
        cost_threshold(is_change, np.append(score[:-1], np.nan))
    assert change_precision(is_change, score >= 0.4) == dict(precision=0.75, recall=1.0, untimely=0.25, changes=4,
                                                             caught=3, to_catch=3, untimely_changes=1, not_appropriate=4)


def test_the_operating_threshold_is_chosen_without_the_held_out_session():
    table = synthetic_utterances(n_sessions=4, signal=1.0)
    runner = _runner(table)
    cells = grid(["all"], ["LR"], runner.split_indices(), tasks=("step1",))
    runner.run(cells, progress=False)
    holdout, oof = prediction_table(runner, cells), prediction_table(runner, cells, oof=True)
    points = operating_points(holdout, oof, cost_untimely=2.0)
    assert set(points["point"]) == {"chosen", "one half"} and len(points) == 2 * 4
    # changing the held-out session's own scores cannot move its threshold
    moved = holdout.assign(**{"p[appropriate/needed]": 1 - holdout["p[appropriate/needed]"]})
    chosen = points[points["point"] == "chosen"].set_index("holdout_session")["threshold"]
    again = operating_points(moved, oof).query("point == 'chosen'").set_index("holdout_session")["threshold"]
    pd.testing.assert_series_equal(chosen, again)
    leaky = oof.assign(session=oof["holdout_session"])
    with pytest.raises(ValueError, match="include the held-out session"):
        operating_points(holdout, leaky)


def test_row_metrics_and_decisions_on_a_constructed_case():
    classes = ("not appropriate", APPROPRIATE_OR_NEEDED)
    y = np.array(["not appropriate"] * 3 + [APPROPRIATE_OR_NEEDED])
    metrics = row_metrics(y, y, classes, change_score=np.array([0.1, 0.2, 0.3, 0.9]))
    assert metrics["f1_macro"] == 1.0 and metrics["roc_auc"] == 1.0 and metrics["pr_auc"] == 1.0
    one_class = row_metrics(y[:3], y[:3], classes, change_score=np.zeros(3))
    assert np.isnan(one_class["roc_auc"]) and one_class["classes_present"] == 1
    three = ["not appropriate", "appropriate", "needed"]
    assert list(decisions([[0.5, 0.2, 0.3], [0.4, 0.1, 0.5], [0.2, 0.5, 0.3]], three, TWO_STEP)) == \
        ["not appropriate", "needed", "appropriate"]
    assert list(decisions([[0.4, 0.35, 0.25]], three, "three_class")) == ["not appropriate"]


def test_quick_held_out_splits_keep_both_group_sizes():
    table = synthetic_utterances(n_sessions=6)
    table.loc[table["session"].isin(["s03", "s04", "s05"]), "group_size"] = 3
    runner = _runner(table)
    chosen = [runner.splits("all")[i].info["holdout_session"] for i in held_out(runner, per_size=1)]
    assert chosen == ["s00", "s03"] and len(held_out(runner)) == 6


def test_pooled_scores_weigh_rows_and_session_scores_weigh_sessions():
    frame = pd.DataFrame({"task": "step1", "model": "M", "holdout_session": ["a"] * 9 + ["b"],
                          "y": ["not appropriate"] * 9 + [APPROPRIATE_OR_NEEDED],
                          "pred": ["not appropriate"] * 9 + ["not appropriate"],
                          "p[appropriate/needed]": [0.1] * 9 + [0.2]})
    per_session = session_scores(frame).set_index("holdout_session")["f1_macro"]
    assert per_session["a"] == 0.5 and per_session["b"] == 0.0  # "a" has only one class (its F1 of 1 over two)
    assert pooled_scores(frame)["f1_macro"].iloc[0] == pytest.approx((18 / 19 + 0) / 2)



def test_kfold_splitters_hold_every_session_out_once_per_repeat_and_repeats_differ():
    table = synthetic_utterances(n_sessions=6)
    folds = []
    for splitter in kfold_splitters(n_splits=3, repeats=2):
        runner = ExperimentRunner(table, SessionSplit(splitter), quick=True, n_select=1, inner="session", n_jobs=1)
        sessions = runner.rows("all")["session"].to_numpy()
        held = []
        for split in runner.splits("all"):
            out = set(sessions[split.evaluate["holdout"]])
            assert len(out) == 2 and not out & set(sessions[split.train])
            held += sorted(out)
        assert sorted(held) == sorted(set(sessions))
        folds.append(sorted(s.info["holdout_session"] for s in runner.splits("all")))
    assert folds[0] != folds[1]
    with pytest.raises(ValueError, match="at least one repeat"):
        kfold_splitters(repeats=0)


def test_repeated_summary_on_a_constructed_case():
    scores = pd.DataFrame(dict(task="step1", model="RF", repeat=[0, 0, 1, 1], f1_macro=[0.6, 0.8, 0.5, 0.7]))
    row = repeated_summary(scores).iloc[0]
    assert row["mean"] == pytest.approx(0.65) and row["folds"] == 4
    assert row["std over repeats"] == pytest.approx(np.std([0.7, 0.6], ddof=1))


def test_a_study_refuses_a_runner_that_holds_out_other_sessions():
    table = synthetic_utterances(n_sessions=4)
    runner = _runner(table)
    other = ExperimentRunner(table, SessionSplit(kfold_splitters(n_splits=2, repeats=1)[0]), quick=True, n_select=1,
                             inner="session", keep_predictions=True, n_jobs=1)
    with pytest.raises(ValueError, match="does not hold out the same sessions"):
        run_study(runner, ["DT", "LR"], [0], tasks=("step1",), runners={"LR": other})


def test_resampling_before_the_folds_flatters_the_cv_on_shuffled_labels():
    table = synthetic_utterances(n_sessions=6, per_session=80, signal=3.0)
    shuffled = table.assign(label=table["label"].sample(frac=1, random_state=2).to_numpy())
    runner = _runner(shuffled, inner="stratified", cv=5)
    cells = grid(["all"], ["RF"], [0, 1], tasks=("step1",))
    results = runner.run(cells, progress=False)
    leaky = [resampled_before_folds_cv(runner, cell, "step1") for cell in cells]
    honest = results.groupby("split")["cv_f1"].first().to_numpy()
    assert np.all(honest < 0.58)  # chance, resampled inside the folds
    assert np.all(np.asarray(leaky) > honest + 0.05)  # the duplicates on both sides of a fold
    chosen = results.groupby("split")["best_params"].first()  # the setting as the cached cells keep it
    assert [resampled_before_folds_cv(runner, c, "step1", params=json.loads(chosen[c.split])) for c in cells] == leaky
    with pytest.raises(ValueError, match="resampled models"):
        resampled_before_folds_cv(runner, grid(["all"], ["LR"], [0], tasks=("step1",))[0], "step1")


def _kept_by_a_study(runner_of, splits) -> int:
    """Bytes of Python and NumPy memory (tracemalloc) still held by a runner and its study,
    once a session-wise study of a torch network on the held-out sessions ``splits`` has run."""
    gc.collect()
    before = tracemalloc.get_traced_memory()[0]
    runner = runner_of()
    study = run_study(runner, ["GRU"], splits, tasks=("step1",), rule=None)
    gc.collect()
    kept = tracemalloc.get_traced_memory()[0] - before
    del runner, study
    return kept


def test_what_a_study_keeps_grows_by_its_predictions_per_held_out_session_not_by_its_models():
    table = synthetic_utterances(n_sessions=6, per_session=40, signal=3.0)
    grids = {"GRU": {"hidden_size": [4], "batch_size": [32], "max_epochs": [2]}}
    def runner_of():
        return _runner(table, sequences=synthetic_sequences(table), selector=LinearDiscriminantAnalysis(), grids=grids)
    _kept_by_a_study(runner_of, [5])  # the first study imports and caches what any would: not traced
    tracemalloc.start()
    try:
        one, two = _kept_by_a_study(runner_of, [0]), _kept_by_a_study(runner_of, [1, 2])
    finally:
        tracemalloc.stop()
    # a held-out session's share of the study's tables (its rows' scores, held out and out of fold) is some
    # 0.03 MB; the fitted searches held in memory (the runner not releasing them), with their folds' scalers
    # and their copies of the rows, kept some 0.6 MB more per session of this small table
    assert two - one < 0.3e6, f"{(two - one) / 1e6:.2f} MB more kept for one more held-out session"
