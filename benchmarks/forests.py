"""Time the random forest's grid two ways, on the book's data: every depth fitted on its
own at the grid's largest ``n_estimators`` (as before), and one fit at the deepest setting
with the other depths cut from it (``topicutils.forests.fit_forests``, what the book runs),
and check that both give the same forests.

    python benchmarks/forests.py            # writes benchmarks/results/forests.json

Each task's first CV fold of the paper's first split (all participants), prepared and
balanced as the book's grid search prepares it; the paper grid's depths at its largest
forest; seconds per fold's grid (median of ``--repeats``), trees kept, the commit.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    from sklearn.base import clone
    from sklearn.model_selection import ParameterGrid

    from topicutils.experiments import Cell, paper_runner
    from topicutils.forests import fit_forests, same_tree_at_depth
    from topicutils.models import model
    from topicutils.paths import PROJECT_ROOT
    from topicutils.profiling import git_commit
    from topicutils.search import FoldGridSearchCV

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    runner, spec = paper_runner(n_jobs=1), model("RF")
    trees = max(spec.grid["n_estimators"])
    settings = list(ParameterGrid({"max_depth": spec.grid["max_depth"]}))
    folds = []
    for task_name in ("three_class", "step1", "step2"):
        cell = Cell("all", 0, "RF", (task_name,), "all")
        columns = runner.cell_columns(cell, task_name)
        view, X, y = runner.task_data("all", 0, task_name, columns)
        pipe = runner.pipeline(spec, columns, runner.balance_feature(cell, task_name), view.seed,
                               runner.scaling("all", 0, task_name, X))
        search = FoldGridSearchCV(pipe, {"model__n_estimators": [trees]}, cv=runner.inner_folds("all", 0, task_name))
        forest, data = search.prepare(X.iloc[view.train], y.iloc[view.train].astype(str))[0]  # the first fold
        grid = [clone(forest).set_params(**s) for s in settings]
        times = {"each depth alone": [], "cut from one fit": []}
        for _ in range(args.repeats):
            start = time.perf_counter()
            alone = [clone(f).fit(*data[:2]) for f in grid]
            times["each depth alone"].append(time.perf_counter() - start)
            start = time.perf_counter()
            cut = fit_forests(grid, [data])
            times["cut from one fit"].append(time.perf_counter() - start)
        same = all(np.array_equal(a.predict_proba(data[2]), c.predict_proba(data[2])) and all(
            np.array_equal(s.tree_.threshold, t.tree_.threshold) for s, t in zip(a.estimators_, c.estimators_))
            for a, c in zip(alone, cut))
        deepest = alone[-1] if alone[-1].max_depth is None else max(alone, key=lambda f: f.max_depth)
        kept = {str(f.max_depth): int(sum(same_tree_at_depth(t, f.max_depth) for t in deepest.estimators_))
                for f in grid if f.max_depth is not None}
        folds.append(dict(task=task_name, rows=int(len(data[1])), trees=trees, kept_of_unlimited=kept, same=same,
                          seconds={k: round(float(np.median(v)), 3) for k, v in times.items()}))
        print(task_name, folds[-1]["seconds"], "kept", kept, "same" if same else "DIFFERENT")
    report = dict(commit=git_commit(PROJECT_ROOT), date=time.strftime("%Y-%m-%d %H:%M"), machine=platform.machine(),
                  cores=os.cpu_count(), depths=[s["max_depth"] for s in settings], repeats=args.repeats, folds=folds)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "forests.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / 'forests.json'}")


if __name__ == "__main__":
    main()
