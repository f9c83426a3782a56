"""An operating point for step 1: when should the robot say a change is due?

A model's step-1 score is its probability that changing the topic is *appropriate or
needed*. Deciding at one half treats both errors alike, but they are not alike for a
moderator: an untimely change (the robot moves on while the group is still on the topic,
where the annotation says *not appropriate*) interrupts a live discussion, whereas a late
one costs a few more utterances. :func:`cost_threshold` picks the threshold that
minimises the cost of both errors, weighed as stated, on rows the model was not fitted on:
in the session-wise study, the training sessions' out-of-fold scores, never the held-out
session's (:func:`operating_points`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from sklearn.metrics import precision_recall_curve

from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED
from topicutils.studies.sessionwise import CHANGE, heldout_with_training, says_yes_or_no


def cost_threshold(is_change, change_score, cost_untimely: float = 2.0, cost_late: float = 1.0) -> float:
    """The threshold on ``change_score`` (decide *change* at or above it) that minimises
    ``cost_untimely`` × untimely changes + ``cost_late`` × missed changes over the rows;
    of equally good thresholds, the highest (the fewest changes). Above every score
    (never change) is a candidate too."""
    is_change = np.asarray(is_change, dtype=bool)
    score = np.asarray(change_score, dtype=float)
    if len(score) == 0 or not np.isfinite(score).all():
        raise ValueError("cost_threshold needs finite scores for at least one row")
    if cost_untimely < 0 or cost_late < 0:
        raise ValueError("the costs must not be negative")
    candidates = np.append(np.unique(score), np.inf)
    # rows at or above each candidate, decided "change"
    above_change = is_change.sum() - np.searchsorted(np.sort(score[is_change]), candidates, side="left")
    above_not = (~is_change).sum() - np.searchsorted(np.sort(score[~is_change]), candidates, side="left")
    cost = cost_untimely * above_not + cost_late * (is_change.sum() - above_change)
    best = np.flatnonzero(cost == cost.min())[-1]
    return float(candidates[best])


def change_precision(is_change, decided_change) -> dict:
    """Precision and recall of the decided changes, the share of *not appropriate* rows
    where the robot would change (untimely), and the counts they come from."""
    is_change, decided = np.asarray(is_change, dtype=bool), np.asarray(decided_change, dtype=bool)
    return dict(precision=float(is_change[decided].mean()) if decided.any() else np.nan,
                recall=float(decided[is_change].mean()) if is_change.any() else np.nan,
                untimely=float(decided[~is_change].mean()) if (~is_change).any() else np.nan,
                changes=int(decided.sum()), caught=int((decided & is_change).sum()), to_catch=int(is_change.sum()),
                untimely_changes=int((decided & ~is_change).sum()), not_appropriate=int((~is_change).sum()))


def pooled_points(points: pd.DataFrame) -> pd.DataFrame:
    """Per model and point (and ``cost``, if given) of :func:`operating_points`: the mean
    threshold over sessions and the precision, recall and untimely share of change over
    every held-out row at once."""
    keys = [k for k in ("cost", "model", "point") if k in points]
    sums = points.groupby(keys, sort=False)[["caught", "changes", "to_catch", "untimely_changes",
                                             "not_appropriate"]].sum()
    return pd.DataFrame({"threshold": points.groupby(keys, sort=False)["threshold"].mean(),
                         "precision": sums["caught"] / sums["changes"].where(sums["changes"] > 0),
                         "recall": sums["caught"] / sums["to_catch"],
                         "untimely": sums["untimely_changes"] / sums["not_appropriate"],
                         "changes": sums["changes"]}).reset_index()


def cost_sweep(holdout: pd.DataFrame, oof: pd.DataFrame, costs=(0.5, 1.0, 1.5, 2.0, 3.0),
               cost_late: float = 1.0) -> pd.DataFrame:
    """:func:`pooled_points` of the chosen thresholds for each cost of an untimely change."""
    parts = [operating_points(holdout, oof, c, cost_late).query("point == 'chosen'").assign(cost=c) for c in costs]
    return pooled_points(pd.concat(parts, ignore_index=True))


def operating_points(holdout: pd.DataFrame, oof: pd.DataFrame, cost_untimely: float = 2.0,
                     cost_late: float = 1.0) -> pd.DataFrame:
    """Per model and held-out session of step 1: the threshold chosen on that split's
    training rows out of fold (``oof``, a prediction table with ``oof=True``), and the
    precision, recall and untimely share of change on the held-out rows (``holdout``)
    at that threshold and at one half."""
    rows = []
    for model, session, part, train in heldout_with_training(holdout, oof, "step1"):
        threshold = cost_threshold(train["y"] == APPROPRIATE_OR_NEEDED, train[CHANGE], cost_untimely, cost_late)
        is_change = (part["y"] == APPROPRIATE_OR_NEEDED).to_numpy()
        for name, t in (("chosen", threshold), ("one half", 0.5)):
            rows.append(dict(model=model, holdout_session=session, threshold=t, point=name,
                             **change_precision(is_change, part[CHANGE].to_numpy() >= t)))
    return pd.DataFrame(rows)


def precision_recall_table(holdout: pd.DataFrame) -> pd.DataFrame:
    """Step 1's precision-recall curve of detecting a change per model, over the rows of
    every held-out session at once: columns model, threshold, recall, precision. A model
    that only says yes or no (the rule) has one point, not a curve."""
    parts = []
    for model, part in holdout[holdout["task"] == "step1"].groupby("model", sort=False):
        precision, recall, thresholds = precision_recall_curve(part["y"] == APPROPRIATE_OR_NEEDED, part[CHANGE])
        curve = pd.DataFrame(dict(model=model, threshold=np.append(thresholds, np.inf), recall=recall,
                                  precision=precision))
        if says_yes_or_no(part[CHANGE]):
            curve = curve[curve["threshold"] == part[CHANGE].max()]
        parts.append(curve)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
