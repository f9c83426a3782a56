"""Where the cores' time goes under a command, by native library: ``perf record`` over
every core (Linux ``perf``), summarised as shares of the samples.

    python benchmarks/native.py --name native-quick -- python benchmarks/book.py --quick --jobs 2 --name /tmp/quick
    python benchmarks/native.py --name native-quick --data perf.data --commit <sha>   # a recording made before

The shares show what no Python profiler sees: time in OpenMP's runtime (``libgomp``:
threads spinning at the end of a parallel operation, a waste where processes share the
cores), in the kernel (page faults, idle), in Python's interpreter, in torch, libsvm or
NumPy; by function, what within them (MKL's matrix products inside torch, libsvm's
solver, the compiled recurrence's gates, the tree builder). Per thread (the busiest), its
process, its share of all samples, its OpenMP share and the seconds from the recording's
start of its first and last sample (which tell a notebook's kernel from its workers).
Writes ``benchmarks/results/<name>.json`` with the commit of the code measured
(``--commit`` for a recording made before; by default this checkout's).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
SHARE = re.compile(r"^\s*([\d.]+)%\s+(.*?)\s*$")


def shares(data: Path, sort: str) -> list[tuple[float, list[str]]]:
    """perf's report of ``data`` by ``sort`` keys: (percent of samples, the keys) per line."""
    out = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--sort", sort, "--stdio", "-g", "none"],
                         capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        match = SHARE.match(line)
        if match and not line.lstrip().startswith("#"):
            rows.append((float(match.group(1)), match.group(2).split()))
    return rows


def lifetimes(data: Path) -> dict[str, tuple[str, float, float]]:
    """Each thread's process and its first and last sample, in seconds from the recording's first."""
    out = subprocess.run(["perf", "script", "-i", str(data), "-F", "pid,tid,time"], capture_output=True, text=True,
                         check=True).stdout
    spans: dict[str, list] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and "/" in parts[0]:
            pid, tid = parts[0].split("/")
            t = float(parts[1].rstrip(":"))
            span = spans.setdefault(tid, [pid, t, t])
            span[1], span[2] = min(span[1], t), max(span[2], t)
    start = min((s[1] for s in spans.values()), default=0.0)
    return {tid: (pid, round(a - start, 1), round(b - start, 1)) for tid, (pid, a, b) in spans.items()}


def summary(data: Path, top: int) -> dict:
    """The recording's shares by library, by function (the ``2 * top`` largest) and per
    thread (the busiest ``top``)."""
    by_library = [dict(library=Path(keys[0]).name if keys[0].startswith("/") else " ".join(keys), percent=p)
                  for p, keys in shares(data, "dso")[:top]]
    # a line is "library [.] function" ([k]: the kernel's); C++ names are cut where they grow long
    by_function = [dict(library=Path(keys[0]).name, function=" ".join(keys[2:])[:120], percent=p)
                   for p, keys in shares(data, "dso,sym")[:2 * top] if len(keys) > 2]
    openmp: dict[str, float] = {}
    for p, keys in shares(data, "pid,dso"):  # perf's "pid" is the thread's id
        tid = keys[0].split(":")[0]
        if any("libgomp" in k for k in keys[1:]):
            openmp[tid] = openmp.get(tid, 0.0) + p
    spans = lifetimes(data)
    threads = []
    for p, keys in shares(data, "pid")[:top]:
        tid = keys[0].split(":")[0]
        pid, first, last = spans.get(tid, (tid, None, None))
        threads.append(dict(thread=tid, process=pid, command=keys[0].split(":", 1)[-1], percent=p,
                            openmp_percent=round(openmp.get(tid, 0.0), 2), seconds=[first, last]))
    return dict(by_library=by_library, by_function=by_function, openmp_percent=round(sum(openmp.values()), 2), threads=threads)


def main() -> int:
    sys.path.insert(0, str(ROOT))
    from topicutils.utils.profiling import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--name", required=True)
    parser.add_argument("--data", type=Path, help="summarise this perf recording instead of running a command")
    parser.add_argument("--commit", help="the commit of the code the recording ran (with --data)")
    parser.add_argument("--frequency", type=int, default=97, help="samples per second and core")
    parser.add_argument("--top", type=int, default=20)
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if (args.data is None) == (not command):
        parser.error("give either a command (after --) or --data")
    report = provenance(ROOT)
    if args.data is None:
        with tempfile.TemporaryDirectory() as folder:  # the recording is summarised, not kept
            data = Path(folder) / "perf.data"
            run = subprocess.run(["perf", "record", "-a", "-F", str(args.frequency), "-o", str(data), "--", *command],
                                 cwd=ROOT)
            report.update(command=" ".join(command), exit_code=run.returncode, frequency=args.frequency,
                          **summary(data, args.top))
    else:
        if args.commit:
            report["commit"] = args.commit
        report.update(command=f"a recording made before ({args.data.name})", frequency=args.frequency,
                      **summary(args.data, args.top))
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{args.name}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(f"OpenMP {report['openmp_percent']} % of the samples; written {path}")
    return report.get("exit_code", 0)


if __name__ == "__main__":
    raise SystemExit(main())
