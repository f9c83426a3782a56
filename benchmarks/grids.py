"""Time the grids of the random forest and the RBF SVM two ways, on the book's data, and
compare the models both give:

- RF: every depth fitted on its own at the grid's largest ``n_estimators`` (as before),
  against one fit at the deepest setting with the other depths cut from it
  (``topicutils.tuning.forests.fit_forests``, what the book runs). The cut forests are forests of
  their depth, not scikit-learn's fits of it: the report gives each depth's macro F1 on
  the fold's validation rows both ways, and how many of the unlimited forest's trees are,
  cut, scikit-learn's trees of that depth;
- SVM: every setting fitted by libsvm on its own (as before), against fits on kernels
  computed once per ``gamma`` (``topicutils.tuning.kernels.fit_svms``, what the book runs): the
  same models (``same``).

    python benchmarks/grids.py            # writes benchmarks/results/grids.json

Each task's first CV fold of the paper's first split (all participants), prepared and
balanced as the book's grid search prepares it; the paper's grids (the forest's depths at
its largest forest); seconds per fold's grid (median of ``--repeats``), the commit.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def _fold(runner, spec, task_name: str, grid: dict):
    """The grid's unfitted models and the first CV fold's prepared rows, as the book's search has them."""
    from sklearn.base import clone
    from sklearn.model_selection import ParameterGrid

    from topicutils.experiments.runner import Cell
    from topicutils.tuning.search import FoldGridSearchCV

    cell = Cell("all", 0, spec.name, (task_name,), "all")
    columns = runner.cell_columns(cell, task_name)
    view, X, y = runner.task_data("all", 0, task_name, columns)
    balance_on = runner.balance_feature(cell, task_name)
    pipe = runner.pipeline(spec, columns, balance_on, view.seed, runner.scaling("all", 0, task_name, X))
    search = FoldGridSearchCV(pipe, {}, cv=runner.inner_folds("all", 0, task_name))
    model, data = search.prepare(X.iloc[view.train], y.iloc[view.train].astype(str))[0]
    return [clone(model).set_params(**s) for s in ParameterGrid(grid)], data


def _median_seconds(call, repeats: int):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - start)
    return round(float(np.median(times)), 3), result


def main() -> None:
    from sklearn.base import clone

    from topicutils.experiments.runner import paper_runner
    from topicutils.models.registry import model
    from topicutils.protocol.evaluate import macro_f1
    from topicutils.tuning.forests import fit_forests, same_tree_at_depth
    from topicutils.tuning.kernels import fit_svms
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    runner, report = paper_runner(n_jobs=1), {}
    forest_grid = {"max_depth": model("RF").grid["max_depth"], "n_estimators": [max(model("RF").grid["n_estimators"])]}
    for name, grid in (("RF", forest_grid), ("SVM", model("SVM").grid)):
        report[name] = []
        for task_name in ("three_class", "step1", "step2"):
            estimators, data = _fold(runner, model(name), task_name, grid)
            alone_seconds, alone = _median_seconds(lambda: [clone(e).fit(*data[:2]) for e in estimators], args.repeats)
            if name == "SVM":  # and the validation rows' predictions, as the kernel fits make them
                alone_seconds = round(alone_seconds + _median_seconds(lambda: [e.predict(data[2]) for e in alone],
                                                                      args.repeats)[0], 3)
            if name == "RF":
                seconds, ours = _median_seconds(lambda: fit_forests(estimators, [data]), args.repeats)
                deepest = next(f for f in alone if f.max_depth is None)
                same = None  # cut forests are not scikit-learn's fits: their scores are compared instead
                extra = dict(
                    validation_f1={str(a.max_depth): {"alone": round(macro_f1(data[3], a.predict(data[2])), 4),
                                                      "cut": round(macro_f1(data[3], o.predict(data[2])), 4)}
                                   for a, o in zip(alone, ours)},
                    kept_of_unlimited={str(f.max_depth): int(sum(same_tree_at_depth(t, f.max_depth)
                                                                 for t in deepest.estimators_))
                                       for f in alone if f.max_depth is not None})
            else:
                seconds, ours = _median_seconds(lambda: fit_svms(estimators, [data]), args.repeats)
                same = all(np.array_equal(a.predict(data[2]), o.validation_predictions) for a, o in zip(alone, ours))
                extra = {}
            report[name].append(dict(task=task_name, rows=int(len(data[1])), settings=len(estimators), same=same,
                                     seconds={"each setting alone": alone_seconds, "together": seconds}, **extra))
            print(name, task_name, report[name][-1]["seconds"], extra.get("validation_f1", "same" if same else "DIFFERENT"))
    report = dict(**provenance(PROJECT_ROOT), repeats=args.repeats, **report)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "grids.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / 'grids.json'}")


if __name__ == "__main__":
    main()
