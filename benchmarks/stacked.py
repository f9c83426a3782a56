"""Time the stacked training of the torch networks on real data, as the book trains
them: every fold fit of the settings given (one by default), for both steps over ``--seeds``
seeds of the paper's split, trained in stacks (:func:`topicutils.models.nn.stacked.fit_together`) in
one process.

    python benchmarks/stacked.py                  # GRU and LSTM at the grid's widest, smallest-batch setting
    python benchmarks/stacked.py --hidden 8 --batch 32 --name stacked-light
    python benchmarks/stacked.py --hidden 8 16 32 --stack-by batch_size hidden_size   # one stack per width
    python benchmarks/stacked.py --models MLP --hidden 16 64 128   # one-layer MLPs of these sizes
    TOPICUTILS_FUSED=0 python benchmarks/stacked.py --name stacked-python   # the recurrence's Python loop

Per model: wall seconds (the fastest of ``--repeats`` runs, every run listed), the fits
(members of the stacks), the epochs they ran (mean; a stack runs until its last member
stops) and the milliseconds per member-epoch, with the commit, the settings that split
the fits into stacks (``--stack-by``) and the recurrence used (compiled, or the Python
loop). Writes ``benchmarks/results/stacked.json`` (or ``--name``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    from topicutils.experiments.runner import Cell, paper_runner
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="+", default=["GRU", "LSTM"])
    parser.add_argument("--hidden", type=int, nargs="+", default=[32])
    parser.add_argument("--batch", type=int, nargs="+", default=[8])
    parser.add_argument("--stack-by", nargs="*", default=None, help="settings whose fits go in separate stacks "
                        "(default: the classifier's own stack_by)")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--features", default="all")
    parser.add_argument("--repeats", type=int, default=2, help="runs per model; the fastest is reported (this VM's "
                        "wall times vary up to twofold from run to run)")
    parser.add_argument("--name", default="stacked")
    args = parser.parse_args()
    from topicutils.models.nn import fused_recurrent
    from topicutils.models.nn.mlp import StackableMLPClassifier
    from topicutils.models.nn.recurrent import RecurrentClassifier

    classes = {"MLP": StackableMLPClassifier}
    stack_by = {}
    for name in args.models:
        kind = classes.get(name, RecurrentClassifier)
        if args.stack_by is not None:
            kind.stack_by = tuple(args.stack_by)
        stack_by[name] = list(kind.stack_by)
    report = dict(**provenance(PROJECT_ROOT), hidden=args.hidden,
                  batch=args.batch, seeds=args.seeds, features=args.features,
                  recurrence="compiled" if fused_recurrent.available() else "Python loop", models={})
    for name in args.models:
        sizes = {"hidden_layer_sizes": [(h,) for h in args.hidden]} if name == "MLP" else {"hidden_size": args.hidden}
        setting = {**sizes, "batch_size": args.batch}
        times = []
        for _ in range(args.repeats):
            runner = paper_runner("paper", n_seeds=args.seeds, n_jobs=1, grids={name: setting})
            cells = [Cell("all", split, name, ("step1", "step2"), args.features) for split in runner.split_indices()]
            start = time.perf_counter()
            runner.search_stacked(cells, progress=False)
            times.append(round(time.perf_counter() - start, 1))
        searches = [search for search, _ in runner._searched.values()]
        epochs = np.concatenate([search.cv_results_["mean_epochs"] * len(search.folds_) for search in searches])
        fits = sum(len(search.settings_) * len(search.folds_) for search in searches)
        report["models"][name] = dict(seconds=min(times), runs=times, fits=fits, stack_by=stack_by[name],
                                      mean_epochs=round(float(epochs.sum() / fits), 1),
                                      ms_per_member_epoch=round(float(min(times) / epochs.sum() * 1000), 1))
        print(name, report["models"][name], flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / (args.name + '.json')}")


if __name__ == "__main__":
    main()
