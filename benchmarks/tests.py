"""Time the tests without the notebooks, as ``make test`` runs them (two workers, the
tests spread one by one but for those sharing a module fixture), and their slowest tests.

    python benchmarks/tests.py               # writes benchmarks/results/tests.json
    python benchmarks/tests.py --name try    # or benchmarks/results/try.json

The speed issue's target for these is two minutes on 2 cores. The file names the commit,
the wall time, pytest's summary line, the tests that failed (``failed``: none, or what to
look at when the summary says some did), the twenty slowest test phases and the seconds of
each test file (every phase of its tests, summed: what the two workers share out), and
how busy the machine's cores were (``cpu_busy``: the share of their time not idle) and how
much of that time their host took for other work (``cpu_stolen``).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--name", default="tests", help="results file name, without .json")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from topicutils.utils.profiling import busy_share, cpu_ticks, provenance, stolen_share

    command = [sys.executable, "-m", "pytest", "-n", "2", "--dist", "loadgroup", "-m", "not notebooks", "-q",
               "-p", "no:cacheprovider", "--durations=0", "-rf"]
    start, ticks = time.perf_counter(), cpu_ticks()
    run = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    seconds, now = time.perf_counter() - start, cpu_ticks()
    phases = [dict(seconds=float(m.group(1)), phase=m.group(2), test=m.group(3))
              for m in re.finditer(r"^([\d.]+)s (call|setup|teardown)\s+(\S+)$", run.stdout, re.MULTILINE)]
    by_file: dict[str, float] = {}
    for phase in phases:
        name = phase["test"].split("::")[0]
        by_file[name] = by_file.get(name, 0.0) + phase["seconds"]
    by_file = {name: round(seconds, 1) for name, seconds in sorted(by_file.items(), key=lambda item: -item[1])}
    summary = next((line.strip("= ") for line in reversed(run.stdout.splitlines()) if " in " in line), "")
    report = dict(**provenance(ROOT), command=" ".join(command[1:]), exit_code=run.returncode,
                  seconds=round(seconds, 1), cpu_busy=busy_share(ticks, now), cpu_stolen=stolen_share(ticks, now),
                  summary=summary, failed=re.findall(r"^FAILED (\S+)", run.stdout, re.MULTILINE),
                  phase_seconds=round(sum(by_file.values()), 1),
                  slowest=phases[:20], seconds_by_file=by_file)
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{args.name}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(f"{summary}; {seconds:.0f} s; written {path}")
    return run.returncode


if __name__ == "__main__":
    raise SystemExit(main())
