"""Time one decision of the moderator end to end (an utterance's features in, a decision
out, online normalisation included), per backend, and the load time of its file.

    python benchmarks/moderator.py            # writes benchmarks/results/moderator.json

Three moderators (the default model on the aggregated features, ``DEFAULT_MODEL``, the
same with the discussion's state, whose decisions keep the state too, and a GRU on the 4 Hz
sequences, step 1, with their full grids as ``python -m topicutils train`` fits them, the
quick grids with ``--quick``) are trained on every session but one; that
session's utterances are decided one at a time, ``--repeats`` times after one untimed
pass (a robot's process is warm after its first decisions), with the model's own library
(scikit-learn, PyTorch) and with ONNX Runtime, on one thread. The GRU
sees the rows whose sequences are complete (it refuses missing samples). The file names
the commit.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
HELD_OUT = "2022-06-29_08-18-34"


def _latencies(moderator, rows: list[dict], participants, repeats: int) -> np.ndarray:
    """Milliseconds of each decision, the session decided ``repeats`` times from its start
    after one untimed pass."""
    moderator.start(participants)
    for row in rows:  # untimed
        moderator.decide(row)
    times = []
    for _ in range(repeats):
        moderator.start(participants)
        for row in rows:
            start = time.perf_counter()
            moderator.decide(row)
            times.append(time.perf_counter() - start)
    return np.array(times) * 1000


def _measure(moderator, load, suffix: str, rows: list[dict], participants, repeats: int) -> dict:
    """Save and load the moderator (timed), then time its decisions with each backend."""
    with tempfile.TemporaryDirectory() as scratch:
        path = moderator.save(Path(scratch) / f"moderator{suffix}")
        start = time.perf_counter()
        loaded = load(path)
        load_seconds = time.perf_counter() - start
        size = path.stat().st_size
    report = dict(params=moderator.metadata["best_params"], decisions=len(rows) * repeats, file_bytes=size,
                  load_seconds=round(load_seconds, 3), backends={})
    for backend in (loaded.backend, "onnx"):
        if backend == "onnx":
            loaded.use_onnx()
        ms = _latencies(loaded, rows, participants, repeats)
        report["backends"][backend] = {"p50_ms": round(float(np.percentile(ms, 50)), 4),
                                       "p99_ms": round(float(np.percentile(ms, 99)), 4)}
        print(moderator.metadata["model"], backend, report["backends"][backend], flush=True)
    return report


def _pin_to_one_core() -> int | None:
    """Run this process on one core (the last; Linux), as a robot's decision loop would
    have one, so the latencies are not those of a process the scheduler moves around."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def main() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from topicutils.data.dataset import PAPER_VARIANT, load_utterances
    from topicutils.data.sequences import load_sequences, wide_sequences
    from topicutils.data.state import load_with_state
    from topicutils.robot.moderator import DEFAULT_MODEL, Moderator, train_moderator
    from topicutils.robot.sequence_moderator import SequenceModerator, sequence_utterance, train_sequence_moderator
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="the models' quick grids")
    parser.add_argument("--repeats", type=int, default=20, help="passes over the session timed")
    args = parser.parse_args()
    utterances = load_utterances(**PAPER_VARIANT)
    others = sorted(set(utterances["session"]) - {HELD_OUT})
    session = utterances[utterances["session"] == HELD_OUT].sort_values("end")
    participants = session["participant"].unique()
    report = dict(**provenance(PROJECT_ROOT), held_out=HELD_OUT, grids="quick" if args.quick else "full", models={})
    forest = train_moderator(utterances, model=DEFAULT_MODEL, sessions=others, quick=args.quick, n_jobs=2)
    with_state = load_with_state(**PAPER_VARIANT)
    knows = train_moderator(with_state, model=DEFAULT_MODEL, features="all+state", sessions=others, quick=args.quick,
                            n_jobs=2)
    sequences = load_sequences(utterances)
    wide = wide_sequences(sequences.values, sequences.signals, index=utterances.index)
    complete = sequences.complete
    gru = train_sequence_moderator(utterances[complete].reset_index(drop=True), wide[complete].reset_index(drop=True),
                                   sessions=others, quick=args.quick, n_jobs=2)
    report["pinned_core"] = _pin_to_one_core()  # after the training, which may use every core
    report["models"][DEFAULT_MODEL] = _measure(forest, Moderator.load, ".skops", [r.to_dict() for _, r in session.iterrows()],
                                               participants, args.repeats)
    stated = with_state.loc[session.index]
    report["models"][f"{DEFAULT_MODEL} with the state"] = _measure(knows, Moderator.load, ".skops",
                                                                  [r.to_dict() for _, r in stated.iterrows()],
                                                                  participants, args.repeats)
    rows = [sequence_utterance(row, wide.loc[i]) for i, row in session.iterrows() if complete[i]]
    report["models"]["GRU"] = _measure(gru, SequenceModerator.load, ".zip", rows, participants, args.repeats)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "moderator.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {RESULTS / 'moderator.json'}")


if __name__ == "__main__":
    main()
