"""Scoring fitted models on evaluation sets, as the paper does, and the chained two-step decision.

The paper scores each of the best setting's five fold models on the test and holdout sets
by macro F1 (Hadjiantonis et al., 2024, Sec. V-D); :func:`score_members` does that for any
list of fitted members and returns one record per member and set, with per-class F1 and
the confusion matrix. Where a set holds participants without training rows (a holdout
session), it is scored under both ways of z-scoring them (:mod:`topicutils.protocol.preprocessing`),
which needs no refit.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator
from sklearn.metrics import confusion_matrix, f1_score

from topicutils.protocol.preprocessing import unseen_as
from topicutils.protocol.tasks import NOT_APPROPRIATE

#: How participants without training rows are z-scored (:mod:`topicutils.protocol.preprocessing`).
UNSEEN = ("own", "global")


def macro_f1(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Macro F1 over the classes in either array: scikit-learn's ``f1_score(y_true, y_pred,
    average="macro")``, bit for bit (a test holds it so), without its checks of the input.
    Searches and selections score thousands of small folds, and there those checks (which
    spend milliseconds a call recognising what kind of array they got) cost more than the fits."""
    labels, codes = np.unique(np.concatenate([np.asarray(y_true), np.asarray(y_pred)]), return_inverse=True)
    true, pred = codes[:len(y_true)], codes[len(y_true):]
    n = len(labels)
    hits = np.bincount(true[true == pred], minlength=n)
    return float(np.mean(2 * hits / (np.bincount(true, minlength=n) + np.bincount(pred, minlength=n))))


def score_rows(y_true, y_pred, classes) -> dict:
    """Macro F1, per-class F1 and the confusion matrix of one prediction."""
    per_class = f1_score(y_true, y_pred, labels=list(classes), average=None, zero_division=0)
    return {"f1_macro": float(per_class.mean()), **{f"f1[{c}]": float(f) for c, f in zip(classes, per_class)},
            "n": int(len(y_true)), "confusion": json.dumps(confusion_matrix(y_true, y_pred, labels=list(classes)).tolist())}


def score_members(members, X: pd.DataFrame, y: pd.Series, sets: dict[str, np.ndarray], classes,
                  trained_participants: set, unseen: str) -> list[dict]:
    """Score every fitted member on every evaluation set (row positions of ``X``/``y``).

    A set with a participant outside ``trained_participants`` is scored once per setting
    of :data:`UNSEEN` (column ``unseen``); any other set once, under ``unseen`` (the
    column is None there: the setting does not matter)."""
    rows = []
    for set_name, positions in sets.items():
        y_true = y.iloc[positions].astype(str).to_numpy()
        new = not set(X["participant"].iloc[positions]) <= trained_participants
        for i, member in enumerate(members):
            for setting in (UNSEEN if new else (None,)):
                with unseen_as(member, setting or unseen):
                    predicted = member.predict(X.iloc[positions])
                rows.append(dict(member=i, set=set_name, unseen=setting, **score_rows(y_true, predicted, classes)))
    return rows


def ensemble_scores(members, X: pd.DataFrame, classes) -> np.ndarray:
    """Class scores (rows, ``classes``) of several fitted members together: their mean
    predicted probabilities, or, where a member has no ``predict_proba`` (the RBF SVM,
    the rule), the share of members that predict each class."""
    classes = list(classes)
    total = np.zeros((len(X), len(classes)))
    for member in members:
        if hasattr(member, "predict_proba"):
            proba = member.predict_proba(X)
            order = [list(member.classes_).index(c) if c in member.classes_ else None for c in classes]
            total += np.column_stack([proba[:, i] if i is not None else np.zeros(len(X)) for i in order])
        else:
            total += np.asarray(member.predict(X), dtype=object)[:, None] == np.asarray(classes, dtype=object)[None]
    return total / len(members)


class TwoStepDecision(BaseEstimator):
    """Chain the two binary steps into one three-class decision: step 1 says whether a
    change is not appropriate; if not, step 2 says whether it is appropriate or needed."""

    def __init__(self, step1, step2):
        self.step1, self.step2 = step1, step2

    def predict(self, X) -> np.ndarray:
        first = np.asarray(self.step1.predict(X), dtype=object)
        second = np.asarray(self.step2.predict(X), dtype=object)
        return np.where(first == NOT_APPROPRIATE, NOT_APPROPRIATE, second)
