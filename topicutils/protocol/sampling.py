"""Balancing of the training rows, as imbalanced-learn samplers.

The paper balances its training set to equal class counts by *selective oversampling* of
the smaller classes and random undersampling of the largest: only rows whose value of the
most important feature lies between its 25th and 75th percentile are duplicated, to keep
outliers from being copied (Hadjiantonis et al., 2024, Sec. V-B). Put in an imblearn
``Pipeline``, the sampler runs on the training part of every fit only, so a duplicate never
lands in a validation, test or holdout set.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from imblearn import FunctionSampler


def target_count(counts: np.ndarray, target: str | int = "middle") -> int:
    """Return the per-class count to balance to: ``"middle"`` (the median class count:
    smaller classes are oversampled, larger ones undersampled), ``"min"``, ``"max"`` or a number."""
    if isinstance(target, (int, np.integer)):
        return int(target)
    rules = {"middle": lambda c: int(np.median(c)), "min": np.min, "max": np.max}
    if target not in rules:
        raise ValueError(f"target must be 'middle', 'min', 'max' or an int, not {target!r}")
    return int(rules[target](counts))


def _column(X, feature) -> np.ndarray:
    if isinstance(X, pd.DataFrame):
        return X[feature].to_numpy(dtype=float) if not isinstance(feature, int) else X.iloc[:, feature].to_numpy(float)
    return np.asarray(X)[:, feature].astype(float)


def selective_balance(X, y, *, feature, quantiles=(0.25, 0.75), target="middle", random_state=None):
    """Return ``(X, y)`` balanced to equal class counts: classes above the target count are
    randomly undersampled; those below keep every row and gain duplicates drawn (with
    replacement) from their rows whose ``feature`` lies within the class's ``quantiles``."""
    rng = np.random.default_rng(random_state)
    labels = np.asarray(y)
    values = _column(X, feature)
    classes, counts = np.unique(labels, return_counts=True)
    n = target_count(counts, target)
    chosen = []
    for label, count in zip(classes, counts):
        rows = np.flatnonzero(labels == label)
        if count >= n:
            chosen.append(np.sort(rng.choice(rows, n, replace=False)))
            continue
        low, high = np.nanpercentile(values[rows], [100 * q for q in quantiles])
        band = rows[(values[rows] >= low) & (values[rows] <= high)]
        chosen.append(np.concatenate([rows, rng.choice(band if len(band) else rows, n - count, replace=True)]))
    keep = np.concatenate(chosen)
    X_out = X.iloc[keep] if isinstance(X, pd.DataFrame) else np.asarray(X)[keep]
    y_out = y.iloc[keep] if isinstance(y, pd.Series) else labels[keep]
    return X_out, y_out


def make_balancer(feature, *, quantiles=(0.25, 0.75), target="middle", random_state=None) -> FunctionSampler:
    """Return the paper's selective balancing as an imbalanced-learn sampler."""
    return FunctionSampler(func=selective_balance, validate=False,
                           kw_args=dict(feature=feature, quantiles=quantiles, target=target, random_state=random_state))
