import numpy as np
import pandas as pd
import pytest
from imblearn.pipeline import Pipeline
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.model_selection import StratifiedKFold, cross_validate

from topicutils.protocol.sampling import make_balancer, selective_balance, target_count


def _data(seed=0):
    rng = np.random.default_rng(seed)
    y = np.array(["a"] * 300 + ["b"] * 80 + ["c"] * 40)
    X = pd.DataFrame({"f": rng.normal(size=len(y)), "g": rng.normal(size=len(y))})
    return X, pd.Series(y)


def test_classes_end_equal_at_the_middle_count():
    X, y = _data()
    _, out = selective_balance(X, y, feature="f", random_state=0)
    assert out.value_counts().to_dict() == {"a": 80, "b": 80, "c": 80}
    assert target_count(np.array([300, 80, 40]), "min") == 40 and target_count(np.array([3, 5]), 7) == 7


def test_largest_class_is_undersampled_without_duplicates():
    X, y = _data()
    Xb, yb = selective_balance(X, y, feature="f", random_state=0)
    a = Xb.index[yb.to_numpy() == "a"]
    assert a.is_unique and set(a) <= set(X.index[y == "a"])


def test_duplicates_come_only_from_the_interquartile_band():
    X, y = _data()
    Xb, yb = selective_balance(X, y, feature="f", random_state=0)
    c_rows = X.index[y == "c"]
    low, high = np.percentile(X.loc[c_rows, "f"], [25, 75])
    drawn = Xb.index[yb.to_numpy() == "c"]
    assert set(c_rows) <= set(drawn)  # every original row kept
    extra = pd.Index(drawn).value_counts()
    duplicated = extra[extra > 1].index
    assert len(duplicated) > 0
    assert X.loc[duplicated, "f"].between(low, high).all()
    assert len(drawn) - len(c_rows) == 40


def test_same_seed_same_rows():
    X, y = _data()
    first = selective_balance(X, y, feature="f", random_state=3)[0].index
    assert first.equals(selective_balance(X, y, feature="f", random_state=3)[0].index)
    assert not first.equals(selective_balance(X, y, feature="f", random_state=4)[0].index)


class _Spy(ClassifierMixin, BaseEstimator):
    """Remembers the rows it was trained on; predicts the first class."""

    def fit(self, X, y):
        self.rows_ = np.asarray(X.index)
        self.classes_ = np.unique(y)
        return self

    def predict(self, X):
        return np.full(len(X), self.classes_[0])


def test_resampling_happens_inside_training_folds_only():
    X, y = _data()
    pipe = Pipeline([("balance", make_balancer("f", random_state=0)), ("model", _Spy())])
    folds = list(StratifiedKFold(5, shuffle=True, random_state=0).split(X, y))
    fitted = cross_validate(pipe, X, y, cv=folds, return_estimator=True)["estimator"]
    for (train, validation), estimator in zip(folds, fitted):
        seen = set(estimator[-1].rows_)
        assert seen <= set(X.index[train]) and not seen & set(X.index[validation])


def test_bad_target_is_refused():
    with pytest.raises(ValueError, match="target must be"):
        target_count(np.array([1, 2]), "mean")
