"""Time CI as it runs: ``bash .ci/run`` on a fresh clone of the committed HEAD, with
``../shared`` beside it, as CI lays it out.

    python benchmarks/ci.py                                     # writes benchmarks/results/ci.json
    python benchmarks/ci.py --name ci-try                       # or benchmarks/results/ci-try.json
    python benchmarks/ci.py --keep-results /tmp/quick-results   # and keeps what the quick book recorded

Records the wall time and exit code of the whole run and of its phases (set-up, data
check, quick book, render, tests: the commands ``make`` echoes start them), with the
commit, so the CI figures in the README come from a file, and how busy the machine's cores
were in each phase (``cpu_busy``: the share of their time not idle; ``cpu_stolen``: the share
their host took for other work), and each chapter's seconds in the quick book
(``chapters``, as the book's runner prints them as they end; its two lanes run at once, so
they add up to more than the phase). The clone's virtual environment is made from the
project's own files, as on a fresh machine (packages come from pip's and uv's caches where
they have them), and the compiled recurrence is built in a folder of its own.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: CI's phases after the set-up, each started by the first line that names its command (make echoes them).
PHASES = [("data check and espeak-ng", "topicutils.data.fetch"), ("quick book", "topicutils.report.execute"),
          ("render", "jupyter-book build"), ("tests", "python -m pytest")]
#: The line the book's runner prints as a chapter ends (``topicutils.report.execute``): its file and seconds.
CHAPTER_ENDED = re.compile(r"^(\d\d_\w+)\.py: ([\d.]+) s$")


def main() -> int:
    import argparse
    import shutil

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--keep-results", help="copy the numbers the quick book recorded (results/) to this folder")
    parser.add_argument("--keep-book", help="copy the built HTML book (book/_build/html) to this folder, to look at")
    parser.add_argument("--name", default="ci", help="results file name, without .json")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from topicutils.utils.profiling import busy_share, cpu_ticks, git_commit, probe_seconds, stolen_share

    shared = (ROOT.parent / "shared").resolve()
    probe = probe_seconds()  # the machine's speed, before the run
    with tempfile.TemporaryDirectory() as scratch:
        parent = Path(scratch)
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(parent / "main")], check=True)
        commit = git_commit(parent / "main")  # what runs: the clone's, never this tree's edits
        (parent / "shared").symlink_to(shared)
        # the compiled recurrence is built afresh too, as on a fresh machine (not found in ~/.cache)
        environment = {k: v for k, v in os.environ.items() if not k.startswith("TOPICUTILS_")} | {
            "CI": "true", "TORCH_EXTENSIONS_DIR": str(parent / "torch_extensions")}
        start, marks, ticks, chapters = time.perf_counter(), {"set-up": 0.0}, {"set-up": cpu_ticks()}, {}
        process = subprocess.Popen(["bash", ".ci/run"], cwd=parent / "main", env=environment, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL)
        for line in process.stdout:
            sys.stdout.write(line)
            if ended := CHAPTER_ENDED.match(line.strip()):
                chapters[ended.group(1)] = float(ended.group(2))
            for phase, command in PHASES:
                if command in line and phase not in marks:
                    marks[phase] = round(time.perf_counter() - start, 1)
                    ticks[phase] = cpu_ticks()
        code = process.wait()
        ticks["end"] = cpu_ticks()
        seconds = round(time.perf_counter() - start, 1)
        if args.keep_results and (parent / "main" / "results").is_dir():
            shutil.copytree(parent / "main" / "results", args.keep_results, dirs_exist_ok=True)
        if args.keep_book and (parent / "main" / "book" / "_build" / "html").is_dir():
            shutil.copytree(parent / "main" / "book" / "_build" / "html", args.keep_book, dirs_exist_ok=True)
    starts = sorted(marks.items(), key=lambda item: item[1]) + [("end", seconds)]
    phases = {phase: round(end - begin, 1) for (phase, begin), (_, end) in zip(starts, starts[1:])}
    busy = {phase: busy_share(ticks[phase], ticks[after]) for (phase, _), (after, _) in zip(starts, starts[1:])}
    stolen = {phase: stolen_share(ticks[phase], ticks[after]) for (phase, _), (after, _) in zip(starts, starts[1:])}
    report = dict(commit=commit, date=time.strftime("%Y-%m-%d %H:%M"), exit_code=code, seconds=seconds, phases=phases,
                  chapters=chapters, cpu_busy=busy, cpu_stolen=stolen, cores=os.cpu_count(), machine=platform.machine(),
                  probe_seconds=probe)
    (HERE / "results").mkdir(exist_ok=True)
    path = HERE / "results" / f"{args.name}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(f"CI {'passed' if code == 0 else 'FAILED'} in {seconds} s; written {path}")
    return code


if __name__ == "__main__":
    sys.exit(main())
