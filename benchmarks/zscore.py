"""Time the per-participant z-score (``ParticipantScaler``), which every fold model runs
on its training rows and on each evaluation set: fit on every session but one, transform
the training rows and the held-out session (whose participants are unseen, z-scored with
their own statistics as the session-wise study does).

    python benchmarks/zscore.py        # writes benchmarks/results/zscore.json

Milliseconds per call, the median of ``--repeats`` calls, with the commit.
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


def _ms(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return round(float(np.median(times)) * 1000, 2)


def main() -> None:
    from topicutils.data.dataset import load_utterances
    from topicutils.data.features import feature_set
    from topicutils.protocol.preprocessing import ParticipantScaler
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import git_commit

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    utterances = load_utterances()
    columns = feature_set("all")
    X = utterances[columns + ["participant"]]
    held = (utterances["session"] == utterances["session"].iloc[0]).to_numpy()
    train, heldout = X[~held], X[held]
    scaler = ParticipantScaler(columns, unseen="own", unseen_rows=heldout).fit(train)
    report = dict(commit=git_commit(PROJECT_ROOT), date=time.strftime("%Y-%m-%d %H:%M"), machine=platform.machine(),
                  cores=os.cpu_count(), rows=dict(train=int(len(train)), heldout=int(len(heldout))),
                  features=len(columns), repeats=args.repeats,
                  ms=dict(fit=_ms(lambda: ParticipantScaler(columns, unseen_rows=heldout).fit(train), args.repeats),
                          transform_train=_ms(lambda: scaler.transform(train), args.repeats),
                          transform_heldout=_ms(lambda: scaler.transform(heldout), args.repeats)))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "zscore.json").write_text(json.dumps(report, indent=2) + "\n")
    print(report["ms"], f"written {RESULTS / 'zscore.json'}")


if __name__ == "__main__":
    main()
