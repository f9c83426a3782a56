"""Stream a three-person discussion (16 kHz) into a live moderator on one core: how much
faster than real time it runs, how long after its due time each decision comes out, and
whether its memory stays flat over an hour.

    python benchmarks/live.py                    # writes benchmarks/results/live.json
    python benchmarks/live.py --minutes 5 --realtime-minutes 1 --name live-try

The discussion is a synthetic session (:func:`topicutils.extraction.synthetic.synthetic_session`)
played over and over, its times running on, so the stream is as long as asked while only
one session's audio is held; each chunk's body frames come with its audio (those of
:func:`topicutils.live.body.frames_with`, cut from the session's frames, their times moved
on once a pass: what the tracker's driver would hand over, at no cost of the moderator's). The moderator
is the default one (:data:`topicutils.robot.moderator.DEFAULT_MODEL`, its quick grid, step
1), trained on the paper's sessions. The process is pinned to one core with one thread
(openSMILE's thread shares it).

The record has one entry per pass, with the commit:

- **fast** passes, fed as fast as the moderator takes the chunks (the hour with ONNX
  Runtime, as ``live --onnx`` decides, and ten minutes with scikit-learn):
  ``real_time_factor``, the stream's seconds over the wall seconds of feeding it,
  openSMILE's thread included; ``rss_mb``, the resident memory every five minutes of the
  stream. (Fed this fast, a decision comes a few wall milliseconds after its utterance's
  end and waits for openSMILE; at the stream's pace it does not.)
- **real-time** passes, with ONNX Runtime, fed at the stream's pace in chunks of 10, 20
  and 100 ms, each chunk once its last sample is due, with its body frames, said to be
  all up to its end (``until``): ``latency_ms``, from the moment a decision was due (the
  wall time its audio was due to arrive) to the moment the call that made it returned.
  It holds the wait for the chunk that brings the audio to
  :data:`topicutils.live.acoustics.LOOKAHEAD` past the due time, which a smaller chunk
  shortens, and the call itself: ``decision_ms``, the
  wall time of each call that made a decision, ``late_ms``, how long after its audio
  was due that call began (the earlier chunks' calls still running), and ``ended_ms``,
  of each call that heard an utterance end (it hands the utterance to openSMILE's thread).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread, before numpy and torch load
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def _rss_mb() -> float:
    """The process's resident memory now, MB."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def _percentiles(values) -> dict[str, float]:
    return {q: round(float(np.percentile(values, p)), 1) for q, p in (("p50", 50), ("p95", 95), ("p99", 99),
                                                                        ("max", 100))}


def stream(moderator, folder: Path, minutes: float, chunk: float, realtime: bool = False) -> dict:
    """Play the recording in ``folder`` over and over for ``minutes`` of stream, in chunks
    of ``chunk`` seconds, into a :class:`topicutils.live.stream.LiveModerator`, as fast as
    it goes or at the stream's pace (``realtime``); return the measures of the module's
    docstring."""
    from tqdm.auto import tqdm

    from topicutils.extraction import body
    from topicutils.extraction.voice import read_channels
    from topicutils.live.body import frames_with
    from topicutils.live.stream import LiveModerator

    channels, rate = read_channels(sorted(folder.glob("*.wav")))
    joints = body.read_body_tracking(folder / "body.json")
    live = LiveModerator(moderator, [f"p{k}" for k in range(len(channels))], rate,
                         body.match_bodies(joints, len(channels)))
    size, total = int(chunk * rate), minutes * 60.0
    starts = range(0, channels.shape[1] - size + 1, size)
    joints = joints.sort_values("time", kind="mergesort", ignore_index=True)
    times = joints["time"].to_numpy()
    # each chunk's frames (those of frames_with) as rows first to last, worked out before the clock runs
    pieces = [(at, np.searchsorted(times, at / rate), np.searchsorted(times, (at + size) / rate)) for at in starts]
    assert all(frames_with(joints, at, size, rate).index.equals(joints.index[first:last]) for at, first, last in pieces)
    per_pass = len(pieces) * size / rate
    calls, late, ended, latencies, kinds, memory = [], [], [], [], {}, []
    next_sample, began = 0.0, time.perf_counter()
    with tqdm(total=round(total), unit="s", desc=f"stream, {chunk * 1000:.0f} ms chunks") as bar:
        for n in range(int(np.ceil(total / per_pass))):
            offset = n * per_pass
            shifted = joints.assign(time=times + offset)  # this pass's times, once: the frames come on
            for at, first, last in pieces:
                t = offset + at / rate
                if t >= total:
                    break
                if realtime:  # this chunk's audio is all in at its end
                    time.sleep(max(0.0, began + t + chunk - time.perf_counter()))
                started = time.perf_counter()
                events = live.body(shifted.iloc[first:last], until=t + size / rate)
                for k, signal in enumerate(channels):
                    events += live.audio(k, signal[at:at + size], t)
                done = time.perf_counter()
                for event in events:
                    kinds[event.kind] = kinds.get(event.kind, 0) + 1
                decisions = [e for e in events if e.kind == "decision"]
                if decisions:
                    calls.append((done - started) * 1000)
                    late.append((started - began - t - chunk) * 1000)
                    latencies += [(done - began - e.due) * 1000 for e in decisions]
                if any(e.kind == "utterance_ended" for e in events):
                    ended.append((done - started) * 1000)
                if t >= next_sample:
                    memory.append((round(t / 60, 1), round(_rss_mb(), 1)))
                    next_sample += 300.0
                bar.update(round(t + chunk) - bar.n)
    live.close()  # openSMILE's last runs too
    wall = time.perf_counter() - began
    memory.append((round(total / 60, 1), round(_rss_mb(), 1)))
    report = {"pace": "real time" if realtime else "fast", "backend": moderator.backend, "chunk_seconds": chunk,
              "stream_seconds": round(total, 1), "events": kinds}
    if realtime:
        return report | {"latency_ms": _percentiles(latencies), "decision_ms": _percentiles(calls),
                         "late_ms": _percentiles(late), "ended_ms": _percentiles(ended)}
    return report | {"wall_seconds": round(wall, 1), "real_time_factor": round(total / wall, 1), "rss_mb": memory}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="the ONNX fast pass's stream (default: an hour)")
    parser.add_argument("--realtime-minutes", type=float, default=3.0, help="each real-time pass's stream")
    parser.add_argument("--name", default="live", help="the results file's name (default: live)")
    args = parser.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    import torch

    torch.set_num_threads(1)
    from topicutils.data.dataset import PAPER_VARIANT, load_utterances
    from topicutils.extraction.synthetic import synthetic_session
    from topicutils.robot.moderator import DEFAULT_MODEL, Moderator, train_moderator

    trained = train_moderator(load_utterances(**PAPER_VARIANT), model=DEFAULT_MODEL, quick=True, n_jobs=1)
    with tempfile.TemporaryDirectory() as folder:
        saved = trained.save(Path(folder) / "moderator.skops")
        synthetic_session(Path(folder) / "recording", n_utterances=12, seed=3)
        recording = Path(folder) / "recording"
        passes = [stream(Moderator.load(saved).use_onnx(), recording, args.minutes, 0.1),
                  stream(Moderator.load(saved), recording, min(args.minutes, 10.0), 0.1)]
        passes += [stream(Moderator.load(saved).use_onnx(), recording, args.realtime_minutes, chunk, realtime=True)
                   for chunk in (0.01, 0.02, 0.1)]
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                            cwd=Path(__file__).parent).stdout.strip()
    report = {"commit": commit, "date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.machine(),
              "cores": 1, "participants": 3, "rate": 16000, "model": DEFAULT_MODEL, "quick_grid": True,
              "passes": passes}
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{args.name}.json"
    path.write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps([{k: v for k, v in p.items() if k != "rss_mb"} for p in passes], indent=1), f"\nwritten {path}")


if __name__ == "__main__":
    main()
