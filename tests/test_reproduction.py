"""The reproduction report: every published cell found in a run's record and compared."""

from __future__ import annotations

import json

import numpy as np
import pytest

from topicutils.reference import paper_scores
from topicutils.reproduction import SOURCES, RecordError, by_table, compare, largest_differences, load_record


def _record(shift: float = 0.0, drop: str | None = None) -> dict:
    """A record whose chapters hold the paper's own scores (shifted), as the chapters record them."""
    paper = paper_scores()
    records = {}
    for table, sources in SOURCES.items():
        chapter, name = sources[0]
        rows = paper[paper["table"] == table].assign(mean=lambda t: t["mean"] + shift, std=0.02, count=25)
        existing = records.setdefault(chapter, {}).get(name, [])
        records[chapter][name] = existing + rows.drop(columns="table").to_dict("records")
    if drop:
        del records[drop]
    return dict(commit="abc1234", code="f", date="2026-12-14", complete=True, total_seconds=600, records=records)


def test_ours_equal_to_the_papers_are_all_within_spread():
    comparison = compare(_record())
    assert len(comparison) == len(paper_scores()) and comparison["ours"].notna().all()
    np.testing.assert_allclose(comparison["difference"], 0, atol=1e-12)
    assert comparison["within_spread"].all()


def test_a_shift_beyond_our_spread_is_reported_per_table():
    comparison = compare(_record(shift=0.05))
    np.testing.assert_allclose(comparison["difference"], 0.05)
    assert not comparison["within_spread"].any()
    summary = by_table(comparison)
    assert set(summary["table"]) == set(SOURCES) and (summary["cells"] == summary["ours"]).all()
    np.testing.assert_allclose(summary["mean difference"], 0.05)
    assert len(largest_differences(comparison, 3)) == 3


def test_a_chapter_missing_from_the_record_leaves_its_cells_without_ours():
    comparison = compare(_record(drop="07_feature_sets"))
    missing = comparison[comparison["ours"].isna()]
    assert set(missing["table"]) == {"Table 6", "Table 7"} and missing["within_spread"].isna().all()


def test_a_record_that_is_not_one_gets_a_clear_error(tmp_path):
    with pytest.raises(RecordError, match="no record of a run"):
        load_record(tmp_path / "none.json")
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"commit": "x", "chapters": {}}))
    with pytest.raises(RecordError, match="no chapter records"):
        load_record(old)


def test_the_provenance_names_the_modules_changed_since_the_record():
    from topicutils.reproduction import provenance
    record = _record() | {"modules": {"experiments": "a", "splits": "b"}}
    made = provenance(record, {"experiments": "a", "splits": "c", "evaluate": "d"})
    assert made["changed"] == ["evaluate", "splits"] and made["commit"] == "abc1234"
    assert provenance(_record(), {"experiments": "a"})["changed"] is None  # an older record names no modules
