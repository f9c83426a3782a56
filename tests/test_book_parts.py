"""``benchmarks/book.py``: a chapter measured in parts (a run stopped, then continued on the
same kept cache) is one record with every part's measurements and the peak over them."""

from __future__ import annotations


import pytest

from conftest import benchmark_script


STEM = "12_what_the_robot_knows"


def _record(commit, *, stopped, rss, pss=None, code="c0de", cache="kept: /cache", numbers=None):
    memory = {"peak_rss_mb": rss, "peak_pss_mb": pss, "peak_largest_process_mb": rss // 2, "timeline": [[0.5, rss, 1]],
              "at_peak": {"anonymous_mb": rss - 300, "file_backed_mb": 300, "processes_mb": [[rss, 300]]}}
    cells = [{"cell": 1, "first_line": f"study in {commit}", "began": "t0", "ended": None if stopped else "t1"}]
    record = dict(commit=commit, code=code, parameters={"QUICK": False, "N_JOBS": 2}, quick=False, cache=cache,
                  date="d", began="b", total_seconds=100.0, work=[], complete=False, records=numbers or {})
    if stopped:
        record.update(chapters={}, memory={}, running={STEM: cells}, memory_so_far=memory)
    else:
        record.update(chapters={STEM: 50.0}, memory={STEM: memory}, cells={STEM: cells})
    return record


def test_a_continued_run_keeps_every_part_and_the_peak_over_them():
    book = benchmark_script("book")
    first = _record("aaa", stopped=True, rss=3699, pss=3094)
    second = _record("bbb", stopped=True, rss=2800, pss=None)
    last = _record("ccc", stopped=False, rss=1400, pss=1200, numbers={STEM: {"recap": 1}})
    joined = book.join_parts([("first.json", first), ("second.json", second), ("last.json", last)])
    assert [p["commit"] for p in joined["parts"]] == ["aaa", "bbb", "ccc"]
    assert [p["chapters"][STEM]["stopped"] for p in joined["parts"]] == [True, True, False]
    assert joined["parts"][0]["chapters"][STEM]["cells"][0]["first_line"] == "study in aaa"
    assert joined["memory"][STEM] == {"peak_rss_mb": 3699, "peak_pss_mb": 3094, "peak_largest_process_mb": 1849,
                                      "peak_part": 0, "at_peak": first["memory_so_far"]["at_peak"]}
    assert joined["records"] == {STEM: {"recap": 1}} and joined["commit"] == "ccc"  # the numbers: the last part's

    # stopped again, then continued: the parts chain, none twice
    again = book.join_parts([("first.json", first), ("second.json", second)])
    assert "running" in again
    chained = book.join_parts([("again.json", again), ("last.json", last)])
    assert [p["commit"] for p in chained["parts"]] == ["aaa", "bbb", "ccc"]
    assert chained["memory"] == joined["memory"]


@pytest.mark.parametrize("change, field", [({"code": "other"}, "code"), ({"cache": "kept: /elsewhere"}, "cache")])
def test_parts_of_other_code_or_another_cache_are_refused_naming_the_file_and_field(change, field):
    book = benchmark_script("book")
    earlier = _record("aaa", stopped=True, rss=10, **change)
    with pytest.raises(book.PartsError, match=f"earlier.json: its {field}"):
        book.join_parts([("earlier.json", earlier), ("last.json", _record("ccc", stopped=False, rss=5))])


def test_a_finished_run_or_an_empty_cache_cannot_be_continued():
    book = benchmark_script("book")
    finished = _record("aaa", stopped=False, rss=10)
    with pytest.raises(book.PartsError, match="finished.json: it is not a stopped run"):
        book.join_parts([("finished.json", finished), ("last.json", _record("ccc", stopped=False, rss=5))])
    empty = [_record(c, stopped=s, rss=5, cache="empty") for c, s in (("aaa", True), ("ccc", False))]
    with pytest.raises(book.PartsError, match="ran on an empty cache"):
        book.join_parts([("a.json", empty[0]), ("c.json", empty[1])])


def test_a_run_that_does_not_run_the_stopped_chapter_cannot_continue_it():
    book = benchmark_script("book")
    stopped = _record("aaa", stopped=True, rss=10)
    other = dict(_record("ccc", stopped=False, rss=5), notebooks=["07_feature_sets"])
    with pytest.raises(book.PartsError, match=f"stopped.json: it was stopped in {STEM}, .*--only {STEM}"):
        book.join_parts([("stopped.json", stopped), ("last.json", other)])
    same = dict(other, notebooks=[STEM])
    assert book.join_parts([("stopped.json", stopped), ("last.json", same)])["parts"][0]["commit"] == "aaa"
    # and a record joined before keeps its stopped chapter through its parts
    again = book.join_parts([("stopped.json", stopped), ("again.json", _record("bbb", stopped=True, rss=8))])
    with pytest.raises(book.PartsError, match="again.json: it was stopped in"):
        book.join_parts([("again.json", again), ("last.json", other)])
    assert book.run_sources([STEM])[0].stem == STEM
