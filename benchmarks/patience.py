"""What the torch networks' early stopping costs: for the book's stacked fits of each
setting given (every fold of both steps, over ``--seeds`` seeds of the paper's split),
the epochs each fit ran with its patience (10, as scikit-learn's MLP's
``n_iter_no_change``; the paper gives none) and what a smaller patience would have run
and kept.

    python benchmarks/patience.py        # GRU and LSTM at hidden sizes 8 and 32, batches 8 and 32, one seed
    python benchmarks/patience.py --models MLP --hidden 16 64 --batch 8 --name patience-mlp

A fit stopped with patience p is the same fit as with patience 10 up to its stop: its
seeds, batches and dropout masks do not depend on when it stops (up to the last bits that
the other members of its stack move). So each fit's history (its validation loss per
epoch) tells, for each p, the epochs it would have run (member-epochs: what the training
costs) and the epoch whose weights it would have kept; a fit keeps another epoch only
where a better validation loss came more than p epochs after the one before it. Per
model, setting and patience: the member-epochs against those of the patience trained
with, the share of fits that keep the same epoch, and the kept epochs' mean validation
macro F1. Writes ``benchmarks/results/patience.json`` (or ``--name``) with the commit.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def stopped(history: list[dict], patience: int) -> tuple[int, int]:
    """The epochs run and the index of the epoch kept, for ``patience``, as
    :func:`topicutils.models.nn.stacked.fit_together` stops (a better loss is lower by 1e-6)."""
    best, waited, kept = np.inf, 0, 0
    for epoch, entry in enumerate(history):
        if entry["val_loss"] < best - 1e-6:
            best, waited, kept = entry["val_loss"], 0, epoch
        else:
            waited += 1
            if waited >= patience:
                return epoch + 1, kept
    return len(history), kept


def patience_table(fits, patiences) -> dict:
    """Per patience: the member-epochs the ``fits`` would have run (and their share of what
    they ran), the share that keep the epoch they kept, the kept epochs' mean validation F1."""
    trained = fits[0].patience
    base = [stopped(f.history_, trained) for f in fits]
    if any(len(f.history_) != epochs for f, (epochs, _) in zip(fits, base)):
        raise RuntimeError(f"a fit's history does not end where its patience {trained} stops it")
    rows = {}
    for p in sorted({*patiences, trained}):
        runs = [stopped(f.history_, p) for f in fits]
        rows[str(p)] = dict(member_epochs=int(sum(e for e, _ in runs)),
                            share_of_trained=round(sum(e for e, _ in runs) / sum(e for e, _ in base), 3),
                            same_epoch_kept=round(float(np.mean([k == b for (_, k), (_, b) in zip(runs, base)])), 3),
                            mean_val_f1=round(float(np.mean([f.history_[k]["val_f1"] for f, (_, k) in zip(fits, runs)])),
                                              4))
    best = [k + 1 for _, k in base]
    return dict(fits=len(fits), trained_patience=trained, best_epoch_mean=round(float(np.mean(best)), 2),
                best_epoch_max=int(max(best)), by_patience=rows)


def main() -> None:
    from topicutils.experiments.runner import Cell, paper_runner
    from topicutils.models.registry import MODELS
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="+", default=["GRU", "LSTM"])
    parser.add_argument("--hidden", type=int, nargs="+", default=[8, 32])
    parser.add_argument("--batch", type=int, nargs="+", default=[8, 32])
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--patience", type=int, nargs="+", default=[2, 3, 5, 7])
    parser.add_argument("--name", default="patience")
    args = parser.parse_args()
    for name in args.models:  # before any training: a history tells nothing of a larger patience
        trained = MODELS[name].make(0).patience
        if max(args.patience) > trained:
            parser.error(f"{name} trains with patience {trained}: its histories tell nothing of a larger one")
    report = dict(**provenance(PROJECT_ROOT), seeds=args.seeds, models={})
    for name in args.models:
        report["models"][name] = {}
        for hidden, batch in itertools.product(args.hidden, args.batch):
            size = {"hidden_layer_sizes": [(hidden,)]} if name == "MLP" else {"hidden_size": [hidden]}
            runner = paper_runner("paper", n_seeds=args.seeds, n_jobs=1, grids={name: {**size, "batch_size": [batch]}})
            runner.search_stacked([Cell("all", split, name, ("step1", "step2"), "all") for split in runner.split_indices()],
                                  progress=False)
            fits = [pipeline.steps[-1][1] for search, _ in runner._searched.values()  # one setting: every fit is kept
                    for pipeline in search.best_estimators_]
            table = report["models"][name][f"hidden {hidden}, batch {batch}"] = patience_table(fits, args.patience)
            print(name, hidden, batch, table, flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / (args.name + '.json')}")


if __name__ == "__main__":
    main()
