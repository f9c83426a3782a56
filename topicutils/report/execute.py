"""Run the book's notebooks headless with papermill, from their jupytext sources.

``python -m topicutils.report.execute --quick`` executes every ``notebooks/NN_*.py`` with
``QUICK=True`` into ``book/notebooks/`` (where the book's table of contents finds them).
Every run is a fresh one: nothing is reused from an earlier execution, so a change to
``topicutils`` always shows in the book. A run of every notebook leaves a record
(``book/notebooks/run.json``: parameters, a fingerprint of the sources, where the results
went), with which the notebook tests check that run instead of executing the notebooks
again (:func:`recorded_run`). ``--jobs 2`` executes the chapters that train the paper's
stacked networks in order beside the others, each notebook in its own kernel: one
chapter's serial stretches (its imports, plots, a single fit) leave a core idle that the
other uses, and the numbers are those of a run one notebook at a time (:func:`lanes`).
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, NamedTuple

import jupytext
import nbformat
import papermill
from tqdm.auto import tqdm

from topicutils.report.parameters import check_given
from topicutils.utils.paths import CACHE_ENV, DATA_ENV, PROJECT_ROOT, RESULTS_ENV, results_dir
from topicutils.utils.profiling import PeakMemory

NOTEBOOK_DIR = PROJECT_ROOT / "notebooks"
#: Where the executed notebooks go for the book.
EXECUTED_DIR = PROJECT_ROOT / "book" / "notebooks"
KERNEL = "python3"
#: Written beside the executed notebooks once all of them ran: what ran, how, on what.
RUN_RECORD = "run.json"


def source_fingerprint() -> str:
    """Hash of everything an execution depends on: the package's and the notebooks' code,
    and the dataset folder used."""
    digest = hashlib.sha256(os.environ.get(DATA_ENV, "").encode())
    for path in sorted([*(PROJECT_ROOT / "topicutils").rglob("*.py"), *NOTEBOOK_DIR.glob("*.py")]):
        digest.update(path.relative_to(PROJECT_ROOT).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()[:16]


def recorded_run(directory: Path = EXECUTED_DIR) -> dict | None:
    """The record of the last run of every notebook into ``directory`` if it was made from
    the current sources and data (see :func:`source_fingerprint`), else None."""
    path = directory / RUN_RECORD
    if not path.is_file():
        return None
    run = json.loads(path.read_text())
    if run.get("fingerprint") != source_fingerprint() or run.get("notebooks") != [s.stem for s in notebook_sources()]:
        return None
    return run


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
    nbformat.write(tag_for_the_book(nbformat.read(output, as_version=4)), output)
    return output


#: Jupyter Book's (myst-nb's) tag of a cell folded behind a button.
HIDE = "hide-cell"


def tag_for_the_book(notebook):
    """Tag an executed notebook so that its page opens with its story: the code cells up
    to the ``parameters`` cell (the imports, the declared parameters) and the cell
    papermill injected after it (this run's values) are folded behind a button (:data:`HIDE`)."""
    tags = [cell.metadata.setdefault("tags", []) for cell in notebook.cells]
    at = next((i for i, t in enumerate(tags) if "parameters" in t), -1)
    for i, (cell, cell_tags) in enumerate(zip(notebook.cells, tags)):
        folded = "injected-parameters" in cell_tags or (i <= at and cell.cell_type == "code")
        if folded and HIDE not in cell_tags:
            cell_tags.append(HIDE)
    return notebook


class Execution(NamedTuple):
    """What one notebook's execution took: its wall time, the peak memory of its kernel and
    workers together and of its largest process (:class:`topicutils.utils.profiling.PeakMemory`,
    bytes), their timeline (MB) and what the summed peak was made of
    (:meth:`~topicutils.utils.profiling.PeakMemory.peak_parts_mb`)."""

    seconds: float
    peak_rss: int
    peak_pss: int | None
    peak_largest: int = 0
    memory_timeline: tuple = ()
    peak_parts: dict | None = None


def measured_execution(source: Path, output: Path, parameters: dict[str, Any], progress: bool = False) -> Execution:
    """Execute a notebook (:func:`execute_notebook`), timing it and sampling its memory."""
    start = time.perf_counter()
    with PeakMemory() as memory:
        execute_notebook(source, output, parameters, progress=progress)
    return Execution(time.perf_counter() - start, memory.rss, memory.pss, memory.largest, tuple(memory.timeline),
                     memory.peak_parts_mb())


#: The chapters that train stacked networks (MLP, LSTM, GRU) in the paper's experiments,
#: which share one cache. ``tests/report/test_execute.py`` checks that no other chapter does.
STACKED_CHAPTERS = ("03_models", "05_two_step", "06_sequential", "07_feature_sets", "08_feature_importance")


def lanes(sources: list[Path], jobs: int) -> list[list[Path]]:
    """The notebooks in lanes, each run in chapter order, the lanes side by side: the
    chapters of :data:`STACKED_CHAPTERS` in one lane, the others in a second (``jobs`` 1:
    all in one). Once the first lane is done, it takes the second's next chapter
    (:func:`execute_notebooks`), so that neither waits for the other at the end.

    Those chapters share cached cells of stacked networks, whose numbers depend, in their
    last bits, on which fits share a stack (a padded width sums in another order), and so
    on which chapter computed a cell first. In one lane that is the order of a run one
    notebook at a time, so both runs give the same numbers. Any other cell (a forest, a
    selection) is the same whoever computes it; a chapter that needs one while the other
    lane computes it waits for it (:func:`topicutils.utils.cache.computing`)."""
    ordered = [s for s in sources if s.stem in STACKED_CHAPTERS]
    others = [s for s in sources if s.stem not in STACKED_CHAPTERS]
    if jobs <= 1 or not ordered or not others:
        return [sources]
    return [ordered, others]


def chapter_ended(source: Path, seconds: float) -> str:
    """The line printed as a notebook's run ends: its file and seconds (``benchmarks/ci.py``
    reads it)."""
    return f"{source.name}: {seconds:.1f} s"


def execute_notebooks(sources: list[Path], output_dir: Path, parameters: dict[str, Any], jobs: int = 1,
                      done=None, progress: bool = True) -> None:
    """Execute the notebooks into ``output_dir``: their :func:`lanes` side by side, each
    in chapter order. ``done(source, execution)`` is called as each one finishes, with its
    :class:`Execution`. The first
    failure stops the lanes and is raised (papermill's error names the failing cell).
    ``progress``: a bar per cell (one notebook at a time) or per notebook."""
    queues = lanes(sources, jobs)
    if len(queues) == 1:
        for source in sources:
            print(f"executing {source.name} with {parameters}", flush=True)
            execution = measured_execution(source, output_dir / f"{source.stem}.ipynb", parameters, progress)
            if done:
                done(source, execution)
        return
    print(f"executing {len(sources)} notebooks in {len(queues)} lanes at once, with {parameters}", flush=True)
    bar = tqdm(total=len(sources), desc="notebooks", disable=not progress)
    # new interpreters, not forks: the kernels' managers run threads and event loops of their own
    with ProcessPoolExecutor(len(queues), mp_context=multiprocessing.get_context("spawn")) as pool:
        def submit(queue):
            source = queue.pop(0)
            running[pool.submit(measured_execution, source, output_dir / f"{source.stem}.ipynb", parameters)] = \
                (source, queue)

        running = {}
        for queue in queues:
            submit(queue)
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                source, queue = running.pop(future)
                if future.exception() is not None:
                    pool.shutdown(cancel_futures=True)
                    raise RuntimeError(f"{source.name} failed (the notebook running beside it finishes first)") \
                        from future.exception()
                bar.update()
                if progress:
                    bar.write(chapter_ended(source, future.result().seconds))
                if done:
                    done(source, future.result())
                if not queue and queue is not queues[-1]:  # its own chapters done: it takes the others' next
                    queue = queues[-1]
                if queue:
                    submit(queue)
    bar.close()


def parameter_value(text: str) -> Any:
    """A notebook parameter given as text on a command line: the Python literal it spells
    (``2``, ``True``, ``"RF GRU"``, ``[1, 2]``), else the text itself."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def main(argv: list[str] | None = None) -> int:
    """Command line: execute the notebooks (all, or those named) into ``book/notebooks``."""
    parser = argparse.ArgumentParser(prog="python -m topicutils.report.execute", description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="notebook stems to run, e.g. 01_data (default: all)")
    parser.add_argument("--quick", action="store_true", help="run with QUICK=True (small grids, one seed)")
    parser.add_argument("--n-jobs", type=int, default=None, help="N_JOBS passed to every notebook")
    parser.add_argument("-p", "--parameter", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                        help="another parameter for every notebook, e.g. -p N_SEEDS 2 (a Python literal or a string)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="2: the chapters of stacked networks beside the others, each in its own kernel (default 1)")
    parser.add_argument("--output-dir", type=Path, default=EXECUTED_DIR)
    args = parser.parse_args(argv)
    sources = [s for s in notebook_sources() if not args.names or s.stem in args.names]
    if not sources:
        print(f"error: no notebook matches {args.names} in {NOTEBOOK_DIR}", file=sys.stderr)
        return 1
    if args.jobs < 1:
        print(f"error: --jobs must be at least 1, not {args.jobs}", file=sys.stderr)
        return 2
    parameters: dict[str, Any] = {"QUICK": args.quick}
    if args.n_jobs is not None:
        parameters["N_JOBS"] = args.n_jobs
    parameters |= {name: parameter_value(value) for name, value in args.parameter}
    try:
        check_given(sources, parameters)  # all checked before the first runs
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    record = args.output_dir / RUN_RECORD
    record.unlink(missing_ok=True)  # a run that stops half-way leaves no record
    execute_notebooks(sources, args.output_dir, parameters, jobs=args.jobs)
    record.write_text(json.dumps(dict(parameters=parameters, fingerprint=source_fingerprint(), results=str(results_dir()),
                                      notebooks=[s.stem for s in sources]), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
