"""The grid search with the preprocessing fitted once per fold: what each fit may see,
what is scored, that it chooses and returns what scikit-learn's GridSearchCV and a refit
would, and that training fits together (stacked networks, forests cut from a larger one)
changes nothing but the time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from sklearn.metrics import f1_score
from sklearn.model_selection import GridSearchCV, StratifiedKFold, cross_validate

from topicutils.experiments.runner import Cell, ExperimentRunner, grid
from topicutils.models.nn import stacked
from topicutils.models.registry import model
from topicutils.protocol.preprocessing import SequenceScaler
from topicutils.protocol.splits import PaperSplit
from topicutils.tuning import search as search_module
from topicutils.tuning.search import FoldGridSearchCV, fit_searches

from conftest import synthetic_sequences, synthetic_utterances

GRID = {"model__hidden_size": [4, 8], "model__max_epochs": [3], "model__batch_size": [32]}


def _runner(**settings):
    table = synthetic_utterances(signal=3.0)
    return ExperimentRunner(table, PaperSplit(n_repeats=2, min_holdout_per_class=3), quick=True, n_select=1, cv=3,
                            n_jobs=1, sequences=synthetic_sequences(table), **settings)


def _search(runner, split=0, task="three_class", param_grid=GRID, features="all"):
    """An unfitted search as the runner builds it, and its training rows."""
    cell = Cell("all", split, "GRU", (task,), features)
    columns = runner.cell_columns(cell, task, "sequence")
    view, X, y = runner.task_data("all", split, task, columns)
    pipe = runner.pipeline(model("GRU"), columns, runner.balance_feature(cell, task), view.seed)
    folds = StratifiedKFold(3, shuffle=True, random_state=view.seed)
    return FoldGridSearchCV(pipe, param_grid, cv=folds), X.iloc[view.train], y.iloc[view.train].astype(str)


def test_scalers_and_balancing_see_each_folds_training_rows_only(monkeypatch):
    seen = []
    original = SequenceScaler.fit

    def spy(self, X, y=None):
        seen.append(set(X.index))
        return original(self, X, y)

    monkeypatch.setattr(SequenceScaler, "fit", spy)
    search, X, y = _search(_runner())
    search.fit(X, y)
    assert len(seen) == 3
    for rows, (train, val) in zip(seen, search.folds_):
        assert rows == set(X.index[train]) and not rows & set(X.index[val])
    sampled = [len(steps[0][1].transform(X.iloc[train])) for steps, (train, _) in zip(search.fold_steps_, search.folds_)]
    assert sampled == [len(train) for train, _ in search.folds_]  # the scalers transform, only the fits resample


def test_the_best_settings_fold_models_are_returned_and_scored_on_their_folds():
    search, X, y = _search(_runner())
    search.fit(X, y)
    assert len(search.best_estimators_) == 3 and len(search.cv_results_["params"]) == 2
    scores = [f1_score(y.iloc[val], member.predict(X.iloc[val]), average="macro")
              for member, (_, val) in zip(search.best_estimators_, search.folds_)]
    assert scores == pytest.approx([search.cv_results_[f"split{f}_test_score"][search.best_index_] for f in range(3)])
    assert search.best_score_ == pytest.approx(np.mean(scores)) == pytest.approx(search.cv_results_["mean_test_score"].max())
    assert search.best_estimators_[0][-1].hidden_size == search.best_params_["model__hidden_size"]


def test_only_the_models_parameters_can_be_searched():
    search, X, y = _search(_runner(), param_grid={"scale__min_std": [None]})
    with pytest.raises(ValueError, match="only the last step's parameters"):
        search.fit(X, y)


def test_searches_fitted_together_come_out_as_fitted_alone():
    runner = _runner()
    pairs = [_search(runner, 0), _search(runner, 1, "step1")]
    together = fit_searches([s for s, _, _ in pairs], [(X, y) for _, X, y in pairs])
    for (search, X, y), fitted in zip([_search(runner, 0), _search(runner, 1, "step1")], together):
        search.fit(X, y)
        assert search.best_params_ == fitted.best_params_
        np.testing.assert_allclose(search.cv_results_["mean_test_score"], fitted.cv_results_["mean_test_score"], atol=1e-9)


def test_the_runner_trains_every_split_and_feature_set_of_a_sequence_model_at_once(monkeypatch):
    calls, stacks = [], []
    original, original_stack = search_module.fit_searches, stacked.fit_together

    def spy(searches, data, **kwargs):
        calls.append(len(searches))
        return original(searches, data, **kwargs)

    def stack_spy(estimators, datasets, progress=False, n_inputs=None):
        stacks.append((sorted({d[0].shape[-1] for d in datasets}), sorted({e.hidden_size for e in estimators})))
        return original_stack(estimators, datasets, progress, n_inputs)

    monkeypatch.setattr("topicutils.experiments.runner.fit_searches", spy)
    monkeypatch.setattr("topicutils.models.nn.stacked.fit_together", stack_spy)  # what search.fit_stacked calls
    cells = grid(["all"], ["GRU"], range(2), tasks=("step1",), features=("all", "acoustic"))
    widths = {"GRU": {"hidden_size": [4, 8], "max_epochs": [3], "batch_size": [32]}}
    together = _runner(use_cache=False, grids=widths).run(cells, progress=False)
    assert calls == [4]  # two splits × two feature sets, one call
    # one stack per hidden size (padding costs more than it saves at the book's sizes: benchmarks/widths.py),
    # each with the members of both feature sets
    assert sorted(hidden for _, hidden in stacks) == [[4], [8]] and all(len(inputs) == 2 for inputs, _ in stacks)
    one_by_one = pd.concat([_runner(use_cache=False, grids=widths).run_cell(c) for c in cells], ignore_index=True)
    pd.testing.assert_frame_equal(together.drop(columns="fit_seconds"), one_by_one.drop(columns="fit_seconds"))


def test_stacks_bounded_in_size_train_every_member_bit_for_bit_as_one_stack(monkeypatch):
    runner = _runner()
    sizes, original = [], stacked.fit_together

    def stack_spy(estimators, datasets, progress=False, n_inputs=None):
        sizes.append([d[0].nbytes + d[2].nbytes for d in datasets])
        return original(estimators, datasets, progress, n_inputs)

    def run():  # feature sets of different widths in one stack, as chapter 07 trains them
        pairs = [_search(runner, 0), _search(runner, 1, features="acoustic"), _search(runner, 0, "step1"),
                 _search(runner, 0, features="kinect"), _search(runner, 1, "step1", features="kinect")]
        return fit_searches([s for s, _, _ in pairs], [(X, y) for _, X, y in pairs]), pairs[0][1]

    monkeypatch.setattr(stacked, "fit_together", stack_spy)
    whole, X = run()
    assert len(sizes) == 4  # two hidden sizes × two numbers of classes
    limit = 3 * max(max(s) for s in sizes)  # three folds' rows per stack
    monkeypatch.setattr(search_module, "STACK_BYTES", limit)
    sizes.clear()
    bounded, _ = run()
    assert len(sizes) > 4 and max(sum(s) for s in sizes) <= limit
    for one, other in zip(whole, bounded):
        assert one.best_params_ == other.best_params_
        np.testing.assert_array_equal(one.cv_results_["mean_test_score"], other.cv_results_["mean_test_score"])
        for a, b in zip(one.best_estimators_, other.best_estimators_):
            np.testing.assert_array_equal(a.predict_proba(X), b.predict_proba(X))


def test_the_rows_of_a_stacked_search_wait_on_disk_and_go_with_it(monkeypatch, tmp_path):
    monkeypatch.setenv("TOPICUTILS_CACHE", str(tmp_path))
    seen, original = [], stacked.fit_together

    def stack_spy(estimators, datasets, progress=False, n_inputs=None):
        seen.extend((type(d[0]), Path(d[0].filename).parent) for d in datasets)
        return original(estimators, datasets, progress, n_inputs)

    monkeypatch.setattr(stacked, "fit_together", stack_spy)
    search, X, y = _search(_runner())
    search.fit(X, y)
    assert seen and {kind for kind, _ in seen} == {np.memmap}
    assert {folder.parent for _, folder in seen} == {tmp_path} and not any(folder.exists() for _, folder in seen)


@pytest.mark.parametrize("name", ["DT", "RF", "SVM"])
def test_classic_models_come_out_as_gridsearchcv_and_a_refit_give_them(name):
    runner = _runner()
    cell = Cell("all", 0, name)
    columns = runner.cell_columns(cell, "three_class")
    view, X, y = runner.task_data("all", 0, "three_class", columns)
    X, y = X.iloc[view.train], y.iloc[view.train].astype(str)
    pipe = runner.pipeline(model(name), columns, runner.balance_feature(cell, "three_class"), view.seed)
    grid = {"DT": {"model__max_depth": [2, 5, None], "model__min_samples_split": [2, 20]},
            # one depth: forests at others are cut from the unlimited ones, forests of their setting
            # but not scikit-learn's fits of it (tests/tuning/test_forests.py)
            "RF": {"model__n_estimators": [5, 20, 10], "model__max_depth": [None]},
            "SVM": {"model__C": [0.1, 10]}}[name]
    folds = StratifiedKFold(3, shuffle=True, random_state=view.seed)
    ours = FoldGridSearchCV(pipe, grid, cv=folds, n_jobs=2).fit(X, y)
    theirs = GridSearchCV(pipe, grid, cv=folds, scoring="f1_macro", refit=False).fit(X, y)
    assert ours.best_params_ == theirs.best_params_
    np.testing.assert_allclose(ours.cv_results_["mean_test_score"], theirs.cv_results_["mean_test_score"], atol=1e-12)
    refit = cross_validate(pipe.set_params(**theirs.best_params_), X, y, cv=folds, return_estimator=True)["estimator"]
    for mine, reference in zip(ours.best_estimators_, refit):
        np.testing.assert_array_equal(mine.predict_proba(X) if name != "SVM" else mine.predict(X),
                                      reference.predict_proba(X) if name != "SVM" else reference.predict(X))
