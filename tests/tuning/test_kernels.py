"""The RBF SVM's grid trained on precomputed kernels scores as libsvm's own fits, the
search keeps plain RBF SVMs, and libsvm called directly predicts as scikit-learn's public
path does."""

from __future__ import annotations

import ctypes

import numpy as np
import pandas as pd
import pytest
from sklearn.datasets import make_classification
from sklearn.exceptions import ConvergenceWarning
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from topicutils.tuning.kernels import fit_predict_precomputed, fit_predict_public, fit_svms, precomputable
from topicutils.tuning.search import FoldGridSearchCV


def test_kernel_fits_predict_as_the_rbf_svms_of_their_settings():
    X, y = make_classification(300, 6, n_informative=4, n_classes=3, random_state=0)
    train, val = np.arange(200), np.arange(200, 300)
    grid = [SVC(C=c, gamma=g, class_weight=w) for c in (0.1, 10) for g in ("scale", "auto", 0.05) for w in (None, "balanced")]
    fitted = fit_svms(grid, [(X[train], y[train], X[val], y[val])])
    for svm, fit in zip(grid, fitted):
        assert fit.svm is svm
        np.testing.assert_array_equal(fit.validation_predictions, SVC(**svm.get_params()).fit(X[train], y[train]).predict(X[val]))
    assert len({tuple(f.validation_predictions) for f in fitted}) > 1  # the settings differ
    assert not precomputable(SVC(probability=True)) and not precomputable(SVC(kernel="linear")) and precomputable(SVC())


def test_the_search_keeps_plain_svms_of_the_chosen_setting():
    X, y = make_classification(240, 5, random_state=1)
    X = pd.DataFrame(X, columns=list("abcde"))
    pipe = Pipeline([("scale", StandardScaler()), ("model", SVC())])
    search = FoldGridSearchCV(pipe, {"model__C": [0.1, 1, 10], "model__gamma": ["scale", 0.3]}, cv=3).fit(X, y)
    for fold, (train, _) in zip(search.best_estimators_, search.folds_):
        model = fold.named_steps["model"]
        assert type(model) is SVC and model.kernel == "rbf" and model.get_params()["C"] == search.best_params_["model__C"]
        plain = Pipeline([("scale", StandardScaler()), ("model", SVC(**model.get_params()))]).fit(X.iloc[train], y[train])
        np.testing.assert_array_equal(fold.decision_function(X), plain.decision_function(X))


@pytest.mark.parametrize("n_classes", [2, 3])
def test_libsvm_called_directly_predicts_as_the_public_path_does(n_classes):
    weights = [0.6] + [0.4 / (n_classes - 1)] * (n_classes - 1)
    X, y = make_classification(260, 6, n_informative=4, n_classes=n_classes, weights=weights, flip_y=0.1,
                               random_state=n_classes)
    labels = np.array(["not appropriate", "appropriate", "needed"])[y]  # strings, as the tasks' classes are
    train, val = np.arange(180), np.arange(180, 260)
    squared = ((X[:, None, :] - X[None, train, :]) ** 2).sum(axis=-1)
    weight = {labels[0]: 3.0}
    seen = set()
    for gamma in (0.02, 0.2, 2.0):
        kernel = np.exp(-gamma * squared)
        for svm in (SVC(C=c, class_weight=w, shrinking=s) for c in (0.1, 1, 100) for w in (None, "balanced", weight)
                    for s in (True, False)):
            plain = SVC(**svm.get_params() | dict(kernel="precomputed")).fit(kernel[train], labels[train])
            direct = fit_predict_precomputed(svm, kernel[train], labels[train], kernel[val])
            np.testing.assert_array_equal(direct, plain.predict(kernel[val]))
            np.testing.assert_array_equal(direct, fit_predict_public(svm, kernel[train], labels[train], kernel[val]))
            seen.add(tuple(direct))
    assert len(seen) > 5  # the settings give different models
    with pytest.raises(ValueError, match="one class only"):
        fit_predict_precomputed(SVC(), kernel[:3, :3], np.repeat(labels[0], 3), kernel[3:5, :3])
    with pytest.raises(ValueError, match="rows x 180 training rows"):
        fit_predict_precomputed(SVC(), kernel[train], labels[train], kernel[val, :10])
    with pytest.warns(ConvergenceWarning, match="max_iter=2"):
        fit_predict_precomputed(SVC(max_iter=2), kernel[train], labels[train], kernel[val])
    with pytest.raises(ValueError, match="broken ties"):
        fit_predict_precomputed(SVC(break_ties=True), kernel[train], labels[train], kernel[val])


def test_libsvm_called_directly_keeps_quiet(capfd):
    from sklearn.svm import _libsvm

    _libsvm.set_verbosity_wrap(1)  # as in a new process, before any SVC.fit: libsvm prints its progress
    kernel = np.exp(-np.subtract.outer(np.arange(40.0), np.arange(40.0)) ** 2 / 50)
    fit_predict_precomputed(SVC(), kernel, np.arange(40) % 2, kernel)
    ctypes.CDLL(None).fflush(None)  # libsvm writes with C's stdio
    assert "optimization finished" not in capfd.readouterr().out
