"""Feature scaling as scikit-learn transformers, so it is fitted inside every training fold.

The paper z-scores every feature per participant and then min–max scales it to [−1, 1],
with the normalisation parameters computed on the training set only (Hadjiantonis et al.,
2024, Sec. V-C). :class:`ParticipantScaler` does the first stage: it learns each
participant's mean and standard deviation from the training rows. Participants who have
no training row (those of the holdout session) get the training set's overall statistics
by default (``unseen="global"``); ``unseen="own"`` instead uses the statistics of their
own rows at transform time, which uses no label but does look at the evaluated rows (a
robot could compute it online over a session).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from imblearn.pipeline import Pipeline
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.impute import SimpleImputer
from sklearn.preprocessing import MinMaxScaler
from sklearn.utils.validation import check_is_fitted


class ParticipantScaler(TransformerMixin, BaseEstimator):
    """Z-score each feature per participant, with statistics learnt from training rows.

    Parameters
    ----------
    columns : list of str or None
        Feature columns to scale and return; None: every column but ``group``.
    group : str
        Column naming each row's participant; read, not returned.
    unseen : {"global", "own"}
        Statistics for participants absent from the training rows: the training set's
        overall ones, or those of the participant's own rows in the data transformed.
    min_std : float or None
        Columns whose overall training std is below this are float noise (the dataset's
        ``kinect_spine_x*``); they are returned as 0 rather than blown up to unit
        variance. None scales every column (the paper's behaviour).
    """

    def __init__(self, columns=None, group="participant", unseen="global", min_std=1e-6):
        self.columns = columns
        self.group = group
        self.unseen = unseen
        self.min_std = min_std

    def _check(self, X) -> list[str]:
        if not isinstance(X, pd.DataFrame) or self.group not in X.columns:
            raise ValueError(f"ParticipantScaler needs a DataFrame with a {self.group!r} column naming the participant")
        if self.unseen not in ("global", "own"):
            raise ValueError(f"unseen must be 'global' or 'own', not {self.unseen!r}")
        columns = list(self.columns) if self.columns is not None else [c for c in X.columns if c != self.group]
        missing = [c for c in columns if c not in X.columns]
        if missing:
            raise ValueError(f"columns {missing} are not in the data")
        return columns

    @staticmethod
    def _stats(values: pd.DataFrame, groups: pd.Series) -> tuple[pd.DataFrame, pd.DataFrame]:
        grouped = values.groupby(groups.to_numpy())
        return grouped.mean(), grouped.std(ddof=0)

    def fit(self, X, y=None):
        """Learn the overall and per-participant mean and std of the training rows."""
        columns = self._check(X)
        values = X[columns].astype(float)
        self.feature_names_in_ = np.asarray(columns, dtype=object)
        self.n_features_in_ = len(columns)
        self.mean_, self.std_ = values.mean(), values.std(ddof=0)
        self.participant_mean_, self.participant_std_ = self._stats(values, X[self.group])
        self.near_constant_ = (self.std_ < self.min_std) if self.min_std is not None else self.std_ < 0
        return self

    def _frame_stats(self, X: pd.DataFrame, values: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Mean and std for every row: its participant's, else as ``unseen`` says."""
        groups = X[self.group].to_numpy()
        mean = self.participant_mean_.reindex(groups)
        std = self.participant_std_.reindex(groups)
        unseen = ~pd.Index(groups).isin(self.participant_mean_.index)
        if unseen.any() and self.unseen == "own":
            own_mean, own_std = self._stats(values[unseen], X.loc[unseen, self.group])
            mean.iloc[unseen] = own_mean.reindex(groups[unseen]).to_numpy()
            std.iloc[unseen] = own_std.reindex(groups[unseen]).to_numpy()
        mean = mean.fillna(self.mean_)
        # one row, or a constant column within a participant: fall back to the overall std
        std = std.where(std > 0).fillna(self.std_).replace(0, 1.0)
        return mean.set_axis(X.index), std.set_axis(X.index)

    def transform(self, X):
        """Return the z-scored feature columns (a DataFrame with the input's index)."""
        check_is_fitted(self)
        columns = self._check(X)
        if columns != list(self.feature_names_in_):
            raise ValueError("columns differ from those seen in fit")
        values = X[columns].astype(float)
        mean, std = self._frame_stats(X, values)
        scaled = (values - mean) / std
        scaled.loc[:, self.near_constant_.to_numpy()] = 0.0
        return scaled

    def get_feature_names_out(self, input_features=None):
        check_is_fitted(self)
        return self.feature_names_in_.copy()


def preprocessing_steps(columns: list[str], *, unseen: str = "global", min_std: float | None = 1e-6) -> list:
    """Return the paper's preprocessing as pipeline steps: per-participant z-score, median
    imputation of the few missing values, min–max scaling to [−1, 1]."""
    return [
        ("zscore", ParticipantScaler(columns=columns, unseen=unseen, min_std=min_std)),
        ("impute", SimpleImputer(strategy="median", keep_empty_features=True)),
        ("minmax", MinMaxScaler(feature_range=(-1, 1))),
    ]


def make_preprocessor(columns: list[str], *, unseen: str = "global", min_std: float | None = 1e-6) -> Pipeline:
    """Return the preprocessing as one pipeline with pandas output, fitted on training rows only."""
    return Pipeline(preprocessing_steps(columns, unseen=unseen, min_std=min_std)).set_output(transform="pandas")


def preprocessing_stages(X: pd.DataFrame, columns: list[str], **settings) -> dict[str, pd.DataFrame]:
    """Fit the preprocessing on ``X`` and return its values after each stage, by name."""
    steps = preprocessing_steps(columns, **settings)
    stages, current = {"raw": X[columns]}, X
    names = {"zscore": "z-score per participant", "impute": "imputed", "minmax": "min–max to [−1, 1]"}
    for name, step in steps:
        current = step.set_output(transform="pandas").fit_transform(current)
        if name != "impute":
            stages[names[name]] = current
    return stages
