"""Forward greedy feature selection, fitted on training rows only.

The paper ranks features by a forward greedy selection with an RBF-kernel SVM (Hadjiantonis
et al., 2024, Sec. IV-D): its first feature drives the selective oversampling, its top
three the feature-based heuristics, its top twenty one of the feature sets.
scikit-learn's ``SequentialFeatureSelector`` does the same search but keeps only the final
set, not the order in which features entered nor the score after each step, which the
book needs (the ranking and the selection curve); :func:`forward_selection` therefore runs
the same greedy loop and records both, scoring each candidate with ``cross_val_score``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from imblearn.pipeline import Pipeline
from imblearn.under_sampling import RandomUnderSampler
from joblib import Parallel, delayed
from sklearn.base import clone
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.svm import SVC
from tqdm.auto import tqdm


#: Columns of a selection's table: the step, the feature it added, the CV score after it.
SELECTION_COLUMNS = ["step", "feature", "score"]


def selection_estimator(random_state: int = 0) -> Pipeline:
    """The paper's selection model, an RBF SVM, fitted on class-balanced (undersampled) rows."""
    return Pipeline([("balance", RandomUnderSampler(random_state=random_state)), ("svm", SVC(kernel="rbf"))])


def forward_selection(
    X: pd.DataFrame,  # training rows, already preprocessed
    y,  # their classes
    n_features: int = 3,  # how many features to rank
    *,
    estimator=None,  # default: selection_estimator(random_state)
    cv: int = 5,  # stratified folds scoring each candidate
    scoring: str = "f1_macro",
    random_state: int = 0,
    n_jobs: int | None = None,
    progress: bool = False,
    start: pd.DataFrame | None = None,  # the first steps of this same search, to continue from
) -> pd.DataFrame:
    """Return the features in the order a forward greedy search adds them, with the
    cross-validated score after each step (columns ``step``, ``feature``, ``score``).

    Each step depends only on the features chosen before it, so a search continued from
    its own first steps (``start``) gives what a search run from nothing would."""
    estimator = selection_estimator(random_state) if estimator is None else estimator
    folds = StratifiedKFold(cv, shuffle=True, random_state=random_state)
    chosen: list[str] = [] if start is None else list(start["feature"])
    scores: list[float] = [] if start is None else list(start["score"])
    candidates = [c for c in X.columns[X.nunique() > 1] if c not in chosen]
    for _ in tqdm(range(min(n_features - len(chosen), len(candidates))), desc="forward selection",
                  disable=not progress, leave=False):
        trials = Parallel(n_jobs=n_jobs)(
            delayed(cross_val_score)(clone(estimator), X[chosen + [c]], y, cv=folds, scoring=scoring)
            for c in candidates)
        means = np.array([t.mean() for t in trials])
        best = int(np.argmax(means))  # ties go to the earlier column, for determinism
        chosen.append(candidates.pop(best))
        scores.append(float(means[best]))
    return pd.DataFrame(dict(zip(SELECTION_COLUMNS, (np.arange(1, len(chosen) + 1), chosen, scores))))
