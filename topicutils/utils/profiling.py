"""Where the time of a run goes: named spans of work, logged when asked for.

The book's benchmark (``benchmarks/book.py``) sets ``$TOPICUTILS_PROFILE`` to a file; every
:func:`timed` span of any process of the run (the notebook kernels, their worker
processes) then appends one JSON line ``{"kind": ..., "seconds": ..., ...}`` to it, and
:func:`summarise` adds them up per kind of work. Without the variable, :func:`timed`
costs nothing but a clock reading.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

#: Environment variable naming the JSON-lines file the spans are appended to.
PROFILE_ENV = "TOPICUTILS_PROFILE"


@contextmanager
def timed(kind: str, **labels):
    """Time the enclosed work as one span of ``kind`` (e.g. ``"grid search"``, with
    ``model="RF"``), logged to ``$TOPICUTILS_PROFILE`` if it is set."""
    start = time.perf_counter()
    try:
        yield
    finally:
        path = os.environ.get(PROFILE_ENV)
        if path:
            line = json.dumps(dict(kind=kind, seconds=time.perf_counter() - start, pid=os.getpid(), **labels),
                              default=str)
            with open(path, "a") as log:  # one short line per write: appends from processes do not interleave
                log.write(line + "\n")


def git_commit(root: str | os.PathLike) -> str:
    """The commit of the code in ``root``, marked ``+dirty`` when tracked files have changes,
    so that a measurement names the code it measured. The records in ``benchmarks/results/``
    are not code: a benchmark that wrote one before this one leaves the code clean."""
    def git(*args) -> str:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True).stdout.strip()
    commit = git("rev-parse", "HEAD") or "unknown"
    changed = git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)benchmarks/results")
    return commit + ("+dirty" if changed else "")


def provenance(root: str | os.PathLike) -> dict:
    """What a benchmark's results file starts with: the commit of ``root`` (:func:`git_commit`),
    the date and time, the machine's architecture, its core count and its speed now
    (:func:`probe_seconds`)."""
    return dict(commit=git_commit(root), date=time.strftime("%Y-%m-%d %H:%M"), machine=platform.machine(),
                cores=os.cpu_count(), probe_seconds=probe_seconds())


def probe_work() -> int:
    """A fixed piece of the work the book does most (a seeded decision tree fitted on fixed
    rows, on one core); its tree's node count, the same on every call."""
    import numpy as np
    from sklearn.tree import DecisionTreeClassifier

    rng = np.random.default_rng(0)
    rows = rng.normal(size=(10_000, 20))
    labels = (rows[:, 0] + rng.normal(scale=2.0, size=len(rows)) > 0).astype(int)
    return DecisionTreeClassifier(random_state=0).fit(rows, labels).tree_.node_count


def probe_seconds(repeats: int = 5) -> float:
    """The machine's speed now: the seconds :func:`probe_work` takes, at best of ``repeats``.
    Two records' times compare only as far as their probes agree: the same host can be
    slower on one day than on another, which ``cpu_stolen`` does not always show. Measured
    on a machine with nothing else running; beside other work it measures that too."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        probe_work()
        best = min(best, time.perf_counter() - start)
    return round(best, 3)


def cpu_ticks() -> tuple[int, int, int] | None:
    """The machine's (busy, all, stolen) CPU time since boot, in clock ticks, summed over its
    cores (Linux's ``/proc/stat``), or None where there is none. *Stolen* is the time a
    virtual machine's cores waited while the host ran something else: it counts as busy
    here, but none of it is this machine's work."""
    try:
        ticks = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    except (OSError, ValueError):
        return None
    return sum(ticks) - ticks[3] - ticks[4], sum(ticks), ticks[7]  # busy: all but idle and waiting for input/output


def _share(before, after, part: int) -> float | None:
    """Ticks ``part`` of :func:`cpu_ticks` between two readings, as a share of all ticks."""
    if not before or not after or after[1] <= before[1]:
        return None
    return round((after[part] - before[part]) / (after[1] - before[1]), 3)


def busy_share(before: tuple[int, int, int] | None, after: tuple[int, int, int] | None) -> float | None:
    """The share of the machine's CPU time that was busy between two :func:`cpu_ticks`."""
    return _share(before, after, 0)


def stolen_share(before: tuple[int, int, int] | None, after: tuple[int, int, int] | None) -> float | None:
    """The share of the machine's CPU time stolen by its host between two :func:`cpu_ticks`:
    how much slower the same work ran than on cores of its own (a run with 0.2 stolen had
    a fifth of its cores' time taken away)."""
    return _share(before, after, 2)


class BusyTimeline:
    """How busy the machine's cores were over a run, interval by interval: while entered, a
    thread reads :func:`cpu_ticks` every ``every`` seconds. ``samples`` lists
    ``[seconds since entering, busy share of the interval that ended then]``: where a run
    leaves a core idle, and when (empty where :func:`cpu_ticks` has nothing)."""

    def __init__(self, every: float = 10.0):
        self.every, self.samples = every, []
        self._stop = threading.Event()

    def _sample(self, began: float, before):
        now = cpu_ticks()
        share = busy_share(before, now)
        if share is not None:
            self.samples.append([round(time.perf_counter() - began, 1), share])
        return now

    def _run(self, began: float) -> None:
        before = cpu_ticks()
        while not self._stop.wait(self.every):
            before = self._sample(began, before)
        self._sample(began, before)  # the last, shorter interval

    def __enter__(self) -> BusyTimeline:
        self._thread = threading.Thread(target=self._run, args=(time.perf_counter(),), daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


class PeakMemory:
    """The peak memory of this process's descendants (a notebook's kernel and the workers
    it starts), summed over them, while entered: a thread reads their resident memory every
    ``every`` seconds. ``rss`` counts a page that two processes share (after a fork) in each
    of them; ``pss`` splits it between them (Linux only; None elsewhere). Bytes.
    ``largest`` is the peak of the largest single process (a notebook's kernel, mostly),
    so that a record tells the kernel's share from its workers'. ``timeline`` lists, every
    ``timeline_every`` seconds, ``[seconds since entering, summed rss, largest process's
    rss]`` in MB: when in a run the memory was held. ``at_peak`` says what the summed
    ``rss`` peak was made of: each process's ``[rss, file-backed]`` bytes then, largest
    first, where file-backed counts the pages of files it has mapped (the libraries, which
    every process counts again, and memory-mapped rows) and the rest is anonymous memory
    it allocated (arrays, tensors, models).

    Reading ``pss`` walks a process's page tables (some 20 ms for 500 MB), so it is read
    every ``pss_every`` samples only: its peak may miss a short one that ``rss`` saw."""

    def __init__(self, every: float = 0.5, pss_every: int = 20, timeline_every: float = 10.0):
        self.every, self.pss_every, self.rss, self.pss, self.largest = every, pss_every, 0, None, 0
        self.timeline_every, self.timeline, self.at_peak = timeline_every, [], []
        self._stop, self._samples = threading.Event(), 0
        self._began = self._next = time.perf_counter()

    def sample(self, pss: bool = True) -> None:
        """Read the descendants' resident memory now (and their ``pss`` if asked); keep the
        largest sums seen."""
        import psutil

        rss, shared, largest, processes = 0, 0, 0, []
        for process in psutil.Process().children(recursive=True):
            try:
                if pss:
                    info = process.memory_full_info()
                    shared = None if shared is None or not hasattr(info, "pss") else shared + info.pss
                else:
                    info = process.memory_info()
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):  # ended meanwhile
                continue
            rss, largest = rss + info.rss, max(largest, info.rss)
            processes.append([info.rss, getattr(info, "shared", 0)])  # shared: resident pages of files (Linux)
        if rss > self.rss:
            self.at_peak = sorted(processes, reverse=True)
        self.rss, self.largest = max(self.rss, rss), max(self.largest, largest)
        if pss and shared is not None:
            self.pss = max(self.pss or 0, shared)
        now = time.perf_counter()
        if now >= self._next:
            self.timeline.append([round(now - self._began, 1), round(rss / 2**20), round(largest / 2**20)])
            self._next = now + self.timeline_every

    def _run(self) -> None:
        while not self._stop.wait(self.every):
            self._samples += 1
            self.sample(pss=self._samples % self.pss_every == 1)

    def __enter__(self) -> PeakMemory:
        self._began = self._next = time.perf_counter()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def peak_parts_mb(self) -> dict:
        """What the summed peak was made of, in MB: anonymous and file-backed memory summed
        over the processes, and each process's ``[rss, file-backed]`` (largest first)."""
        mb = [[round(r / 2**20), round(f / 2**20)] for r, f in self.at_peak]
        return {"anonymous_mb": sum(r - f for r, f in mb), "file_backed_mb": sum(f for _, f in mb), "processes_mb": mb}


def read_spans(path: str | os.PathLike) -> pd.DataFrame:
    """The spans logged to a profile file, one row each."""
    lines = Path(path).read_text().splitlines() if Path(path).is_file() else []
    return pd.DataFrame([json.loads(line) for line in lines if line.strip()])


def summarise(spans: pd.DataFrame, by=("kind", "model")) -> pd.DataFrame:
    """Total seconds and count of the spans per kind of work (and model, where named),
    longest first. Spans inside worker processes overlap in wall time: the totals are
    work, not elapsed time."""
    if spans.empty:
        return pd.DataFrame(columns=[*by, "seconds", "count"])
    keys = [k for k in by if k in spans.columns]
    table = spans.fillna({k: "" for k in keys}).groupby(keys)["seconds"].agg(["sum", "count"]).reset_index()
    return table.rename(columns={"sum": "seconds"}).sort_values("seconds", ascending=False, ignore_index=True)
