"""Feature scaling as scikit-learn transformers, so it is fitted inside every training fold.

The paper z-scores every feature per participant and then min–max scales it to [−1, 1],
with the normalisation parameters computed on the training set only (Hadjiantonis et al.,
2024, Sec. V-C). :class:`ParticipantScaler` does the first stage: it learns each
participant's mean and standard deviation from the training rows. Participants who have
no training row (those of the holdout session) get the statistics of their own rows at
transform time by default (``unseen="own"``), or the training set's overall statistics
(``unseen="global"``). ``"own"`` uses no label but does look at the evaluated rows (a
robot could compute it online over a session). The paper z-scores "for each participant"
(Sec. V-C), which only ``"own"`` does for a holdout session's participants, so it is the
runner's default.

A participant's statistics may also draw on label-free ``context`` rows: for step 2, whose
training rows are only a participant's *appropriate*/*needed* utterances, the runner passes
the split's other training rows, so that a participant is centred on all their speech in
the training set (never on an evaluated row). These rows are data, not settings: a clone
of a scaler (one per CV fold and grid setting) shares them with the scaler it was cloned
from rather than copying them (:class:`RowsShared`), since no scaler changes them.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import pandas as pd
from imblearn.pipeline import Pipeline
from sklearn.base import BaseEstimator, TransformerMixin, clone
from sklearn.impute import SimpleImputer
from sklearn.preprocessing import MinMaxScaler
from sklearn.utils.validation import check_is_fitted

from topicutils.data.sequences import sequence_column
from topicutils.data.state import STATE_COLUMNS


def _take(stats: pd.DataFrame, at: np.ndarray) -> np.ndarray:
    """Rows ``at`` of a table of statistics as an array; NaN where ``at`` is -1 (no row)."""
    out = np.full((len(at), stats.shape[1]), np.nan)
    out[at >= 0] = stats.to_numpy(dtype=float)[at[at >= 0]]
    return out


class RowsShared:
    """Mixin for the scalers whose ``context`` and ``unseen_rows`` are tables of rows: a
    clone takes the same tables, not copies (scikit-learn's :func:`~sklearn.base.clone`
    copies every parameter that is not an estimator). A grid search clones a scaler for
    every fold, so copies of a step-2 split's context rows would be kept five or six times
    per fitted model; the scalers only read them."""

    _shared = ("context", "unseen_rows")

    def __sklearn_clone__(self):
        params = self.get_params(deep=False)
        return type(self)(**{k: v if k in self._shared else clone(v, safe=False) for k, v in params.items()})


class ParticipantScaler(RowsShared, TransformerMixin, BaseEstimator):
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
    context : DataFrame or None
        More rows (the same columns and ``group``, no labels) whose values count in the
        statistics learnt by ``fit``, beside the rows fitted; they are never transformed.
    unseen_rows : DataFrame or None
        With ``unseen="own"``: rows (no labels) whose statistics z-score a participant
        absent from the training rows, e.g. all of a holdout participant's utterances
        when only a class-balanced share of them is evaluated; a participant not in them
        gets the statistics of their rows in the data transformed.
    unscaled : list of str or None
        Columns among ``columns`` returned as they are: the discussion's state
        (:mod:`topicutils.data.state`), whose statistics over a held-out participant's own
        rows would tell the future (how long the session lasts, how many topics it has).
    """

    def __init__(self, columns=None, group="participant", unseen="own", min_std=1e-6, context=None,
                 unseen_rows=None, unscaled=None):
        self.columns = columns
        self.group = group
        self.unseen = unseen
        self.min_std = min_std
        self.context = context
        self.unseen_rows = unseen_rows
        self.unscaled = unscaled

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

    def _extra(self, name: str, columns: list[str]) -> pd.DataFrame:
        """The rows of parameter ``name``, with ``columns`` and the group column."""
        rows = getattr(self, name)
        missing = [c for c in columns + [self.group] if c not in rows.columns]
        if missing:
            raise ValueError(f"the {name} rows lack the columns {missing}")
        return rows[columns + [self.group]]

    @staticmethod
    def _stats(values: pd.DataFrame, groups: pd.Series) -> tuple[pd.DataFrame, pd.DataFrame]:
        grouped = values.groupby(groups.to_numpy())
        return grouped.mean(), grouped.std(ddof=0)

    def fit(self, X, y=None):
        """Learn the overall and per-participant mean and std of the training rows (and of
        the ``context`` rows, if any), and the per-participant ones of ``unseen_rows``."""
        columns = self._check(X)
        if self.context is not None and len(self.context):
            X = pd.concat([X[columns + [self.group]], self._extra("context", columns)], ignore_index=True)
        values = X[columns].astype(float)
        self.feature_names_in_ = np.asarray(columns, dtype=object)
        self.n_features_in_ = len(columns)
        self.mean_, self.std_ = values.mean(), values.std(ddof=0)
        self.participant_mean_, self.participant_std_ = self._stats(values, X[self.group])
        given = self._extra("unseen_rows", columns) if self.unseen_rows is not None and len(self.unseen_rows) else None
        self.unseen_mean_, self.unseen_std_ = (self._stats(given[columns].astype(float), given[self.group])
                                               if given is not None else (values.iloc[:0], values.iloc[:0]))
        self.near_constant_ = (self.std_ < self.min_std) if self.min_std is not None else self.std_ < 0
        return self

    def _frame_stats(self, X: pd.DataFrame, values: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std for every row (arrays, rows × columns): its participant's, else as
        ``unseen`` says. Rows are picked by position, not reindexed frames: the same
        values, at a small part of pandas' cost on every transform of every fold."""
        groups = X[self.group].to_numpy()
        at = self.participant_mean_.index.get_indexer(groups)
        mean, std = _take(self.participant_mean_, at), _take(self.participant_std_, at)
        unseen = at < 0
        if unseen.any() and self.unseen == "own":  # the unseen_rows' statistics, else the rows' own
            rows = np.flatnonzero(unseen)
            given = self.unseen_mean_.index.get_indexer(groups[rows])
            mean[rows], std[rows] = _take(self.unseen_mean_, given), _take(self.unseen_std_, given)
            rows = rows[given < 0]
            if len(rows):
                own_mean, own_std = self._stats(values.iloc[rows], X[self.group].iloc[rows])
                own = own_mean.index.get_indexer(groups[rows])
                mean[rows], std[rows] = _take(own_mean, own), _take(own_std, own)
        mean = np.where(np.isnan(mean), self.mean_.to_numpy(), mean)
        # one row, or a constant column within a participant: fall back to the overall std (0: 1)
        std = np.where(std > 0, std, self.std_.to_numpy())
        return mean, np.where(std == 0, 1.0, std)

    def transform(self, X):
        """Return the z-scored feature columns (a DataFrame with the input's index)."""
        check_is_fitted(self)
        columns = self._check(X)
        if columns != list(self.feature_names_in_):
            raise ValueError("columns differ from those seen in fit")
        values = X[columns].astype(float)
        mean, std = self._frame_stats(X, values)
        scaled = (values.to_numpy() - mean) / std
        scaled[:, self.near_constant_.to_numpy()] = 0.0
        if self.unscaled:
            kept = np.isin(columns, list(self.unscaled))
            scaled[:, kept] = values.to_numpy()[:, kept]
        return pd.DataFrame(scaled, index=X.index, columns=columns)

    def get_feature_names_out(self, input_features=None):
        check_is_fitted(self)
        return self.feature_names_in_.copy()


def preprocessing_steps(columns: list[str], *, unseen: str = "own", min_std: float | None = 1e-6, context=None,
                        unseen_rows=None) -> list:
    """Return the paper's preprocessing as pipeline steps: per-participant z-score (see
    :class:`ParticipantScaler` for ``context`` and ``unseen_rows``; the discussion's state
    is left as it is), median imputation of the few missing values, min–max scaling to [−1, 1]."""
    unscaled = [c for c in columns if c in STATE_COLUMNS] or None
    return [
        ("zscore", ParticipantScaler(columns=columns, unseen=unseen, min_std=min_std, context=context,
                                     unseen_rows=unseen_rows, unscaled=unscaled)),
        ("impute", SimpleImputer(strategy="median", keep_empty_features=True)),
        ("minmax", MinMaxScaler(feature_range=(-1, 1))),
    ]


def make_preprocessor(columns: list[str], **settings) -> Pipeline:
    """Return the preprocessing as one pipeline with pandas output, fitted on training rows
    only; ``settings`` as :func:`preprocessing_steps` takes them."""
    return Pipeline(preprocessing_steps(columns, **settings)).set_output(transform="pandas")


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


def _inside(estimator, kind):
    """Every instance of ``kind`` inside a (fitted) estimator: its steps, parameters and
    fitted attributes that are estimators, searched through."""
    if isinstance(estimator, kind):
        yield estimator
    if isinstance(estimator, (list, tuple)):
        for part in estimator:
            yield from _inside(part, kind)
    elif isinstance(estimator, BaseEstimator):
        for value in vars(estimator).values():
            if isinstance(value, (BaseEstimator, list, tuple)):
                yield from _inside(value, kind)


def participant_scalers(estimator):
    """Every :class:`ParticipantScaler` inside a (fitted) estimator: its steps, parameters
    and fitted attributes that are estimators, searched through."""
    yield from _inside(estimator, ParticipantScaler)


def without_rows(estimator):
    """Let go of the rows the scalers inside a fitted estimator read at fit (``context``,
    ``unseen_rows``), to keep the fitted model: a fitted scaler transforms with the
    statistics it learnt from them, never the rows; the estimator, changed in place, is
    returned. A step-2 sequence network's rows are most of its file otherwise."""
    for scaler in list(_inside(estimator, RowsShared)):
        scaler.context = scaler.unseen_rows = None
    return estimator


@contextmanager
def unseen_as(estimator, unseen: str):
    """Within the block, every :class:`ParticipantScaler` of ``estimator`` z-scores
    participants without training rows as ``unseen`` says (no refit: the setting only
    matters when transforming)."""
    scalers = list(participant_scalers(estimator))
    before = [s.unseen for s in scalers]
    for scaler in scalers:
        scaler.unseen = unseen
    try:
        yield estimator
    finally:
        for scaler, value in zip(scalers, before):
            scaler.unseen = value


class SequenceScaler(RowsShared, TransformerMixin, BaseEstimator):
    """The paper's preprocessing for sequences: per-participant z-score, imputation and
    min–max to [−1, 1] of each signal, with statistics pooled over the time steps (so the
    shape of a signal over the 4 s survives), fitted on training rows only.

    Works on a wide table of ``signal@step`` columns plus ``group``; other columns (e.g.
    an aggregated feature the balancing needs) are passed through unchanged. ``context``
    and ``unseen_rows`` are wide rows, as :class:`topicutils.protocol.preprocessing.ParticipantScaler`
    takes them; once fitted, the scaler keeps their statistics, not their rows reshaped.
    """

    def __init__(self, n_steps: int = 17, group: str = "participant", unseen: str = "own",
                 min_std: float | None = 1e-6, context=None, unseen_rows=None):
        self.n_steps = n_steps
        self.group = group
        self.unseen = unseen
        self.min_std = min_std
        self.context = context
        self.unseen_rows = unseen_rows

    def _long(self, X: pd.DataFrame) -> pd.DataFrame:
        """One row per utterance and step, one column per signal, with the participant."""
        columns = [sequence_column(s, t) for t in range(self.n_steps) for s in self.signals_]
        values = X[columns].to_numpy(dtype=np.float32).reshape(len(X), self.n_steps, len(self.signals_))
        long = pd.DataFrame(values.reshape(-1, values.shape[2]), columns=self.signals_)
        long[self.group] = np.repeat(X[self.group].to_numpy(), self.n_steps)
        return long

    def fit(self, X, y=None):
        self.signals_ = list(dict.fromkeys(c.split("@")[0] for c in X.columns if "@" in c))
        self.passthrough_ = [c for c in X.columns if "@" not in c and c != self.group]  # e.g. for balancing
        extra = {name: None if rows is None or not len(rows) else self._long(rows)
                 for name, rows in (("context", self.context), ("unseen_rows", self.unseen_rows))}
        self.preprocessor_ = make_preprocessor(self.signals_, unseen=self.unseen, min_std=self.min_std, **extra)
        self.preprocessor_.fit(self._long(X))
        # the statistics are learnt: the reshaped copies of the rows are not kept with them
        self.preprocessor_.set_params(zscore__context=None, zscore__unseen_rows=None)
        return self

    def transform(self, X) -> pd.DataFrame:
        """Return the scaled ``signal@step`` columns, then the passed-through ones."""
        check_is_fitted(self)
        scaled = self.preprocessor_.transform(self._long(X)).to_numpy().reshape(len(X), self.n_steps, -1)
        columns = [sequence_column(s, t) for t in range(self.n_steps) for s in self.signals_]
        wide = pd.DataFrame(scaled.reshape(len(X), -1), columns=columns, index=X.index)
        return pd.concat([wide, X[self.passthrough_]], axis=1)

    def fit_transform(self, X, y=None) -> pd.DataFrame:
        return self.fit(X, y).transform(X)

    def set_output(self, *, transform=None):
        """Accepted for pipelines' ``set_output``: the output is always a DataFrame."""
        return self
