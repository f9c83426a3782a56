"""Compare the records of two book runs (``benchmarks/book.py``): which numbers are the
same, and where they moved, by how much against their spread over seeds.

    git show 261ab20:benchmarks/results/book-full.json > /tmp/old.json
    python benchmarks/compare.py /tmp/old.json book-full.json --name compare-full

Every number each chapter recorded is compared leaf by leaf (NaN equal to NaN); the front
page (``00_reproduction``) is left out, as it records the run's own date and commit. Each
table row with a ``mean`` and a ``std`` (a score over seeds and fold models) is matched to
the other run's row with the same keys, and the rows that moved are summarised per
chapter, table and model: how many, the largest shift of the mean, and the largest and
median shift in units of the first run's ``std`` (none where a row has one score only). Writes
``benchmarks/results/compare-<quick|full>.json`` (by the second record; or ``--name``), with
both commits.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SKIPPED = ("00_reproduction",)
#: a row's values, not its keys
VALUES = {"mean", "std", "count", "index", "paper_mean", "paper_std"}


def leaves(value, path=()):
    """Every number or string in a nested record, with its path."""
    if isinstance(value, dict):
        for key in sorted(value):
            yield from leaves(value[key], path + (str(key),))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from leaves(item, path + (str(i),))
    else:
        yield path, value


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _rows(table) -> dict:
    """A table's scored rows, by their keys."""
    if not isinstance(table, list) or not table or not isinstance(table[0], dict) or not {"mean", "std"} <= set(table[0]):
        return {}
    return {tuple(sorted((k, str(v)) for k, v in row.items() if k not in VALUES)): row for row in table}


def compare(first: dict, second: dict) -> dict:
    """The comparison of two runs' records (see the module's docstring)."""
    chapters, moved = {}, []
    for chapter in sorted(set(first["records"]) & set(second["records"]) - set(SKIPPED)):
        a, b = dict(leaves(first["records"][chapter])), dict(leaves(second["records"][chapter]))
        shared = set(a) & set(b)
        chapters[chapter] = dict(numbers=len(shared), same=sum(_same(a[p], b[p]) for p in shared),
                                 only_first=len(set(a) - shared), only_second=len(set(b) - shared))
        for table, rows in first["records"][chapter].items():
            others = _rows(second["records"][chapter].get(table))
            for key, row in _rows(rows).items():
                other = others.get(key)
                if other is None or _same(row["mean"], other["mean"]):
                    continue
                shift = other["mean"] - row["mean"]
                std = row["std"]  # NaN for a single score: no spread to measure the shift against
                moved.append(dict(chapter=chapter, table=table, model=dict(key).get("model", ""), shift=shift,
                                  spread=None if std is None or math.isnan(std) else abs(shift) / std if std else math.inf))
    summary = defaultdict(list)
    for item in moved:
        summary[(item["chapter"], item["table"], item["model"])].append(item)
    def in_std(items, statistic):
        spreads = [i["spread"] for i in items if i["spread"] is not None]
        return round(float(statistic(spreads)), 2) if spreads else None

    return dict(first=first["commit"], second=second["commit"], chapters=chapters, moved=[
        dict(chapter=c, table=t, model=m, rows=len(items), largest_shift=round(max(abs(i["shift"]) for i in items), 4),
             largest_in_std=in_std(items, max), median_in_std=in_std(items, np.median))
        for (c, t, m), items in sorted(summary.items())])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("first", help="a record in benchmarks/results/ (or a path)")
    parser.add_argument("second")
    parser.add_argument("--name", help="name of the results file (default: compare-quick or compare-full)")
    args = parser.parse_args()
    paths = [Path(p) if Path(p).is_file() else RESULTS / p for p in (args.first, args.second)]
    records = [json.loads(p.read_text()) for p in paths]
    report = compare(*records)
    report["files"] = [p.name for p in paths]
    name = args.name or f"compare-{'quick' if records[1].get('quick') else 'full'}"
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    for chapter, counts in report["chapters"].items():
        print(f"{chapter}: {counts['same']} of {counts['numbers']} numbers the same")
    for item in report["moved"]:
        print(f"  {item['chapter']} {item['table']} {item['model']}: {item['rows']} rows moved, at most "
              f"{item['largest_shift']} ({item['largest_in_std']} std; median {item['median_in_std']})")
    print(f"written {path}")


if __name__ == "__main__":
    main()
