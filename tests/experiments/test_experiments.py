"""The experiment runner end to end: on planted data, on shuffled labels, determinism,
caching, and what the fitted pieces were allowed to see."""

from __future__ import annotations

import gc
import pickle
import tracemalloc
from functools import partial

import numpy as np
import pandas as pd
import pytest

from topicutils.experiments import runner as experiments
from topicutils.experiments.runner import Cell, ExperimentRunner, grid, paper_runner
from topicutils.protocol.evaluate import ensemble_scores
from topicutils.protocol.splits import PaperSplit
from topicutils.protocol.tasks import task
from topicutils.report.tables import class_summary, score_summary, side_by_side

from conftest import synthetic_sequences, synthetic_utterances


def _runner(table, **settings):
    settings = dict(quick=True, n_select=1, cv=3, n_jobs=1) | settings
    return ExperimentRunner(table, PaperSplit(n_repeats=2, min_holdout_per_class=3), **settings)


def test_a_planted_signal_is_found_and_results_are_tidy():
    runner = _runner(synthetic_utterances(signal=3.0))
    results = runner.run(grid(["all"], ["DT", "SVM"], runner.split_indices()), progress=False)
    assert set(results["set"]) == {"test", "holdout"} and set(results["member"]) == set(range(3))
    assert results.groupby("model")["f1_macro"].mean().min() > 0.7  # chance: 1/3
    assert runner.ranking("all", 0, "three_class") == ["acoustic_energy_max_before"]


def test_shuffled_labels_score_at_chance_on_the_real_data(real_data):
    from topicutils.data.dataset import PAPER_VARIANT, load_utterances
    table = load_utterances(real_data, **PAPER_VARIANT)
    shuffled = table.assign(label=table["label"].sample(frac=1, random_state=0).to_numpy())
    cells = grid(["3-person"], ["RF"], range(2))
    forest = {"RF": {"n_estimators": [20], "max_depth": [None]}}  # small: the test is of the protocol
    real = ExperimentRunner(table, PaperSplit(n_repeats=2), quick=True, n_select=1, grids=forest).run(cells, progress=False)
    chance = ExperimentRunner(shuffled, PaperSplit(n_repeats=2), quick=True, n_select=1, grids=forest).run(cells, progress=False)
    def on_test(r):
        return r.loc[r["set"] == "test", "f1_macro"].mean()
    assert abs(on_test(chance) - 1 / 3) < 0.08
    assert on_test(real) > on_test(chance) + 0.08


def test_runs_are_deterministic_for_a_seed():
    cells = [Cell("all", 0, "MLP"), Cell("all", 1, "RF", ("step1", "step2"))]
    first = _runner(synthetic_utterances(), use_cache=False).run(cells, progress=False)
    again = _runner(synthetic_utterances(), use_cache=False).run(cells, progress=False)
    pd.testing.assert_frame_equal(first.drop(columns="fit_seconds"), again.drop(columns="fit_seconds"))


def test_cells_are_cached_and_reused(monkeypatch):
    runner = _runner(synthetic_utterances())
    first = runner.run_cell(Cell("all", 0, "DT"))
    monkeypatch.setattr(ExperimentRunner, "_compute_cell", lambda self, cell: pytest.fail("computed again"))
    pd.testing.assert_frame_equal(_runner(synthetic_utterances()).run_cell(Cell("all", 0, "DT")), first)


def test_a_change_of_data_or_settings_is_not_served_from_the_cache():
    table = synthetic_utterances()
    first = _runner(table).run_cell(Cell("all", 0, "DT"))
    other = _runner(table.assign(acoustic_energy_max_before=table["acoustic_energy_max_before"] * -1))
    assert not other.run_cell(Cell("all", 0, "DT"))["f1_macro"].equals(first["f1_macro"])
    assert _runner(table)._key != _runner(table, unseen="global")._key != _runner(table, participant_stats="task")._key
    relabelled = table.assign(label=table["label"].sample(frac=1, random_state=0).to_numpy())
    assert _runner(table)._key != _runner(relabelled)._key  # labels are part of the data


def test_a_model_s_grid_keys_its_own_cells_only(monkeypatch):
    table = synthetic_utterances()
    first = _runner(table).run_cell(Cell("all", 0, "DT"))
    runner = _runner(table, grids={"DT": {"max_depth": [1]}})
    assert not runner.run_cell(Cell("all", 0, "DT"))["f1_macro"].equals(first["f1_macro"])  # its own grid: computed
    monkeypatch.setattr(ExperimentRunner, "_compute_cell", lambda self, cell: pytest.fail("computed again"))
    monkeypatch.setattr(experiments, "forward_selection", lambda *a, **k: pytest.fail("selected again"))
    pd.testing.assert_frame_equal(_runner(table, grids={"SVM": {"C": [1.0]}}).run_cell(Cell("all", 0, "DT")), first)


def test_selection_and_scalers_see_training_rows_only(monkeypatch):
    runner = _runner(synthetic_utterances())
    seen = {}
    original = experiments.forward_selection

    def spy(X, y, *args, **kwargs):
        seen["rows"] = set(X.index)
        return original(X, y, *args, **kwargs)

    monkeypatch.setattr(experiments, "forward_selection", spy)
    view, X, _ = runner.task_data("all", 0, "three_class", runner.columns("all"))
    runner.ranking("all", 0, "three_class")
    evaluated = set(np.concatenate(list(view.evaluate.values())))
    assert seen["rows"] == set(view.train) and not seen["rows"] & evaluated
    members = runner.fitted(Cell("all", 0, "DT"), "three_class").members
    for member in members:
        participants = set(member.named_steps["zscore"].participant_mean_.index)
        assert participants <= set(X.iloc[view.train]["participant"])
        fitted_on = member.named_steps["zscore"].n_features_in_
        assert fitted_on == len(runner.columns("all"))


def test_two_steps_are_chained_and_scored_on_three_classes():
    runner = _runner(synthetic_utterances(signal=3.0))
    results = runner.run_cell(Cell("all", 0, "RF", ("step1", "step2")))
    chained = results[results["task"] == experiments.TWO_STEP]
    assert len(chained) == 2 * 3 and chained["f1[needed]"].notna().all()
    assert chained["f1_macro"].mean() > 0.7


def test_baselines_go_through_the_runner():
    runner = _runner(synthetic_utterances(signal=3.0), n_select=3)
    results = runner.run(grid(["all"], ["heuristic"], [0]) + grid(["all"], ["SPB"], [0], tasks=("step1",)), progress=False)
    heuristic = results[results["model"] == "heuristic"]
    assert set(heuristic["member"]) == {0, 1, 2}  # one per top-ranked feature
    assert heuristic.groupby("member")["f1_macro"].mean().max() > 0.8
    spb = results[results["model"] == "SPB"]
    assert set(spb["task"]) == {"step1"}


def test_tables_put_ours_beside_the_paper():
    runner = _runner(synthetic_utterances())
    results = runner.run(grid(["all"], ["DT"], runner.split_indices()), progress=False)
    table = side_by_side(score_summary(results), index="model", columns=["set"])
    assert ("test", "ours") in table.columns and ("test", "paper (reference)") in table.columns
    assert table.loc["DT", ("test", "paper (reference)")] == "0.50\u00a0±\u00a00.02"
    per_class = class_summary(results)
    assert set(per_class["class"]) == {"not appropriate", "appropriate", "needed"}


@pytest.mark.usefixtures("real_data")
def test_paper_runner_knows_its_variants():
    quick, full = paper_runner("public", quick=True), paper_runner("public")
    assert len(quick.utterances) == 2613
    assert (quick.cv, full.cv) == (experiments.QUICK_FOLDS, 5)  # the paper's 5 inner folds, fewer when quick
    with pytest.raises(ValueError, match="unknown variant"):
        paper_runner("private")


def test_sequence_models_run_through_the_same_runner():
    table = synthetic_utterances(signal=3.0)
    runner = _runner(table, sequences=synthetic_sequences(table))
    results = runner.run([Cell("all", 0, "GRU")], progress=False)
    assert set(results["set"]) == {"test", "holdout"} and len(results) == 2 * 3
    both = runner.run_cell(Cell("all", 0, "GRU"), "both")  # the holdout's participants scored both ways
    assert both.groupby("set")["unseen"].apply(lambda u: tuple(sorted(u.dropna()))).to_dict() == \
        {"holdout": ("global", "global", "global", "own", "own", "own"), "test": ()}
    assert results["f1_macro"].mean() > 0.6
    assert runner.columns("acoustic", "sequence")[0] == "acoustic_jitterLocal_sma3nz@00"


def test_searched_networks_leave_the_process_for_the_disk_once_their_cells_are_cached(monkeypatch):
    table = synthetic_utterances(signal=3.0)
    runner = _runner(table, sequences=synthetic_sequences(table), keep_predictions=True)
    cells = grid(["all"], ["GRU"], runner.split_indices(), tasks=("step1", "step2"))
    runner.run(cells, progress=False)
    assert runner._searched == {}  # nothing of the searches stays in this process
    monkeypatch.setattr(ExperimentRunner, "search_stacked", lambda self, cells, progress=True: pytest.fail("searched again"))
    fitted = runner.fitted(cells[1], "step2")  # read back from the disk, not searched again
    view, X, _ = runner.task_data("all", 1, "step2", runner.cell_columns(cells[1], "step2", "sequence"))
    rows = runner.predictions(cells[1])["step2"]["sets"]["test"]
    scores = ensemble_scores(fitted.members, X.iloc[view.evaluate["test"]], task("step2").classes)
    np.testing.assert_allclose(scores, rows["scores"], atol=1e-6)  # the very models that were scored
    scaler = fitted.members[0].named_steps["scale"]  # kept without the rows it read at fit: step 2's many
    assert scaler.context is None and scaler.unseen_rows is None


def _kept_after_fitting(runner_of, splits) -> int:
    """Bytes of Python and NumPy memory (tracemalloc) a new runner still holds once the
    forests of ``splits`` were asked of it, one at a time, and let go by their caller."""
    gc.collect()
    before = tracemalloc.get_traced_memory()[0]
    runner = runner_of()
    for split in splits:
        members = runner.fitted(Cell("all", split, "RF-cw"), "three_class").members
        del members
    gc.collect()
    kept = tracemalloc.get_traced_memory()[0] - before
    del runner
    return kept


def test_a_fitted_model_is_read_back_from_the_disk_not_held_by_the_runner(monkeypatch):
    table = synthetic_utterances(signal=3.0)
    forest = {"RF-cw": {"n_estimators": [30], "max_depth": [None]}}
    runner_of = partial(_runner, table, grids=forest)
    runner = runner_of()  # fits both forests and writes them to the disk, outside the trace
    first = [runner.fitted(Cell("all", split, "RF-cw"), "three_class").members for split in (0, 1)][1]
    view, X, _ = runner.task_data("all", 1, "three_class", runner.columns("all"))
    rows = X.iloc[view.evaluate["test"]]
    one, scores = len(pickle.dumps(first)), ensemble_scores(first, rows, task("three_class").classes)
    del first
    tracemalloc.start()
    try:
        growth = _kept_after_fitting(runner_of, [0, 1]) - _kept_after_fitting(runner_of, [0])
    finally:
        tracemalloc.stop()
    # explaining every held-out session's model (chapter 12's SHAP) asks for one at a time; a runner that
    # kept each in memory held them all (chapter 12's 26 forests of five fold models, up to 50 MB each)
    assert growth < 0.2 * one, f"{growth / 1e6:.2f} MB more kept for one more model of {one / 1e6:.2f} MB"
    monkeypatch.setattr(ExperimentRunner, "_fit", lambda *args: pytest.fail("fitted again"))
    again = runner.fitted(Cell("all", 1, "RF-cw"), "three_class").members  # from the disk: the same forests
    np.testing.assert_array_equal(ensemble_scores(again, rows, task("three_class").classes), scores)
    monkeypatch.undo()
    unkept = runner_of(use_cache=False)  # nothing else keeps them: the runner does
    assert unkept.fitted(Cell("all", 0, "RF-cw"), "three_class") is unkept.fitted(Cell("all", 0, "RF-cw"), "three_class")


def test_any_grouped_splitter_plugs_in():
    from sklearn.model_selection import LeaveOneGroupOut

    from topicutils.protocol.splits import SessionSplit

    table = synthetic_utterances(n_sessions=4, signal=3.0)
    runner = ExperimentRunner(table, SessionSplit(LeaveOneGroupOut()), quick=True, n_select=1, cv=3, n_jobs=1)
    assert len(runner.split_indices()) == 4
    results = runner.run(grid(["all"], ["DT"], runner.split_indices()), progress=False)
    assert set(results["set"]) == {"holdout"} and results["holdout_session"].nunique() == 4
    assert (results.groupby("split")["n"].first() == table.groupby("session").size().to_numpy()).all()  # unbalanced


@pytest.mark.parametrize("stats", ["split", "task"])
def test_step2_participants_are_centred_on_the_splits_training_rows_only(stats):
    table = synthetic_utterances()
    runner = _runner(table, participant_stats=stats)
    columns = runner.columns("all")
    view, X, _ = runner.task_data("all", 0, "step2", columns)
    scaling = runner.scaling("all", 0, "step2", X)
    whole = runner.splits("all")[0]
    if stats == "task":
        assert scaling["context"] is None
    else:  # every training row of the split outside step 2, and no evaluated row
        context = set(X.index.get_indexer(scaling["context"].index))
        assert context == set(whole.train) - set(view.train) and len(context) > 0
        assert not context & {p for positions in whole.evaluate.values() for p in positions}
        assert set(runner.rows("all")["label"].iloc[sorted(context)].astype(str)) == {"not appropriate"}
    held = set(X["participant"].iloc[whole.evaluate["holdout"]])  # all of their rows, of every class
    assert set(scaling["unseen_rows"]["participant"]) == held
    assert len(scaling["unseen_rows"]) == X["participant"].isin(held).sum()
    assert runner.scaling("all", 0, "three_class", X)["context"] is None  # the task has every row
