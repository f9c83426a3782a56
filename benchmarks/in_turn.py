"""Run one benchmark on several versions of the code in turn, on the same machine, and keep
their records side by side: whether a change of speed is the code's or the machine's.

    git worktree add /tmp/old 5943027 --detach
    git worktree add /tmp/new HEAD --detach
    python benchmarks/in_turn.py /tmp/new /tmp/old -- stacked.py
    python benchmarks/in_turn.py /tmp/new /tmp/old -- book.py --only 06_sequential

Each tree is a checkout of the project; the benchmark (a script of ``benchmarks/``, with the
arguments after ``--``) runs in a process of its own with that tree first on the path, in
the order given, each writing its record into its own tree under a name of this run. The
record of each, and what was asked and when, go to ``benchmarks/results/in-turn.json`` (or
``--name``) here. Nothing else should run on the machine meanwhile: the point is that the
versions meet the same machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
#: The name each tree's run writes its record under, in that tree's ``benchmarks/results``.
RUN_NAME = "in-turn-run"


def run_in(tree: Path, script: str, arguments: list[str]) -> dict:
    """Run ``benchmarks/<script>`` of ``tree`` with ``arguments`` in a new process on that
    tree's code; return the record it wrote, with when the run began and ended."""
    path = tree / "benchmarks" / script
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such benchmark in {tree} (is it a checkout of the project?)")
    record = tree / "benchmarks" / "results" / f"{RUN_NAME}.json"
    record.unlink(missing_ok=True)  # this run's own record, not one an earlier run left
    began = time.strftime("%Y-%m-%d %H:%M:%S")
    env = os.environ | {"PYTHONPATH": str(tree)}
    subprocess.run([sys.executable, str(path), *arguments, "--name", RUN_NAME], cwd=tree, env=env, check=True)
    if not record.is_file():
        raise FileNotFoundError(f"{script} in {tree} wrote no {record.name}: does it take --name?")
    written = json.loads(record.read_text())
    record.unlink()
    return dict(tree=str(tree), began=began, ended=time.strftime("%Y-%m-%d %H:%M:%S"), record=written)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    ours, benchmark = (argv[:argv.index("--")], argv[argv.index("--") + 1:]) if "--" in argv else (argv, [])
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     usage="%(prog)s TREE [TREE ...] [--name N] [--why TEXT] -- SCRIPT [ARGS ...]")
    parser.add_argument("trees", nargs="+", type=Path, help="checkouts of the project, run in this order")
    parser.add_argument("--name", default="in-turn")
    parser.add_argument("--why", default="", help="what the comparison is to tell, kept in the record")
    args = parser.parse_args(ours)
    if not benchmark:
        parser.error("name the benchmark after --, e.g. -- stacked.py")
    script, arguments = benchmark[0], benchmark[1:]
    runs = [run_in(tree.resolve(), script, arguments) for tree in args.trees]
    report = dict(what=f"benchmarks/{script} {' '.join(arguments)}".strip() + ", in each tree in turn, in this order",
                  why=args.why, runs=runs)
    path = RESULTS / f"{args.name}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {path}")


if __name__ == "__main__":
    main()
