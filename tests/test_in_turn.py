"""``benchmarks/in_turn.py``: one benchmark on several checkouts in turn, their records side by side."""

from __future__ import annotations

import json

import pytest

from conftest import benchmark_script


FAKE = """import argparse, json, os, sys
from pathlib import Path
parser = argparse.ArgumentParser()
parser.add_argument("--size", type=int)
parser.add_argument("--name")
args = parser.parse_args()
results = Path(__file__).parent / "results"
results.mkdir(exist_ok=True)
record = dict(tree=Path(__file__).parent.parent.name, size=args.size, path=os.environ["PYTHONPATH"])
(results / f"{args.name}.json").write_text(json.dumps(record))
"""


def test_each_tree_runs_the_benchmark_on_its_own_code_in_the_order_given(tmp_path, monkeypatch):
    in_turn = benchmark_script("in_turn")
    monkeypatch.setattr(in_turn, "RESULTS", tmp_path)
    trees = [tmp_path / "new", tmp_path / "old"]
    for tree in trees:
        (tree / "benchmarks").mkdir(parents=True)
        (tree / "benchmarks" / "fake.py").write_text(FAKE)
    in_turn.main([str(t) for t in trees] + ["--why", "a test", "--", "fake.py", "--size", "3"])
    report = json.loads((tmp_path / "in-turn.json").read_text())
    assert [r["record"]["tree"] for r in report["runs"]] == ["new", "old"]
    assert [r["record"]["path"] for r in report["runs"]] == [str(t) for t in trees]  # each on its own code
    assert all(r["record"]["size"] == 3 for r in report["runs"]) and report["why"] == "a test"
    assert report["what"].startswith("benchmarks/fake.py --size 3")
    assert not list(tmp_path.glob("*/benchmarks/results/*.json"))  # the runs' own records are not left behind
    with pytest.raises(FileNotFoundError, match="no such benchmark"):
        in_turn.main([str(trees[0]), "--", "missing.py"])
