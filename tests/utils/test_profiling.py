"""Spans of work are logged only when asked for, and add up per kind."""

from __future__ import annotations

import os
import subprocess
import time

import pytest

from topicutils.utils.profiling import (
    PROFILE_ENV,
    BusyTimeline,
    busy_share,
    cpu_ticks,
    git_commit,
    read_spans,
    stolen_share,
    summarise,
    timed,
)


def test_spans_are_logged_to_the_file_the_environment_names(tmp_path, monkeypatch):
    log = tmp_path / "profile.jsonl"
    monkeypatch.delenv(PROFILE_ENV, raising=False)
    with timed("ignored"):
        pass
    monkeypatch.setenv(PROFILE_ENV, str(log))
    for model in ("RF", "RF", "DT"):
        with timed("grid search fits", model=model):
            sum(range(10_000))
    with timed("forward selection"):
        pass
    spans = read_spans(log)
    assert len(spans) == 4 and "ignored" not in set(spans["kind"])
    table = summarise(spans)
    rf = table[(table["kind"] == "grid search fits") & (table["model"] == "RF")]
    assert rf["count"].item() == 2
    assert rf["seconds"].item() == spans.loc[spans["model"] == "RF", "seconds"].sum()
    assert table["seconds"].is_monotonic_decreasing


def test_a_missing_log_is_an_empty_profile(tmp_path):
    assert summarise(read_spans(tmp_path / "none.jsonl")).empty


def test_the_busy_timeline_samples_every_interval_and_sees_a_busy_core():
    if cpu_ticks() is None:
        pytest.skip("no /proc/stat here: the timeline stays empty")
    with BusyTimeline(every=0.25) as timeline:
        end = time.perf_counter() + 1.3
        while time.perf_counter() < end:  # one core kept busy the whole time (the sampler waits for the GIL)
            pass
    times = [t for t, _ in timeline.samples]
    assert 4 <= len(times) <= 7 and times[-1] >= 1.3  # one per interval, and the last, shorter one
    assert times == sorted(times)  # (to a tenth of a second: the last may share its stamp)
    assert min(share for _, share in timeline.samples[:-1]) >= 0.8 / os.cpu_count()  # that core, at least


def test_the_hosts_stolen_time_is_a_share_of_the_interval_apart_from_the_busy_one():
    before, after = (100, 1000, 20), (400, 2000, 270)  # (busy, all, stolen) ticks
    assert busy_share(before, after) == 0.3 and stolen_share(before, after) == 0.25
    assert stolen_share(before, before) is None and stolen_share(None, after) is None
    now = cpu_ticks()
    if now is not None:  # this machine's: stolen time is counted as busy, never more
        assert 0 <= now[2] <= now[0] <= now[1]


def test_the_speed_probe_times_the_same_work_each_time():
    from topicutils.utils.profiling import probe_seconds, probe_work

    assert probe_work() == probe_work() > 100  # the same tree, not a trivial one
    assert isinstance(seconds := probe_seconds(repeats=1), float) and seconds > 0


def test_peak_memory_sums_the_descendants_it_saw():
    import subprocess
    import sys

    from topicutils.utils.profiling import PeakMemory

    with PeakMemory(every=0.05, pss_every=2, timeline_every=0.2) as memory:
        # a child that holds 200 MB, touched, for a moment, beside one that holds little
        small = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(1.5)"])
        subprocess.run([sys.executable, "-c", "import time; block = bytearray(200 * 2**20); time.sleep(1.0)"],
                       check=True)
        small.wait()
    assert memory.rss > 180 * 2**20
    assert 180 * 2**20 < memory.largest < memory.rss  # the larger child alone, not the sum
    assert len(memory.timeline) >= 3 and max(total for _, total, _ in memory.timeline) > 180
    assert all(largest <= total for _, total, largest in memory.timeline)
    assert memory.pss is None or 180 * 2**20 < memory.pss <= memory.rss
    # at the peak: the 200 MB child, its block anonymous, among the processes largest first
    # (a test worker may have other descendants, e.g. joblib's workers kept from a test before)
    parts = memory.peak_parts_mb()
    assert parts["processes_mb"] == sorted(parts["processes_mb"], reverse=True)
    assert any(rss - file_backed > 180 for rss, file_backed in parts["processes_mb"])
    assert parts["anonymous_mb"] + parts["file_backed_mb"] == sum(r for r, _ in parts["processes_mb"])
    with PeakMemory(every=0.05) as idle:
        pass
    assert idle.rss == 0


def test_a_commit_is_dirty_when_its_code_changed_not_when_a_record_was_written(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)
    (tmp_path / "benchmarks" / "results").mkdir(parents=True)
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "benchmarks" / "results" / "record.json").write_text("{}\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "first")
    clean = git_commit(tmp_path)
    assert len(clean) == 40 and not clean.endswith("+dirty")
    (tmp_path / "benchmarks" / "results" / "record.json").write_text('{"seconds": 1}\n')  # a benchmark's record
    assert git_commit(tmp_path) == clean
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_commit(tmp_path) == clean + "+dirty"
