"""Run the book's notebooks headless with papermill, from their jupytext sources.

``python -m topicutils.execute --quick`` executes every ``notebooks/NN_*.py`` with
``QUICK=True`` into ``book/notebooks/`` (where the book's table of contents finds them).
Every run is a fresh one: nothing is reused from an earlier execution, so a change to
``topicutils`` always shows in the book.
"""

from __future__ import annotations

import argparse
import ast
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import jupytext
import papermill

from topicutils.paths import CACHE_ENV, DATA_ENV, PROJECT_ROOT, RESULTS_ENV

NOTEBOOK_DIR = PROJECT_ROOT / "notebooks"
#: Where the executed notebooks go for the book.
EXECUTED_DIR = PROJECT_ROOT / "book" / "notebooks"
KERNEL = "python3"


def notebook_sources(directory: Path = NOTEBOOK_DIR) -> list[Path]:
    """Return the book's notebook sources (``NN_<section>.py``) in chapter order."""
    return sorted(directory.glob("[0-9][0-9]_*.py"))


def execute_notebook(
    source: Path,  # a py:percent notebook
    output: Path,  # the executed .ipynb to write
    parameters: dict[str, Any] | None = None,  # values injected after the `parameters` cell
    *,
    progress: bool = False,  # show papermill's per-cell progress bar
) -> Path:
    """Execute one jupytext notebook with papermill and write the result to ``output``.

    Raises papermill's ``PapermillExecutionError`` (naming the failing cell) if a cell fails.
    """
    for name in (DATA_ENV, CACHE_ENV, RESULTS_ENV):  # the kernel runs in another folder
        if os.environ.get(name):
            os.environ[name] = str(Path(os.environ[name]).expanduser().resolve())
    notebook = jupytext.read(source)
    notebook.metadata["kernelspec"] = {"name": KERNEL, "display_name": "Python 3", "language": "python"}
    output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        unexecuted = Path(scratch) / f"{source.stem}.ipynb"
        jupytext.write(notebook, unexecuted)
        papermill.execute_notebook(unexecuted, output, parameters=parameters or {}, kernel_name=KERNEL,
                                   cwd=str(source.parent), progress_bar=progress)
    return output


def main(argv: list[str] | None = None) -> int:
    """Command line: execute the notebooks (all, or those named) into ``book/notebooks``."""
    parser = argparse.ArgumentParser(prog="python -m topicutils.execute", description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="notebook stems to run, e.g. 01_data (default: all)")
    parser.add_argument("--quick", action="store_true", help="run with QUICK=True (small grids, one seed)")
    parser.add_argument("--n-jobs", type=int, default=None, help="N_JOBS passed to every notebook")
    parser.add_argument("-p", "--parameter", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                        help="another parameter for every notebook, e.g. -p N_SEEDS 2 (a Python literal or a string)")
    parser.add_argument("--output-dir", type=Path, default=EXECUTED_DIR)
    args = parser.parse_args(argv)
    sources = [s for s in notebook_sources() if not args.names or s.stem in args.names]
    if not sources:
        print(f"error: no notebook matches {args.names} in {NOTEBOOK_DIR}", file=sys.stderr)
        return 1
    parameters: dict[str, Any] = {"QUICK": args.quick}
    if args.n_jobs is not None:
        parameters["N_JOBS"] = args.n_jobs
    for name, value in args.parameter:
        try:
            parameters[name] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            parameters[name] = value
    for source in sources:
        print(f"executing {source.name} with {parameters}", flush=True)
        execute_notebook(source, args.output_dir / f"{source.stem}.ipynb", parameters, progress=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
