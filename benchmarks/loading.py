"""Time reading the dataset: the utterances of every session (``load_utterances``, the
public data and the paper's variant) and the 4 Hz sequences parsed from their JSON files
without the parsed-arrays cache (``load_sequences(..., use_cache=False)``), which every
notebook, worker and test process that loads the data pays.

    python benchmarks/loading.py                 # writes benchmarks/results/loading.json
    PYTHONPATH=/path/to/other/checkout python benchmarks/loading.py --name loading-other

The median and every run of ``--repeats`` calls (seconds), with the commit of the code it
imported (run it with another checkout first on the path to time that one).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def _timed(call, repeats: int) -> dict:
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        runs.append(round(time.perf_counter() - start, 3))
    return dict(median=statistics.median(runs), runs=runs)


def main() -> None:
    from topicutils.data.dataset import PAPER_VARIANT, load_utterances
    from topicutils.data.sequences import load_sequences
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--name", default="loading", help="results file name, without .json")
    args = parser.parse_args()
    utterances = load_utterances()
    report = dict(**provenance(PROJECT_ROOT), repeats=args.repeats, rows=len(utterances), seconds={
        "load_utterances (public)": _timed(load_utterances, args.repeats),
        "load_utterances (paper)": _timed(lambda: load_utterances(**PAPER_VARIANT), args.repeats),
        "load_sequences, parsed": _timed(lambda: load_sequences(utterances, use_cache=False), args.repeats),
    })
    for what, timing in report["seconds"].items():
        print(f"{what}: {timing['median']} s", flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / args.name}.json")


if __name__ == "__main__":
    main()
