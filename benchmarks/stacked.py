"""Time the stacked training of the recurrent networks on real data, as the book trains
them: every fold fit of one grid setting, for both steps over ``--seeds`` seeds of the
paper's split, trained together (:func:`topicutils.stacked.fit_together`) in one process.

    python benchmarks/stacked.py                  # GRU and LSTM at the grid's widest, smallest-batch setting
    python benchmarks/stacked.py --hidden 8 --batch 32 --name stacked-light

Per model: wall seconds (the fastest of ``--repeats`` runs, every run listed), the fits (members of the stack), the epochs they ran (mean and
largest: a stack runs until its last member stops) and the milliseconds per member-epoch,
with the commit. Writes ``benchmarks/results/stacked.json`` (or ``--name``).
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
    from topicutils.experiments import Cell, paper_runner
    from topicutils.paths import PROJECT_ROOT
    from topicutils.profiling import git_commit

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="+", default=["GRU", "LSTM"])
    parser.add_argument("--hidden", type=int, default=32)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--features", default="all")
    parser.add_argument("--repeats", type=int, default=2, help="runs per model; the fastest is reported (this VM's "
                        "wall times vary up to twofold from run to run)")
    parser.add_argument("--name", default="stacked")
    args = parser.parse_args()
    setting = {"hidden_size": [args.hidden], "batch_size": [args.batch]}
    report = dict(commit=git_commit(PROJECT_ROOT), date=time.strftime("%Y-%m-%d %H:%M"), machine=platform.machine(),
                  cores=os.cpu_count(), setting=setting, seeds=args.seeds, features=args.features, models={})
    for name in args.models:
        times = []
        for _ in range(args.repeats):
            runner = paper_runner("paper", n_seeds=args.seeds, n_jobs=1, grids={name: setting})
            cells = [Cell("all", split, name, ("step1", "step2"), args.features) for split in runner.split_indices()]
            start = time.perf_counter()
            runner.search_stacked(cells, progress=False)
            times.append(round(time.perf_counter() - start, 1))
        epochs = np.array([fold[-1].n_epochs_ for search, _ in runner._searched.values() for fold in search.best_estimators_])
        report["models"][name] = dict(seconds=min(times), runs=times, fits=int(len(epochs)),
                                      mean_epochs=round(float(epochs.mean()), 1), max_epochs=int(epochs.max()),
                                      ms_per_member_epoch=round(min(times) / epochs.sum() * 1000, 1))
        print(name, report["models"][name], flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / (args.name + '.json')}")


if __name__ == "__main__":
    main()
