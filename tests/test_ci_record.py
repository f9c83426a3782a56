"""``benchmarks/ci.py``: CI's record, phase by phase and chapter by chapter."""

from __future__ import annotations

from pathlib import Path

from conftest import benchmark_script

from topicutils.report.execute import chapter_ended


def test_the_record_reads_each_chapters_seconds_from_the_line_the_runner_prints():
    ci = benchmark_script("ci")
    ended = ci.CHAPTER_ENDED.match(chapter_ended(Path("notebooks/09_generalization.py"), 110.04))
    assert ended is not None and ended.groups() == ("09_generalization", "110.0")
    assert ci.CHAPTER_ENDED.match("executing 09_generalization.py with {'QUICK': True}") is None
