"""Results tables: our scores summarised over seeds and fold models, beside the paper's.

The paper reports, per model, the mean ± std of the F1 scores of the five fold models of
the best setting (Hadjiantonis et al., 2024, Sec. V-D). With several seeds we pool every
seed's five fold models (so ``n`` is seeds × 5); heuristics pool their three features.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from topicutils.report.reference import paper_scores

KEYS = ["task", "group", "model", "features", "set"]
OURS, PAPER = "ours", "paper (reference)"


def score_summary(results: pd.DataFrame, by: list[str] = KEYS) -> pd.DataFrame:
    """Mean, std and count of the macro F1 per ``by`` (class ``macro``)."""
    summary = results.groupby(by, sort=False)["f1_macro"].agg(["mean", "std", "count"]).reset_index()
    return summary.assign(**{"class": "macro"})


def class_summary(results: pd.DataFrame, by: list[str] = KEYS) -> pd.DataFrame:
    """Mean, std and count of each class's F1 per ``by`` (classes absent from a task left out)."""
    columns = [c for c in results.columns if c.startswith("f1[")]
    long = results.melt(id_vars=by, value_vars=columns, var_name="class", value_name="f1").dropna(subset=["f1"])
    long["class"] = long["class"].str.slice(3, -1)
    return long.groupby(by + ["class"], sort=False)["f1"].agg(["mean", "std", "count"]).reset_index()


def with_reference(summary: pd.DataFrame) -> pd.DataFrame:
    """Add the paper's mean and std (columns ``paper_mean``, ``paper_std``) where it has them."""
    reference = paper_scores().drop(columns="table").rename(columns={"mean": "paper_mean", "std": "paper_std"})
    keys = [k for k in ["task", "group", "model", "features", "set", "class"] if k in summary.columns]
    return summary.merge(reference.drop_duplicates(keys), on=keys, how="left")


def variant_summary(scores: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Summarise results of several data variants (``{variant: results}``) side by side,
    with a ``variant`` column and the paper's reference."""
    pooled = pd.concat([table.assign(variant=name) for name, table in scores.items()], ignore_index=True)
    return with_reference(score_summary(pooled, by=KEYS + ["variant"]))


def plus_minus(mean, std, digits: int = 2) -> str:
    """Format ``mean ± std`` (or the mean alone when there is no spread)."""
    if mean is None or pd.isna(mean):
        return ""
    return f"{mean:.{digits}f}" + ("" if std is None or pd.isna(std) else f"\u00a0±\u00a0{std:.{digits}f}")  # no wrap


def side_by_side(summary: pd.DataFrame, index: str | list[str], columns: str | list[str]) -> pd.DataFrame:
    """Pivot a summary with reference into a table of ``mean ± std`` strings: for each
    value of ``columns``, our score and the paper's, side by side."""
    table = with_reference(summary)
    table[OURS] = [plus_minus(m, s) for m, s in zip(table["mean"], table["std"])]
    table[PAPER] = [plus_minus(m, s) for m, s in zip(table["paper_mean"], table["paper_std"])]
    wide = table.pivot_table(index=index, columns=columns, values=[OURS, PAPER], aggfunc="first", sort=False)
    wide = wide.reorder_levels(list(range(1, wide.columns.nlevels)) + [0], axis=1)
    order = [c for c in wide.columns.droplevel(-1).unique()]
    return wide.reindex(columns=[(*((c,) if not isinstance(c, tuple) else c), w) for c in order for w in (OURS, PAPER)])


def confusion(results: pd.DataFrame, classes: tuple[str, ...]) -> pd.DataFrame:
    """Sum the confusion matrices of the given result rows (true class × predicted)."""
    total = np.sum([np.array(json.loads(c)) for c in results["confusion"]], axis=0)
    return pd.DataFrame(total, index=pd.Index(classes, name="true"), columns=pd.Index(classes, name="predicted"))


def best_params(results: pd.DataFrame) -> pd.DataFrame:
    """The setting each grid search chose, per model, task, group and seed."""
    chosen = results.drop_duplicates(["task", "group", "model", "features", "seed"])
    return chosen[["task", "group", "model", "seed", "best_params", "cv_f1", "fit_seconds"]].reset_index(drop=True)


def value(summary: pd.DataFrame, column: str = "mean", **keys) -> float:
    """The one value of ``column`` in the summary row that matches ``keys`` (e.g.
    ``model="RF", set="holdout"``); an error if none or several rows match."""
    rows = summary
    for key, wanted in keys.items():
        rows = rows[rows[key] == wanted]
    if len(rows) != 1:
        raise KeyError(f"{len(rows)} rows of the summary match {keys}, not one")
    return float(rows[column].iloc[0])


def as_paper_feature_sets(results: pd.DataFrame, top_k: int) -> pd.DataFrame:
    """Rename the selected set ``top<k>`` to the paper's ``top20``, so that its scores meet
    the paper's reference (the quick variant selects fewer than 20 features)."""
    return results.replace({"features": {f"top{top_k}": "top20"}})
