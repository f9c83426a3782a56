"""Time the experiments behind the book's tables, quick and full, from an empty cache.

    python benchmarks/run.py            # full run: 5 seeds, full grids, every table
    python benchmarks/run.py --quick    # the quick variant CI builds
    python benchmarks/run.py --only LSTM   # the stages whose name contains LSTM
    python benchmarks/run.py --inference
    python benchmarks/run.py --cell GRU:step1   # one full-grid cell (all sessions, first split)

Writes ``benchmarks/results/<variant>.json`` with the wall time of each stage and of every
cell (seconds), the machine's core count and the settings, so a later run can be compared.
``--inference`` times one decision (one utterance) of each fitted model, p50/p99.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).parent / "results"


def _stages(runner):
    """The book's experiments in stages: selections, then lists of cells (run together)."""
    from topicutils.experiments.runner import CLASSIC_MODELS, GROUPS, SEQUENCE_MODELS, grid

    splits = runner.split_indices()
    binary = ("step1", "step2")
    return {
        "selection (all groups and tasks)": [("selection", g, s, t) for g in GROUPS for s in splits for t in ("three_class",)]
        + [("selection", "all", s, t) for s in splits for t in binary],
        "Table 1 (three classes, 4 models + heuristic, 3 groups)": grid(GROUPS, CLASSIC_MODELS + ("heuristic",), splits),
        "Tables 2-3 (two steps, 4 models + SPB, all sessions)": grid(["all"], CLASSIC_MODELS, splits, tasks=binary)
        + grid(["all"], ["SPB"], splits, tasks=("step1",)),
        "Tables 1-2, LSTM and GRU": grid(GROUPS, SEQUENCE_MODELS, splits) + grid(["all"], SEQUENCE_MODELS, splits, tasks=binary),
        "Tables 6-7, the other feature sets (6 models)": grid(["all"], CLASSIC_MODELS + SEQUENCE_MODELS, splits, tasks=binary,
                                                              features=("acoustic", "kinect", "top5" if runner.quick else "top20")),
    }


def run(quick: bool, n_jobs: int, only: str | None = None) -> dict:
    """Run every stage (or those whose name contains ``only``) from an empty cache and
    return the timings."""
    from topicutils.experiments.runner import paper_runner

    with tempfile.TemporaryDirectory() as cache:
        os.environ["TOPICUTILS_CACHE"] = cache
        runner = paper_runner("paper", quick=quick, n_jobs=n_jobs)
        timings, cells = {}, []
        for stage, items in _stages(runner).items():
            if only and only not in stage:
                continue
            start = time.perf_counter()
            selections = [item for item in items if isinstance(item, tuple)]
            for item in selections:
                runner.selection_table(*item[1:])
            if len(selections) < len(items):
                results = runner.run([item for item in items if not isinstance(item, tuple)], progress=False)
                keys = ["group", "model", "features", "split"]
                per_cell = results.groupby(keys + ["task"])["fit_seconds"].first().groupby(level=keys).sum()
                cells += [dict(cell=" ".join(map(str, key)), fit_seconds=round(float(v), 2)) for key, v in per_cell.items()]
            timings[stage] = round(time.perf_counter() - start, 1)
            print(f"{stage}: {timings[stage]} s", flush=True)
    return dict(quick=quick, n_jobs=n_jobs, cores=os.cpu_count(), machine=platform.machine(), only=only,
                total_seconds=round(sum(timings.values()), 1), stages=timings, cells=cells)


def inference(n_jobs: int, repeats: int = 300) -> dict:
    """Fit each model once (quick grids) and time single-utterance predictions."""
    from topicutils.experiments.runner import CLASSIC_MODELS, SEQUENCE_MODELS, Cell, paper_runner
    from topicutils.models.registry import model

    runner = paper_runner("paper", quick=True, n_jobs=n_jobs)
    timings = {}
    for name in CLASSIC_MODELS + SEQUENCE_MODELS + ("heuristic",):
        view, X, _ = runner.task_data("all", 0, "three_class", runner.columns("all", model(name).inputs))
        one = X.iloc[view.evaluate["test"][:1]]
        member = runner.fitted(Cell("all", 0, name), "three_class").members[0]
        seconds = []
        for _ in range(repeats):
            start = time.perf_counter()
            member.predict(one)
            seconds.append(time.perf_counter() - start)
        timings[name] = dict(p50_ms=round(1000 * float(np.percentile(seconds, 50)), 3),
                             p99_ms=round(1000 * float(np.percentile(seconds, 99)), 3))
        print(name, timings[name], flush=True)
    return dict(repeats=repeats, one_decision=timings)


def one_cell(spec: str, n_jobs: int) -> dict:
    """Time one full-grid cell, ``MODEL:TASK`` on all sessions and the first split."""
    from topicutils.experiments.runner import Cell, paper_runner

    name, task_name = spec.split(":")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["TOPICUTILS_CACHE"] = cache
        runner = paper_runner("paper", n_jobs=n_jobs)
        runner.ranking("all", 0, task_name)  # the selection is timed apart
        start = time.perf_counter()
        results = runner.run_cell(Cell("all", 0, name, (task_name,)))
        seconds = time.perf_counter() - start
    print(f"{spec}: {seconds:.1f} s", flush=True)
    return dict(cell=spec, seconds=round(seconds, 1), best_params=results["best_params"].iloc[0], n_jobs=n_jobs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--inference", action="store_true")
    parser.add_argument("--cell", metavar="MODEL:TASK", help="time one full-grid cell, e.g. GRU:step1")
    parser.add_argument("--only", metavar="TEXT", help="run only the stages whose name contains TEXT, e.g. LSTM")
    parser.add_argument("--n-jobs", type=int, default=2)
    args = parser.parse_args()
    RESULTS.mkdir(exist_ok=True)
    if args.inference:
        report, name = inference(args.n_jobs), "inference"
    elif args.cell:
        report, name = one_cell(args.cell, args.n_jobs), f"cell-{args.cell.replace(':', '-')}"
    else:
        report = run(args.quick, args.n_jobs, args.only)
        name = ("quick" if args.quick else "full") + (f"-{args.only}" if args.only else "")
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import git_commit

    report.update(date=time.strftime("%Y-%m-%d"), commit=git_commit(PROJECT_ROOT))
    (RESULTS / f"{name}.json").write_text(json.dumps(report, indent=2))
    print(f"written {RESULTS / f'{name}.json'}")


if __name__ == "__main__":
    main()
