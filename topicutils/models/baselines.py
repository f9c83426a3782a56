"""The paper's two baselines as scikit-learn classifiers (Hadjiantonis et al., 2024, Sec. IV-D).

- :class:`SpeechPauseHeuristic` is the robot's own rule during data collection: change the
  topic once there has been at least 60 s of speech on it and the utterance is followed by
  a pause of at least 2 s. It only tells ``not appropriate`` from ``appropriate/needed``.
- :class:`ThresholdHeuristic` maps one feature to the classes with two thresholds, chosen
  together with the class of each of the three intervals to maximise macro F1 on the
  training rows.
"""

from __future__ import annotations

from itertools import product

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils import check_consistent_length, column_or_1d
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE


class SpeechPauseHeuristic(ClassifierMixin, BaseEstimator):
    """Predict ``appropriate/needed`` iff ``amount_speech >= speech`` and
    ``duration_pause >= pause`` (seconds); a missing pause counts as no pause."""

    def __init__(self, speech: float = 60.0, pause: float = 2.0):
        self.speech = speech
        self.pause = pause

    def fit(self, X, y=None):
        """Nothing is learnt: the thresholds are the expert's. Records the classes."""
        self.classes_ = np.array([NOT_APPROPRIATE, APPROPRIATE_OR_NEEDED], dtype=object)
        return self

    def predict(self, X: pd.DataFrame) -> np.ndarray:
        check_is_fitted(self)
        change = (X["amount_speech"].to_numpy(float) >= self.speech) & (X["duration_pause"].fillna(0).to_numpy(float) >= self.pause)
        return np.where(change, APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE).astype(object)


def _interval_f1(counts: np.ndarray, assignment: tuple[int, ...]) -> np.ndarray:
    """Macro F1 of every threshold pair, given per pair the class counts in each of the
    three intervals (``counts``: pairs × 3 intervals × classes) and the class of each interval."""
    n_classes = counts.shape[2]
    f1 = []
    for c in range(n_classes):
        mine = [i for i, a in enumerate(assignment) if a == c]
        tp = counts[:, mine, c].sum(axis=1)
        predicted = counts[:, mine, :].sum(axis=(1, 2))
        actual = counts[:, :, c].sum(axis=1)
        f1.append(np.divide(2 * tp, predicted + actual, out=np.zeros(len(tp)), where=(predicted + actual) > 0))
    return np.mean(f1, axis=0)


class ThresholdHeuristic(ClassifierMixin, BaseEstimator):
    """Classify by one feature and two thresholds ``t1 <= t2``: the three intervals
    (below ``t1``, between, above ``t2``) each get a class. Thresholds are tried at
    ``n_thresholds`` quantiles of the training values, with every assignment of classes
    to intervals that uses each class; the best macro F1 on the training rows wins."""

    def __init__(self, feature: str | int = 0, n_thresholds: int = 100):
        self.feature = feature
        self.n_thresholds = n_thresholds

    def _values(self, X, reset: bool) -> np.ndarray:
        """The feature's values, the rows checked (finite, dense, 2-D) as scikit-learn does."""
        X = validate_data(self, X, reset=reset)
        if isinstance(self.feature, str):
            names = list(getattr(self, "feature_names_in_", []))
            if self.feature not in names:
                raise ValueError(f"feature {self.feature!r} is not a column of the data; fit on a table that has it")
            return X[:, names.index(self.feature)]
        return X[:, self.feature]

    def fit(self, X, y):
        """Choose the thresholds and the class of each interval on the training rows."""
        check_consistent_length(X, y)
        labels = column_or_1d(y, warn=True)
        check_classification_targets(labels)
        values = self._values(X, reset=True)
        self.classes_, codes = np.unique(labels, return_inverse=True)
        k = len(self.classes_)
        if k < 2:
            raise ValueError(f"the training rows have one class only ({self.classes_[0]!r}): ThresholdHeuristic needs 2 or 3")
        if k > 3:
            raise ValueError(f"ThresholdHeuristic maps three intervals to classes: it needs 2 or 3 classes, "
                             f"got {k} ({list(self.classes_)})")
        candidates = np.unique(np.nanquantile(values, np.linspace(0, 1, self.n_thresholds)))
        below = np.stack([np.bincount(codes[values < t], minlength=k) for t in candidates])  # thresholds × classes
        total = np.bincount(codes, minlength=k)
        i, j = np.triu_indices(len(candidates))
        counts = np.stack([below[i], below[j] - below[i], total - below[j]], axis=1)  # pairs × intervals × classes
        best = (-1.0, None, None)
        for assignment in product(range(k), repeat=3):
            if len(set(assignment)) < k:
                continue
            f1 = _interval_f1(counts, assignment)
            top = int(np.argmax(f1))
            if f1[top] > best[0]:
                best = (float(f1[top]), assignment, top)
        self.train_score_, assignment, top = best
        self.thresholds_ = (float(candidates[i[top]]), float(candidates[j[top]]))
        self.interval_classes_ = self.classes_[list(assignment)]
        return self

    def predict(self, X) -> np.ndarray:
        """The class of the interval each row's feature value falls in."""
        check_is_fitted(self)
        values = self._values(X, reset=False)
        interval = np.where(values < self.thresholds_[0], 0, np.where(values < self.thresholds_[1], 1, 2))
        return self.interval_classes_[interval]
