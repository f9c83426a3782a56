"""Time each code cell of one notebook, run in this process from an empty cache: where a
chapter's time goes, before choosing what to make faster.

    python benchmarks/cells.py 09_generalization --quick   # writes results/cells-09_generalization-quick.json
    python benchmarks/cells.py 03_models --param N_SEEDS 2

The notebook's ``parameters`` cell runs first, then the given parameters, as papermill
injects them. The cache and the results go to a temporary folder, so nothing of a build
is read or overwritten. Each cell's seconds include the imports and cached values it is
the first to need. The file names the commit, the parameters and every code cell's time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def time_cells(notebook: Path, parameters: dict) -> list[dict]:
    """Run the code cells of the jupytext ``notebook`` in order, the ``parameters`` set
    after its ``parameters`` cell; return each cell's number, first line and seconds."""
    import jupytext
    import matplotlib

    matplotlib.use("Agg")
    namespace = {"__name__": "__main__"}
    timings = []
    for number, cell in enumerate(jupytext.read(notebook).cells):
        if cell.cell_type != "code" or not cell.source.strip():
            continue
        source = cell.source
        if "parameters" in cell.metadata.get("tags", []):
            source += "\n" + "\n".join(f"{name} = {value!r}" for name, value in parameters.items())
        start = time.perf_counter()
        exec(compile(source, f"{notebook.name}, cell {number}", "exec"), namespace)
        seconds = time.perf_counter() - start
        first = next(line for line in source.splitlines() if line.strip() and not line.startswith("#"))
        timings.append(dict(cell=number, first_line=first[:100], seconds=round(seconds, 2)))
        print(f"{seconds:8.1f} s  cell {number}: {first[:80]}", flush=True)
    return timings


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("notebook", help="a notebook's stem, e.g. 09_generalization")
    parser.add_argument("--quick", action="store_true", help="the quick variant (QUICK=True)")
    parser.add_argument("--param", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                        help="a notebook parameter (a Python literal if it parses, else a string)")
    parser.add_argument("--name", help="name of the results file (default: cells-<notebook>[-quick])")
    args = parser.parse_args()
    notebook = ROOT / "notebooks" / f"{args.notebook}.py"
    if not notebook.is_file():
        parser.error(f"{notebook}: no such notebook")
    sys.path.insert(0, str(ROOT))
    from topicutils.report.execute import parameter_value
    from topicutils.utils.paths import CACHE_ENV, RESULTS_ENV
    from topicutils.utils.profiling import provenance

    parameters = ({"QUICK": True} if args.quick else {}) | {name: parameter_value(v) for name, v in args.param}
    header = provenance(ROOT)  # before the run: the commit it ran
    with tempfile.TemporaryDirectory() as scratch:
        os.environ[CACHE_ENV], os.environ[RESULTS_ENV] = f"{scratch}/cache", f"{scratch}/results"
        os.chdir(notebook.parent)  # where papermill runs it
        start = time.perf_counter()
        cells = time_cells(notebook, parameters)
        total = time.perf_counter() - start
    report = dict(**header, notebook=args.notebook, parameters=parameters, cache="empty",
                  total_seconds=round(total, 1), cells=cells)
    name = args.name or f"cells-{args.notebook}{'-quick' if args.quick else ''}"
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{name}.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"total {total:.0f} s; written {RESULTS / (name + '.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
