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
of them small. On a few hundred rows, ``SVC.fit`` and ``predict`` spend most of their time
on their per-call checks of their inputs, not in libsvm, even under
``sklearn.config_context(assume_finite=True, skip_parameter_validation=True)``
(:func:`fit_predict_public`, which still checks each array several times).
:func:`fit_predict_precomputed` calls libsvm as they do, from scikit-learn's private
``sklearn.svm._libsvm``, after checking once what they check each time. This is the one
module that does: the public path takes the forward selection about 1.35 times as long
(``benchmarks/selection.py``, which runs both; the book's page *How the book runs fast*
says what that is of the full run and of CI's). scikit-learn is pinned, and
``tests/tuning/test_kernels.py`` holds its predictions equal to the public path's.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from sklearn import config_context
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics.pairwise import euclidean_distances
from sklearn.svm import SVC, _libsvm
from sklearn.utils import check_array, check_random_state
from sklearn.utils.class_weight import compute_class_weight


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
    ``validation_kernel`` (rows x training rows): ``SVC.fit`` and ``predict``'s result,
    with finite kernels taken as given."""
    if not precomputable(svm) or svm.break_ties:
        raise ValueError(f"fit_predict_precomputed takes an RBF SVC without Platt's probabilities or broken ties, "
                         f"not {svm!r}")
    kernel, validation_kernel = (np.ascontiguousarray(k, dtype=np.float64) for k in (kernel, validation_kernel))
    if kernel.shape != (len(kernel), len(kernel)) or validation_kernel.shape[1:] != (len(kernel),):
        raise ValueError(f"a training kernel of rows x rows and a validation kernel of rows x {len(kernel)} training "
                         f"rows are needed, not {kernel.shape} and {validation_kernel.shape}")
    classes, codes = np.unique(np.asarray(y), return_inverse=True)
    if len(classes) < 2:
        raise ValueError(f"the training rows hold one class only ({classes[0]!r}): an SVM needs two or more")
    weights = (np.ones(len(classes)) if svm.class_weight is None
               else compute_class_weight(svm.class_weight, classes=classes, y=np.asarray(y)))
    seed = check_random_state(svm.random_state).randint(np.iinfo("i").max)  # SVC.fit draws it (libsvm ignores it here)
    _libsvm.set_verbosity_wrap(svm.verbose)  # libsvm's own setting, for the process: SVC.fit sets it each time
    support, vectors, n_support, dual, intercept, prob_a, prob_b, status, _ = _libsvm.fit(
        kernel, codes.astype(np.float64), svm_type=0, sample_weight=np.empty(0), class_weight=weights,
        kernel="precomputed", C=svm.C, nu=svm.nu, probability=False, degree=svm.degree, shrinking=svm.shrinking,
        tol=svm.tol, cache_size=svm.cache_size, coef0=svm.coef0, gamma=0.0, epsilon=svm.epsilon,
        max_iter=svm.max_iter, random_seed=seed)
    if not (np.isfinite(dual).all() and np.isfinite(intercept).all()):
        raise ValueError("the SVM's dual coefficients or intercepts are not finite: check the kernel's values")
    if status == 1:  # as SVC.fit warns
        warnings.warn(f"libsvm stopped at max_iter={svm.max_iter} before it converged", ConvergenceWarning, stacklevel=2)
    predicted = _libsvm.predict(validation_kernel, support, vectors, n_support, dual, intercept, prob_a, prob_b,
                                svm_type=0, kernel="precomputed", degree=svm.degree, coef0=svm.coef0, gamma=0.0,
                                cache_size=svm.cache_size)
    return classes.take(predicted.astype(np.intp))


def fit_predict_public(svm: SVC, kernel: np.ndarray, y, validation_kernel: np.ndarray) -> np.ndarray:
    """:func:`fit_predict_precomputed` through scikit-learn's public API only:
    ``SVC(kernel="precomputed")`` with the checks a computed kernel cannot fail switched off."""
    model = clone(svm).set_params(kernel="precomputed", gamma=1.0)  # gamma is not used on a precomputed kernel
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
