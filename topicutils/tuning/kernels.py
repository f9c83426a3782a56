"""The RBF SVM's grid from precomputed kernels.

The paper's SVM is tuned over ``C`` and ``gamma`` (Hadjiantonis et al., 2024, Sec. IV-B). libsvm
computes the kernel anew in every fit, over all 88 features, and that is most of a fit's
time on this data. The squared distances between a fold's rows do not depend on the
setting, and the kernel depends only on ``gamma``. :func:`fit_svms` therefore computes
the distances once per fold and the kernel once per ``gamma``, and trains libsvm on it for
every ``C``. These fits score the grid; the fold models a search keeps are the plain RBF
SVMs of the chosen setting, fitted on the same rows (:class:`KernelFit`).

The kernel is computed in another order than libsvm's own, so its values can differ in
the last bit. The grid's scores and choice are those of ``GridSearchCV``
(``tests/tuning/test_search.py``).

The grid and the forward selection train thousands of SVMs on precomputed kernels, most
of them small. :func:`fit_predict_precomputed` trains scikit-learn's own
``SVC(kernel="precomputed")`` under ``config_context(assume_finite=True,
skip_parameter_validation=True)``, which skips the checks a kernel computed here cannot
fail. Calling libsvm directly (scikit-learn's private module) skipped the rest of them too,
but bought too small a share of the full run to keep (the book's page on speed).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from sklearn import config_context
from sklearn.base import clone
from sklearn.metrics.pairwise import euclidean_distances
from sklearn.svm import SVC
from sklearn.utils import check_array


def rbf_gamma(svm: SVC, X: np.ndarray) -> float:
    """The RBF kernel's ``gamma`` that ``svm`` would use on training rows ``X``."""
    if svm.gamma == "scale":
        variance = X.var()
        return 1.0 / (X.shape[1] * variance) if variance != 0 else 1.0
    return 1.0 / X.shape[1] if svm.gamma == "auto" else float(svm.gamma)


def precomputable(estimator) -> bool:
    """Whether an estimator is an RBF SVM that :func:`fit_svms` can train on precomputed
    kernels (not one with Platt's probabilities, which draw their own folds)."""
    return type(estimator) is SVC and estimator.kernel == "rbf" and estimator.probability is not True


def fit_predict_precomputed(svm: SVC, kernel: np.ndarray, y, validation_kernel: np.ndarray) -> np.ndarray:
    """The classes that ``svm``'s settings with ``kernel="precomputed"``, fitted on the
    training rows' ``kernel`` (rows x rows) and classes ``y``, predict for the rows of
    ``validation_kernel`` (rows x training rows), finite kernels taken as given."""
    if not precomputable(svm) or svm.break_ties:
        raise ValueError(f"fit_predict_precomputed takes an RBF SVC without Platt's probabilities or broken ties, "
                         f"not {svm!r}")
    # gamma is not used on a precomputed kernel: a number spares fit the kernel's variance
    model = clone(svm).set_params(kernel="precomputed", gamma=1.0)
    with config_context(assume_finite=True, skip_parameter_validation=True):
        return model.fit(kernel, y).predict(validation_kernel)


class KernelFit(NamedTuple):
    """An RBF SVM of the grid trained on a precomputed kernel, as the search scores it: its
    setting and its predictions on the fold's validation rows. The search keeps, for the
    chosen setting, the plain SVM fitted on the same rows."""

    svm: SVC  # the setting, unfitted
    validation_predictions: np.ndarray


def fit_svms(estimators, datasets, progress: bool = False) -> list[KernelFit]:
    """Fit RBF SVMs that differ only in ``C`` and ``gamma`` (and share their data) on the
    kernel of their training rows, computed once per ``gamma``, and predict the fold's
    validation rows."""
    X, y, X_val, _ = datasets[0]
    X, X_val, y = check_array(X, dtype=np.float64), check_array(X_val, dtype=np.float64), np.asarray(y)
    distances = euclidean_distances(X, squared=True), euclidean_distances(X_val, X, squared=True)
    kernels = [np.empty_like(d) for d in distances]  # (training, validation) rows x training rows
    gammas = [rbf_gamma(svm, X) for svm in estimators]
    fitted = [None] * len(estimators)
    for gamma in dict.fromkeys(gammas):  # one kernel at a time, in the grid's order
        for kernel, squared in zip(kernels, distances):
            np.exp(np.multiply(squared, -gamma, out=kernel), out=kernel)
        for i in (i for i, g in enumerate(gammas) if g == gamma):
            fitted[i] = KernelFit(estimators[i], fit_predict_precomputed(estimators[i], kernels[0], y, kernels[1]))
    return fitted
