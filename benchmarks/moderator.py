"""Time one decision of the moderator end to end (an utterance's features in, a decision
out, online normalisation included), per backend, and the load time of its file.

    python benchmarks/moderator.py            # writes benchmarks/results/moderator.json

A moderator (random forest on step 1, the quick grid unless ``--full``) is trained on every
session but one; that session's utterances are decided one at a time, ``--repeats`` times,
with scikit-learn and with ONNX Runtime, on one thread. The file names the commit.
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

RESULTS = Path(__file__).resolve().parent / "results"
HELD_OUT = "2022-06-29_08-18-34"


def _latencies(moderator, rows: list[dict], participants, repeats: int) -> np.ndarray:
    """Milliseconds of each decision, the session decided ``repeats`` times from its start."""
    times = []
    for _ in range(repeats):
        moderator.start(participants)
        for row in rows:
            start = time.perf_counter()
            moderator.decide(row)
            times.append(time.perf_counter() - start)
    return np.array(times) * 1000


def main() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from topicutils.dataset import PAPER_VARIANT, load_utterances
    from topicutils.moderator import Moderator, train_moderator
    from topicutils.paths import PROJECT_ROOT
    from topicutils.profiling import git_commit

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--full", action="store_true", help="the model's full grid")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    utterances = load_utterances(**PAPER_VARIANT)
    others = sorted(set(utterances["session"]) - {HELD_OUT})
    moderator = train_moderator(utterances, sessions=others, quick=not args.full, n_jobs=1)
    session = utterances[utterances["session"] == HELD_OUT].sort_values("end")
    rows = [row.to_dict() for _, row in session.iterrows()]
    with tempfile.TemporaryDirectory() as scratch:
        path = moderator.save(Path(scratch) / "moderator.skops")
        start = time.perf_counter()
        loaded = Moderator.load(path)
        load_seconds = time.perf_counter() - start
        size = path.stat().st_size
    report = dict(commit=git_commit(PROJECT_ROOT), date=time.strftime("%Y-%m-%d %H:%M"), machine=platform.machine(),
                  cores=os.cpu_count(), model="RF", params=moderator.metadata["best_params"],
                  decisions=len(rows) * args.repeats, file_bytes=size, load_seconds=round(load_seconds, 3), backends={})
    for backend in ("sklearn", "onnx"):
        if backend == "onnx":
            loaded.use_onnx()
        ms = _latencies(loaded, rows, session["participant"].unique(), args.repeats)
        report["backends"][backend] = {"p50_ms": round(float(np.percentile(ms, 50)), 4),
                                       "p99_ms": round(float(np.percentile(ms, 99)), 4)}
        print(backend, report["backends"][backend], flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "moderator.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"load {load_seconds:.3f} s; written {RESULTS / 'moderator.json'}")


if __name__ == "__main__":
    main()
