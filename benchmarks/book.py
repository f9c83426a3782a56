"""Profile a whole build of the book from an empty cache: wall time per chapter and the
work per kind (grid searches per model, selections, SHAP, …), with the git commit.

    python benchmarks/book.py --quick          # the quick variant CI builds
    python benchmarks/book.py                  # the full protocol (5 seeds, full grids)
    python benchmarks/book.py --only 01_data 02_features --name try
    python benchmarks/book.py --only 09_generalization --cache ~/cache09   # reuse a kept cache
    python benchmarks/book.py --quick --jobs 2  # in two lanes, as make book and CI build it

Each notebook is executed with papermill as ``make book`` does, into ``book/notebooks/``,
with an empty experiment cache shared by the chapters (as in a fresh build) and
``$TOPICUTILS_PROFILE`` set, so the package's :func:`topicutils.utils.profiling.timed` spans
are collected. ``--render`` also times the Jupyter Book build of the executed notebooks.
Writes ``benchmarks/results/book-<quick|full>.json`` (or ``--name``): the timings, each
chapter's peak memory (``memory``) and the whole run's, every process at once, the two
lanes' chapters side by side (``memory_all``: what the machine needs), and the
run's record, every number each chapter recorded (its tables with mean, std, count and
per seed), with the commit and the fingerprint of the computing modules. ``--cache DIR``
runs on a cache that is kept (and may hold cells of an earlier run at the same code
fingerprint, which are read back, not recomputed): the record is then as honest, the
timings are not those of a cold build, and the report says which cache it used.
While a chapter runs, the record is written every minute (:data:`SAVE_EVERY`) with
``running`` (each running chapter's cells so far, with their times: :func:`cell_times`) and
``memory_so_far`` (the run's peak and timeline so far, every process at once), so that a run
stopped inside a long chapter keeps what it measured; ``began`` is the UTC time every
``timeline`` counts from. A finished run drops both: its chapters' own entries hold them
(``cells``: each finished chapter's cells with their times).

A chapter longer than a session is measured in parts: stop the run, then run the same
command on the same kept cache with ``--continues`` and the stopped record(s) (the same
file as ``--name`` will do: it is read before it is written over). The cells computed
before are read back; each part measures the cells it computes, with the kernel holding
what the cells before it gave. The record (:func:`join_parts`) keeps every part
(``parts``: its commit, cache, seconds, cells and memory) and gives each chapter's peak
over them; its numbers are the last part's, which ran the chapter to its end.
``--jobs 2`` runs the paper's chapters beside the others (:func:`topicutils.report.execute.lanes`);
each chapter's seconds are then its own wall time, beside the other lane's, and
``total_seconds`` is the wall time of them all. ``cpu_busy`` is the share of the
machine's CPU time (every core, every process) that was busy during the run: near 1, the
run is bound by the cores' arithmetic, and no scheduling of its work can make it faster.
``cpu_timeline`` gives the same share per 10 s of the run (seconds since the start, share):
where and when a core was left idle. ``cpu_stolen`` is the share of that time the host of
a virtual machine took for other work (counted as busy): the same code runs slower by about
that much. It is one cause of the machine's drift, not all of it: a slower or busier host
core does not show in it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
#: The chapter that reads a run's record (the book's front page): run last, on this run's record.
GLANCE = "00_reproduction"
#: Seconds between the writes of the record while a chapter runs, so that a run stopped in
#: a chapter (a long one, on a session's clock) keeps the memory and the cells it measured.
SAVE_EVERY = 60.0


def cell_times(notebook: Path) -> list[dict]:
    """The code cells papermill has begun in an executed notebook, in order: the cell's
    number, its first line, when it began and ended (UTC, as papermill writes them) and its
    status; read against a record's memory ``timeline`` (seconds since ``began``), they say
    which cell held the memory."""
    try:
        cells = json.loads(notebook.read_text())["cells"]
    except (OSError, ValueError, KeyError):  # not written yet, or being written
        return []
    out = []
    for number, cell in enumerate(cells):
        meta = cell.get("metadata", {}).get("papermill", {})
        if cell.get("cell_type") == "code" and meta.get("start_time"):
            source = "".join(cell.get("source", ""))
            out.append(dict(cell=number, first_line=source.split("\n", 1)[0][:80], began=meta["start_time"],
                            ended=meta.get("end_time"), status=meta.get("status")))
    return out


class PartsError(ValueError):
    """Records that cannot be parts of one run: it names the file, the field and what to do."""


def _part(record: dict) -> dict:
    """One run's measurements, as a part of a run in parts: per chapter, its seconds (None
    where the run was stopped in it), its cells with their times and its memory."""
    chapters = {}
    for stem, seconds in record.get("chapters", {}).items():
        chapters[stem] = dict(seconds=seconds, stopped=False, cells=record.get("cells", {}).get(stem, []),
                              memory=record.get("memory", {}).get(stem, {}))
    for stem, cells in record.get("running", {}).items():  # the chapter the run was stopped in
        chapters[stem] = dict(seconds=None, stopped=True, cells=cells, memory=record.get("memory_so_far", {}))
    return dict({k: record.get(k) for k in ("commit", "date", "began", "total_seconds", "probe_seconds", "cache", "work")},
                chapters=chapters)


def join_parts(records: list[tuple[str, dict]]) -> dict:
    """The record of a run in parts from the records of its parts, in order (``(file,
    record)`` pairs; a record already joined brings its parts): the last record's fields
    and numbers, ``parts`` with every part's measurements, and each chapter's peak memory
    over the parts (``peak_part``: the part it came from). Raises :class:`PartsError`
    where they did not run the same code and parameters on a kept cache, where an earlier
    one is not stopped, or where the last one does not run a chapter an earlier one was
    stopped in (``notebooks``: the chapters a run executes)."""
    last_file, last = records[-1]
    for file, record in records:
        for field in ("code", "parameters", "quick", "cache"):
            if record.get(field) != last.get(field):
                raise PartsError(f"{file}: its {field} ({record.get(field)!r}) is not that of {last_file} "
                                 f"({last.get(field)!r}): the parts of a run must run the same code and parameters "
                                 "(a cache of other code is not read back); start the chapter anew instead")
        if not str(record.get("cache", "")).startswith("kept"):
            raise PartsError(f"{file}: it ran on an empty cache, which went with it ({record.get('cache')!r}), so "
                             "nothing it computed can be read back: run the chapter with --cache DIR")
    for file, record in records[:-1]:
        if record.get("complete") or not (record.get("running") or record.get("parts")):
            raise PartsError(f"{file}: it is not a stopped run (no 'running' chapter), so there is nothing to "
                             "continue: drop it from --continues")
        stopped = set(record.get("running", {})) | {stem for part in record.get("parts", [])
                                                    for stem, chapter in part["chapters"].items() if chapter["stopped"]}
        left_out = sorted(stopped - set(last.get("notebooks") or stopped))  # records before 'notebooks': not checked
        if left_out:
            raise PartsError(f"{file}: it was stopped in {', '.join(left_out)}, which {last_file} does not run "
                             f"(it runs {', '.join(last['notebooks'])}): continue it with --only {' '.join(left_out)}")
    parts = [p for _, record in records for p in (record["parts"] if "parts" in record else [_part(record)])]
    joined = {k: v for k, v in last.items() if k != "parts"}
    joined["parts"], joined["memory"] = parts, {}
    for stem in last.get("chapters", {}):  # a chapter ended: its peak over the parts that ran it
        ran = [(i, p["chapters"][stem]["memory"]) for i, p in enumerate(joined["parts"]) if stem in p["chapters"]]
        peak = {key: max((m.get(key) for _, m in ran if m.get(key) is not None), default=None)
                for key in ("peak_rss_mb", "peak_pss_mb", "peak_largest_process_mb")}
        part, memory = max(ran, key=lambda im: im[1].get("peak_rss_mb") or 0)
        joined["memory"][stem] = dict(peak, peak_part=part)
        if "at_peak" in memory:  # records before 2026-12-24 have none
            joined["memory"][stem]["at_peak"] = memory["at_peak"]
    return joined


def run_sources(only=None) -> list[Path]:
    """The notebooks a run executes: every chapter, or those of ``--only``."""
    from topicutils.report.execute import notebook_sources

    return [s for s in notebook_sources() if not only or s.stem in only]


def run_parameters(quick: bool, n_jobs: int, extra=None) -> dict:
    """The parameters every notebook of a run is given (and its record keeps)."""
    return {"QUICK": quick, "N_JOBS": n_jobs, **(extra or {})}


def profile_book(quick: bool, n_jobs: int, path: Path, only=None, render: bool = False, extra=None,
                 cache: Path | None = None, jobs: int = 1, continues: list[tuple[str, dict]] = ()) -> dict:
    """Execute the notebooks from an empty cache; write the timings and records to ``path``
    after every chapter (``"complete": false`` until every computing chapter has run), so a
    stopped profile keeps what it measured. The front page, which reads a run's record,
    runs last, on this run's. ``cache``: a kept cache folder to use instead of an empty one.
    ``jobs``: 2 runs the lanes of :func:`topicutils.report.execute.lanes` side by side.
    ``continues``: the records of the stopped parts this run continues (:func:`join_parts`)."""
    from topicutils.report.execute import EXECUTED_DIR, execute_notebooks, measured_execution
    from topicutils.utils.cache import atomic_write, code_fingerprint, module_fingerprints
    from topicutils.utils.paths import PROJECT_ROOT
    from topicutils.utils.profiling import (
        PROFILE_ENV,
        BusyTimeline,
        PeakMemory,
        busy_share,
        cpu_ticks,
        git_commit,
        probe_seconds,
        read_spans,
        stolen_share,
        summarise,
    )

    sources = run_sources(only)
    parameters = run_parameters(quick, n_jobs, extra)
    from topicutils.models.nn import fused_recurrent

    # built here, once, before the kernels would each try; the report says which recurrence ran
    recurrence = "compiled" if fused_recurrent.available() else "Python loop"
    report = dict(commit=git_commit(PROJECT_ROOT), code=code_fingerprint(), modules=module_fingerprints(), recurrence=recurrence,
                  date=time.strftime("%Y-%m-%d %H:%M"), quick=quick, n_jobs=n_jobs, jobs=jobs, parameters=parameters, cores=os.cpu_count(), machine=platform.machine(),
                  python=platform.python_version(), probe_seconds=probe_seconds(),
                  notebooks=[s.stem for s in sources], complete=False,
                  chapters={}, memory={}, cells={},
                  cache="empty" if cache is None else f"kept: {cache}")

    lock = threading.Lock()  # the chapters' ends and the writes while one runs, one at a time

    def save(spans_file: Path) -> None:
        with lock:
            write(spans_file)

    def write(spans_file: Path) -> None:
        # the numbers every finished chapter recorded (topicutils.report.results): the run's record
        records = {stem: json.loads((scratch / "results" / f"{stem}.json").read_text())
                   for stem in report["chapters"] if (scratch / "results" / f"{stem}.json").is_file()}
        now = cpu_ticks()
        report["cpu_busy"] = busy_share(ticks, now)  # how busy the cores were: what more lanes could use
        report["cpu_stolen"] = stolen_share(ticks, now)  # and how much of that the host took: the machine's drift
        report["cpu_timeline"] = list(timeline.samples)  # and when they were not
        report["memory_all"] = {"peak_rss_mb": round(whole.rss / 2**20),  # every process of the run at once
                                "peak_pss_mb": None if whole.pss is None else round(whole.pss / 2**20)}
        report.update(total_seconds=round(time.perf_counter() - began, 1),
                      work=summarise(read_spans(spans_file)).round({"seconds": 1}).to_dict("records"), records=records)
        written = join_parts([*continues, (str(path), report)]) if continues else report
        # atomically: a run stopped while it writes keeps the record of its parts so far
        atomic_write(path, lambda partial: partial.write_text(json.dumps(written, indent=2) + "\n"))

    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        spans = scratch / "profile.jsonl"
        os.environ.update(TOPICUTILS_CACHE=str(cache or scratch / "cache"), TOPICUTILS_RESULTS=str(scratch / "results"),
                          **{PROFILE_ENV: str(spans)})

        def running() -> None:
            # while chapters run: their cells so far and the run's memory so far (every process at once)
            report["running"] = {s.stem: cell_times(EXECUTED_DIR / f"{s.stem}.ipynb") for s in sources
                                 if s.stem not in report["chapters"]
                                 and (EXECUTED_DIR / f"{s.stem}.ipynb").is_file()
                                 and (EXECUTED_DIR / f"{s.stem}.ipynb").stat().st_mtime >= began_at}
            report["memory_so_far"] = {"peak_rss_mb": round(whole.rss / 2**20),
                                       "peak_pss_mb": None if whole.pss is None else round(whole.pss / 2**20),
                                       "peak_largest_process_mb": round(whole.largest / 2**20),
                                       "at_peak": whole.peak_parts_mb(),
                                       "timeline": [list(t) for t in whole.timeline]}

        def keep_saving(stop: threading.Event) -> None:
            while not stop.wait(SAVE_EVERY):
                with lock:
                    running()
                    write(spans)

        def done(source: Path, execution) -> None:
            with lock:
                report["chapters"][source.stem] = round(execution.seconds, 1)
                report["memory"][source.stem] = {"peak_rss_mb": round(execution.peak_rss / 2**20),
                                                 "peak_pss_mb": None if execution.peak_pss is None else
                                                 round(execution.peak_pss / 2**20),
                                                 "peak_largest_process_mb": round(execution.peak_largest / 2**20),
                                                 "at_peak": execution.peak_parts,
                                                 "timeline": [list(t) for t in execution.memory_timeline]}
                report["cells"][source.stem] = cell_times(EXECUTED_DIR / f"{source.stem}.ipynb")
                print(f"{source.stem}: {report['chapters'][source.stem]} s, "
                      f"{report['memory'][source.stem]['peak_rss_mb']} MB at most", flush=True)
                write(spans)

        timeline, whole, stop = BusyTimeline(every=10.0), PeakMemory(), threading.Event()
        began, began_at, ticks = time.perf_counter(), time.time(), cpu_ticks()
        report["began"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(began_at))  # the timelines' zero
        saver = threading.Thread(target=keep_saving, args=(stop,), daemon=True)
        with timeline, whole:
            saver.start()
            try:
                execute_notebooks([s for s in sources if s.stem != GLANCE], EXECUTED_DIR, parameters, jobs=jobs,
                                  done=done, progress=False)
                report["complete"] = only is None  # every chapter that computes has run
                for source in (s for s in sources if s.stem == GLANCE):  # it reads the record: last, on this run's
                    save(spans)
                    done(source, measured_execution(source, EXECUTED_DIR / f"{source.stem}.ipynb",
                                                    parameters | {"RECORD": str(path)}))
                if render:
                    start = time.perf_counter()
                    subprocess.run([str(Path(sys.executable).parent / "jupyter-book"), "build", str(PROJECT_ROOT),
                                    "--path-output", str(scratch / "book"), "-W", "-n", "--keep-going", "-q"],
                                   check=True)
                    report["chapters"]["render (jupyter-book)"] = round(time.perf_counter() - start, 1)
            finally:
                stop.set()
                saver.join()
        report["complete"] = only is None
        for partial in ("running", "memory_so_far"):  # every chapter ended: its own record holds them
            report.pop(partial, None)
        save(spans)  # with the timeline's last interval
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="the quick variant (QUICK=True)")
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--jobs", type=int, default=1, help="2: the paper's chapters beside the others (default 1)")
    parser.add_argument("--only", nargs="*", help="notebook stems to run (default: all)")
    parser.add_argument("--render", action="store_true", help="also time the HTML build")
    parser.add_argument("--param", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                        help="a notebook parameter (a Python literal if it parses, else a string), recorded in the report")
    parser.add_argument("--cache", type=Path, help="a cache folder to keep and reuse (default: an empty one)")
    parser.add_argument("--name", help="name of the results file (default: book-quick or book-full)")
    parser.add_argument("--continues", nargs="+", type=Path, default=[], metavar="RECORD",
                        help="the records of the stopped runs this one continues on the same --cache (a name "
                             "of benchmarks/results/ or a path): the record keeps their measurements as parts")
    args = parser.parse_args()
    if args.render and args.only is not None:
        parser.error("--render builds the whole book, which needs every chapter executed: drop --only, or --render")
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{args.name or ('book-quick' if args.quick else 'book-full')}.json"
    from topicutils.report.execute import parameter_value

    extra = {name: parameter_value(text) for name, text in args.param}
    continues = []
    for given in args.continues:
        found = given if given.is_file() else RESULTS / f"{given}.json"
        if not found.is_file():
            parser.error(f"--continues {given}: no such record (neither that file nor {found})")
        continues.append((str(found), json.loads(found.read_text())))
    if continues:
        from topicutils.utils.cache import code_fingerprint

        if args.cache is None:
            parser.error("--continues reads back what the stopped runs computed: give their --cache DIR")
        planned = dict(code=code_fingerprint(), parameters=run_parameters(args.quick, args.n_jobs, extra),
                       quick=args.quick, cache=f"kept: {args.cache}",
                       notebooks=[s.stem for s in run_sources(args.only)])
        join_parts([*continues, ("this run", planned)])  # fails here, before hours of work
    report = profile_book(args.quick, args.n_jobs, path, args.only, args.render, extra=extra, cache=args.cache,
                          jobs=args.jobs, continues=continues)
    print(f"total {report['total_seconds']} s; written {path}")


if __name__ == "__main__":
    main()
