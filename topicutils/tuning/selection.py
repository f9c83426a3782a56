"""Forward greedy feature selection, fitted on training rows only.

The paper ranks features by a forward greedy selection with an RBF-kernel SVM (Hadjiantonis
et al., 2024, Sec. IV-D): its first feature drives the selective oversampling, its top
three the feature-based heuristics, its top twenty one of the feature sets.
scikit-learn's ``SequentialFeatureSelector`` does the same search but keeps only the final
set, not the order in which features entered nor the score after each step, which the
book needs (the ranking and the selection curve); :func:`forward_selection` therefore runs
the same greedy loop and records both. Every candidate is scored on the same folds, whose
training rows are undersampled to equal class counts once, before the search (an
undersampler's draw depends on the classes only): what ``cross_val_score`` of an
undersampler and the SVM in a pipeline would give, without rebuilding both for each of
the thousands of fits of a search.

With the paper's RBF SVM, most of a candidate's cost was the kernel: libsvm computes it
anew for every fit and every prediction, over all the features chosen so far.
:func:`rbf_cv_scores` instead keeps, per fold, the chosen features' squared distances
between rows and adds one candidate's to them, then trains libsvm on the resulting
precomputed kernel. It computes the same kernel in another order, so its values can
differ from libsvm's in the last bit. The predictions and scores are the same on the tests'
data and on the book's (``tests/tuning/test_selection.py``, ``benchmarks/selection.py``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from imblearn.under_sampling import RandomUnderSampler
from joblib import Parallel, delayed, effective_n_jobs
from sklearn.base import clone
from sklearn.metrics import get_scorer
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold
from sklearn.svm import SVC
from tqdm.auto import tqdm

from topicutils.protocol.evaluate import macro_f1
from topicutils.tuning.kernels import fit_predict_precomputed, precomputable, rbf_gamma


def selected_set_size(top_k: int, quick: bool) -> int:
    """The size of the selected feature set a chapter uses: ``top_k`` (the paper's 20), at
    most 5 in the quick variant (each step of a selection costs a CV per feature)."""
    return min(top_k, 5) if quick else top_k


#: Columns of a selection's table: the step, the feature it added, the CV score after it.
SELECTION_COLUMNS = ["step", "feature", "score"]


def balanced_folds(y, cv: int = 5, random_state: int = 0, balance: bool = True, groups=None
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Stratified folds ``(training rows, validation rows)``, the training rows randomly
    undersampled to equal class counts (in the order an undersampler returns them).
    With ``groups`` (e.g. each row's session), no group is in both parts of a fold."""
    y = np.asarray(y)
    folds = []
    splitter = (StratifiedKFold(cv, shuffle=True, random_state=random_state) if groups is None
                else StratifiedGroupKFold(cv, shuffle=True, random_state=random_state))
    for train, val in splitter.split(np.zeros(len(y)), y, groups):
        if balance:
            sampler = RandomUnderSampler(random_state=random_state)
            sampler.fit_resample(train.reshape(-1, 1), y[train])
            train = train[sampler.sample_indices_]
        folds.append((train, val))
    return folds


def _macro_f1_score(estimator, X: np.ndarray, y: np.ndarray) -> float:
    return macro_f1(y, estimator.predict(X))


def cv_score(estimator, X: np.ndarray, y: np.ndarray, folds, scoring: str = "f1_macro") -> float:
    """Mean validation score of ``estimator`` fitted on each fold's training rows."""
    scorer = _macro_f1_score if scoring == "f1_macro" else get_scorer(scoring)
    return float(np.mean([scorer(clone(estimator).fit(X[train], y[train]), X[val], y[val]) for train, val in folds]))


def _precomputable(estimator, scoring: str) -> bool:
    """Whether candidates can be scored by :func:`rbf_cv_scores`: an RBF SVM, macro F1."""
    return precomputable(estimator) and scoring == "f1_macro"


def rbf_cv_scores(svm: SVC, X: np.ndarray, y: np.ndarray, folds, base: list[int], candidates: list[int]
                  ) -> np.ndarray:
    """Mean validation macro F1 of the RBF SVM ``svm`` on the columns ``base + [c]`` of ``X``,
    for each column ``c`` of ``candidates``: :func:`cv_score` for each, from precomputed kernels."""
    scores = np.empty((len(folds), len(candidates)))
    for f, (train, val) in enumerate(folds):
        rows, n = np.concatenate([train, val]), len(train)
        chosen = np.zeros((len(rows), n))  # squared distances over the base columns, rows x training rows
        kernel = np.empty_like(chosen)
        for column in base:
            np.subtract(X[rows, column, None], X[None, train, column], out=kernel)
            chosen += np.square(kernel, out=kernel)
        for i, column in enumerate(candidates):
            np.subtract(X[rows, column, None], X[None, train, column], out=kernel)
            np.square(kernel, out=kernel)
            kernel += chosen
            kernel *= -rbf_gamma(svm, X[np.ix_(train, base + [column])])
            np.exp(kernel, out=kernel)
            scores[f, i] = macro_f1(y[val], fit_predict_precomputed(svm, kernel[:n], y[train], kernel[n:]))
    return scores.mean(axis=0)


def _candidate_scores(estimator, values, y, folds, base, candidates, scoring, n_jobs) -> np.ndarray:
    """Mean CV score of each candidate column added to the ``base`` columns."""
    if _precomputable(estimator, scoring):  # in one chunk per process: each keeps its folds' distances
        chunks = np.array_split(np.asarray(candidates), min(effective_n_jobs(n_jobs), len(candidates)))
        return np.concatenate(Parallel(n_jobs=n_jobs)(
            delayed(rbf_cv_scores)(estimator, values, y, folds, base, [int(c) for c in chunk]) for chunk in chunks))
    return np.array(Parallel(n_jobs=n_jobs)(
        delayed(cv_score)(estimator, values[:, base + [c]], y, folds, scoring) for c in candidates))


def forward_selection(
    X: pd.DataFrame,  # training rows, already preprocessed
    y,  # their classes
    n_features: int = 3,  # how many features to rank
    *,
    estimator=None,  # default: the paper's RBF SVM
    cv: int = 5,  # stratified folds scoring each candidate
    balance: bool = True,  # undersample each fold's training rows to equal class counts
    scoring: str = "f1_macro",
    random_state: int = 0,
    n_jobs: int | None = None,
    progress: bool = False,
    start: pd.DataFrame | None = None,  # the first steps of this same search, to continue from
    groups=None,  # each row's group (session): the folds then keep every group on one side
) -> pd.DataFrame:
    """Return the features in the order a forward greedy search adds them, with the
    cross-validated score after each step (columns ``step``, ``feature``, ``score``).

    Each step depends only on the features chosen before it, so a search continued from
    its own first steps (``start``) gives what a search run from nothing would."""
    estimator = SVC(kernel="rbf") if estimator is None else estimator
    # the classes' codes, in sorted order: the folds and scores are those of the names, and
    # integer labels spare the estimator and the metric a fifth of their time (object arrays)
    y = np.unique(np.asarray(y), return_inverse=True)[1]
    folds = balanced_folds(y, cv, random_state, balance, groups)
    values = X.to_numpy(dtype=float)
    if not np.isfinite(values).all():  # the precomputed kernels would take them silently
        bad = list(X.columns[~np.isfinite(values).all(axis=0)])
        raise ValueError(f"forward selection needs finite features; {bad[:5]} hold NaN or infinite values: "
                         "preprocess the rows first (topicutils.protocol.preprocessing imputes them)")
    position = {c: i for i, c in enumerate(X.columns)}
    chosen: list[str] = [] if start is None else list(start["feature"])
    scores: list[float] = [] if start is None else list(start["score"])
    candidates = [c for c in X.columns[X.nunique() > 1] if c not in chosen]
    for _ in tqdm(range(min(n_features - len(chosen), len(candidates))), desc="forward selection",
                  disable=not progress, leave=False):
        means = _candidate_scores(estimator, values, y, folds, [position[c] for c in chosen],
                                  [position[c] for c in candidates], scoring, n_jobs)
        best = int(np.argmax(means))  # ties go to the earlier column, for determinism
        chosen.append(candidates.pop(best))
        scores.append(float(means[best]))
    return pd.DataFrame(dict(zip(SELECTION_COLUMNS, (np.arange(1, len(chosen) + 1), chosen, scores))))
