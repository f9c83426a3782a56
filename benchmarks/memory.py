"""Where a session-wise study's memory goes: one model's study on a few held-out sessions
at chapter 09's full grids, with this process's and its workers' resident memory read every
half second, and what the runner keeps once the study is done.

    python benchmarks/memory.py                      # the GRU on 6 held-out sessions
    python benchmarks/memory.py --models LSTM MLP --sessions 4
    python benchmarks/memory.py --before /tmp/old    # a worktree of an older commit first, in turn
    python benchmarks/memory.py --env MALLOC_MMAP_THRESHOLD_=65536   # without, then with a setting

Each run is a process of its own, from an empty cache (a temporary folder). Writes
``benchmarks/results/memory.json`` (or ``--name``): per run, the commit, the environment
variables it was given (``env``), the seconds (wall; the CPU's, of the run and its workers,
in user code and in the system's: ``user_seconds``, ``system_seconds``), the peak resident
memory of the study's process and of its workers (summed), the memory the process still
holds after the study, and the pickled size of what the runner keeps of its searches
(``_searched``) and fitted models (``_fitted``).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def _peak(stop: threading.Event, peak: dict) -> None:
    import psutil

    me = psutil.Process()
    while not stop.wait(0.5):
        workers = 0
        for child in me.children(recursive=True):
            try:
                workers += child.memory_info().rss
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
        mine = me.memory_info().rss
        peak.update(process=max(peak["process"], mine), workers=max(peak["workers"], workers),
                    total=max(peak["total"], mine + workers))


def profile(models, sessions: int, n_jobs: int) -> dict:
    """Run the study and return what was measured."""
    import psutil

    from topicutils.studies.generalization import STUDY_TASKS, held_out, run_study, session_runner

    light = {"hidden_size": [16, 32], "batch_size": [32]}  # chapter 09's grids of the recurrent networks
    peak, stop = dict(process=0, workers=0, total=0), threading.Event()
    watcher = threading.Thread(target=_peak, args=(stop, peak), daemon=True)
    watcher.start()
    start = time.perf_counter()
    runner = session_runner("public", n_jobs=n_jobs, grids={"GRU": light, "LSTM": light})
    run_study(runner, list(models), held_out(runner)[:sessions], tasks=STUDY_TASKS, rule=None)
    seconds = time.perf_counter() - start
    stop.set()
    watcher.join()
    def mb(b):
        return round(b / 1e6)
    kept = {name: mb(len(pickle.dumps(getattr(runner, name), protocol=5))) for name in ("_searched", "_fitted")}
    return dict(models=list(models), sessions=sessions, n_jobs=n_jobs, seconds=round(seconds, 1),
                peak_process_mb=mb(peak["process"]), peak_workers_mb=mb(peak["workers"]),
                peak_total_mb=mb(peak["total"]), after_mb=mb(psutil.Process().memory_info().rss),
                kept_pickled_mb=kept)


def run(tree: Path, models, sessions: int, n_jobs: int, settings: dict[str, str] | None = None) -> dict:
    """One run, in a new process on the code of ``tree`` (a checkout of the project), with
    the environment variables ``settings`` added (its workers inherit them)."""
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=tree, check=True).stdout.strip()
    with tempfile.TemporaryDirectory() as scratch:
        env = os.environ | (settings or {}) | {"TOPICUTILS_CACHE": scratch, "PYTHONPATH": str(tree)}
        code = (f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from memory import profile; "
                f"print(json.dumps(profile({list(models)!r}, {sessions}, {n_jobs})))")
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tree, capture_output=True, text=True, check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # with its workers, which it waited for
    return dict(commit=commit, date=time.strftime("%Y-%m-%d %H:%M"), env=settings or {},
                **json.loads(out.stdout.strip().splitlines()[-1]),
                user_seconds=round(after.ru_utime - before.ru_utime, 1),
                system_seconds=round(after.ru_stime - before.ru_stime, 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="+", default=["GRU"])
    parser.add_argument("--sessions", type=int, default=6)
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--before", type=Path, help="a worktree of an older commit, run first")
    parser.add_argument("--env", nargs="+", default=[], metavar="NAME=VALUE",
                        help="environment variables of a second run, after one without them (e.g. the allocator's)")
    parser.add_argument("--name", default="memory")
    args = parser.parse_args()
    if any("=" not in pair for pair in args.env):
        parser.error(f"--env takes NAME=VALUE pairs, not {' '.join(p for p in args.env if '=' not in p)}")
    here = Path(__file__).resolve().parent.parent
    trees = ([(args.before, {})] if args.before else []) + [(here, {})]
    if args.env:
        trees.append((here, dict(pair.split("=", 1) for pair in args.env)))
    report = dict(machine=platform.machine(), cores=os.cpu_count(),
                  runs=[run(tree, args.models, args.sessions, args.n_jobs, settings) for tree, settings in trees])
    path = RESULTS / f"{args.name}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    print(f"written {path}")


if __name__ == "__main__":
    main()
