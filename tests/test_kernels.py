"""The RBF SVM's grid trained on precomputed kernels scores as libsvm's own fits, and the
search keeps plain RBF SVMs."""

from __future__ import annotations

import numpy as np
import pandas as pd
from sklearn.datasets import make_classification
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from topicutils.kernels import fit_svms, precomputable
from topicutils.search import FoldGridSearchCV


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
