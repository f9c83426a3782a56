"""Time one mini-batch (forward and backward pass) of a recurrent stack, with the members
of each hidden size in a stack of their own against all of them in one stack padded to
the widest, for growing numbers of members per size.

    python benchmarks/widths.py                    # GRU and LSTM, widths 8 16 32, batch 8
    python benchmarks/widths.py --cells gru --members 10 50

It decides whether :class:`topicutils.models.nn.recurrent.RecurrentClassifier` stacks its hidden
sizes apart (``stack_by``): one stack pays the per-operation overhead once, but computes
every member at the widest size. Synthetic inputs of the book's shape (17 steps, 30
signals); per case the fastest of ``--repeats`` timings of ``--batches`` batches, one torch
thread, as a grid search trains. Writes ``benchmarks/results/widths.json`` with the commit.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import torch

RESULTS = Path(__file__).resolve().parent / "results"


def batch_ms(widths, cell: str, batch: int, n_inputs: int, batches: int, repeats: int) -> float:
    """Fastest mean wall time (ms) of one training batch of a stack of ``widths``."""
    from topicutils.models.nn.recurrent import RecurrentStack

    stack = RecurrentStack(n_inputs, widths, 2, cell, [torch.Generator().manual_seed(k) for k in range(len(widths))])
    m, width = len(widths), max(widths)
    x = torch.randn(m, batch, 17, n_inputs)
    input_mask, state_mask = torch.ones(m, batch, n_inputs), torch.ones(m, batch, width)

    def one():
        stack(x, input_mask, state_mask).sum().backward()

    for _ in range(3):
        one()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(batches):
            one()
        best = min(best, (time.perf_counter() - start) / batches * 1000)
    return round(best, 2)


def main() -> None:
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import git_commit

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cells", nargs="+", default=["gru", "lstm"])
    parser.add_argument("--widths", type=int, nargs="+", default=[8, 16, 32])
    parser.add_argument("--members", type=int, nargs="+", default=[5, 10, 25, 50, 100, 200], help="members per width")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--inputs", type=int, default=30)
    parser.add_argument("--batches", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--name", default="widths")
    args = parser.parse_args()
    torch.set_num_threads(1)
    report = dict(commit=git_commit(PROJECT_ROOT), date=time.strftime("%Y-%m-%d %H:%M"), machine=platform.machine(),
                  cores=os.cpu_count(), widths=args.widths, batch=args.batch, inputs=args.inputs, rows=[])
    timing = dict(batch=args.batch, n_inputs=args.inputs, batches=args.batches, repeats=args.repeats)
    for cell in args.cells:
        for m in args.members:
            apart = sum(batch_ms([w] * m, cell, **timing) for w in args.widths)
            together = batch_ms([w for w in args.widths for _ in range(m)], cell, **timing)
            row = dict(cell=cell, members_per_width=m, apart_ms=round(apart, 2), together_ms=together,
                       together_over_apart=round(together / apart, 2))
            report["rows"].append(row)
            print(row, flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / (args.name + '.json')}")


if __name__ == "__main__":
    main()
