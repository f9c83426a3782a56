"""Time what a new Python process pays before it does any work: importing the project's
modules and the libraries under them, with the installed bytecode and without it.

    python benchmarks/startup.py          # writes benchmarks/results/startup.json

Every notebook kernel, test subprocess, pool or Dask worker and ``python -m topicutils``
command pays this once. "without bytecode" points Python at an empty bytecode folder
(``PYTHONPYCACHEPREFIX``) with ``PYTHONDONTWRITEBYTECODE`` set, as a virtual environment
whose installer wrote no ``.pyc`` files runs on a machine that sets that variable: each
import then compiles its module from source. Each figure is the median of ``--repeat``
fresh processes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
MODULES = ("pandas", "sklearn", "torch", "skops.io", "papermill", "topicutils.extraction.extract", "topicutils.robot.moderator",
           "topicutils.experiments.runner")


def import_seconds(module: str, repeat: int, env: dict) -> float:
    """The median wall time of ``repeat`` fresh processes that import ``module``."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", f"import {module}"], cwd=ROOT, env=env, check=True)
        times.append(time.perf_counter() - start)
    return round(statistics.median(times), 2)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--name", default="startup", help="results file name, without .json")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from topicutils.utils.profiling import provenance

    installed = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    with tempfile.TemporaryDirectory() as empty:
        none = dict(installed, PYTHONPYCACHEPREFIX=empty)
        seconds = {module: {"installed bytecode": import_seconds(module, args.repeat, installed),
                            "without bytecode": import_seconds(module, args.repeat, none)}
                   for module in MODULES}
    report = dict(**provenance(ROOT), repeat=args.repeat, python=platform.python_version(),
                  import_seconds=seconds)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(report, indent=2) + "\n")
    for module, pair in seconds.items():
        print(f"{module:24s} {pair['installed bytecode']:6.2f} s  (without bytecode {pair['without bytecode']:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
