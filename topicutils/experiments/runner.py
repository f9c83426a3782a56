"""One experiment runner for every model, task, group of sessions and split.

A *cell* of the experiment grid is (group of sessions, split, model, feature set) and runs
one or more tasks on that split. For each task, the runner builds the pipeline

    per-participant z-score → imputation → min–max to [−1, 1] → selective balancing → model

(everything before the model fitted on training rows only, the balancing applied to
training rows only), tunes it by grid search with 5-fold stratified CV on macro F1 and
scores each of the best setting's five fold models on every evaluation set, as the paper
does (Hadjiantonis et al., 2024, Sec. V-D). The searches run on
:class:`topicutils.tuning.search.FoldGridSearchCV`, which fits the preprocessing once per fold
and keeps the fold models; the torch networks' fits (LSTM, GRU and MLP, each stopped
early on its validation fold, as in the paper) are trained together, and :meth:`ExperimentRunner.run`
hands it the cells of every split at once. Baselines go through the same path
(:class:`topicutils.models.registry.ModelSpec` says how each is scored).

The result of a cell is a tidy table, one row per fold model ("member") and evaluation
set (scored by :mod:`topicutils.protocol.evaluate`), with macro and per-class F1, the confusion
matrix, the chosen parameters and the fit time. Cells are cached on disk (atomically
written, keyed by the data, the settings and the computing modules' code:
:mod:`topicutils.utils.cache`), so an interrupted run loses nothing and a rerun reuses them.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import defaultdict
from contextlib import ExitStack
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import NamedTuple

import joblib
import numpy as np
import pandas as pd
from imblearn.pipeline import Pipeline
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold
from tqdm.auto import tqdm

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.data.features import FEATURE_COLUMNS, SEQUENCE_OFFSETS, feature_set, sequence_signal
from topicutils.data.sequences import load_sequences, sequence_column, wide_sequences
from topicutils.data.state import STATE_COLUMNS
from topicutils.experiments.backends import client_from_env, map_batches
from topicutils.models.registry import CLASSIC_MODELS, MODELS, SEQUENCE_MODELS, STRONGER_MODELS, ModelSpec, model  # noqa: F401
from topicutils.protocol.evaluate import UNSEEN, TwoStepDecision, ensemble_scores, score_members
from topicutils.protocol.preprocessing import (
    SequenceScaler,
    make_preprocessor,
    preprocessing_steps,
    unseen_as,
    without_rows,
)
from topicutils.protocol.sampling import make_balancer
from topicutils.protocol.splits import PaperSplit, Split
from topicutils.protocol.tasks import GROUPS as GROUP_SIZES
from topicutils.protocol.tasks import select_group, task
from topicutils.tuning.search import FoldGridSearchCV, fit_searches
from topicutils.tuning.selection import SELECTION_COLUMNS, forward_selection
from topicutils.utils.cache import atomic_json, atomic_write, code_fingerprint, computing, environment_fingerprint
from topicutils.utils.paths import cache_dir
from topicutils.utils.profiling import timed

#: Columns that the rule baseline reads (never model features).
RULE_COLUMNS = ["amount_speech", "duration_pause"]
TWO_STEP = "two_step"
#: Data variants: the paper's (25 sessions, complete rows) and the whole public release.
VARIANTS = {"paper": PAPER_VARIANT, "public": {}}
#: The groups of sessions, by name (:data:`topicutils.protocol.tasks.GROUPS` gives their sizes).
GROUPS = tuple(GROUP_SIZES)
#: Folds of the tuning CV inside a split's training rows (see :class:`ExperimentRunner`).
INNER = ("stratified", "session")


class Fitted(NamedTuple):
    """A model fitted for one task of a cell."""

    members: list  # the best setting's fold models (a heuristic: one per feature; the rule: one)
    params: dict  # the setting the grid search chose
    cv_score: float  # its mean CV macro F1 (NaN where nothing is tuned)


@dataclass(frozen=True)
class Cell:
    """One cell of the experiment grid."""

    group: str  # "2-person", "3-person" or "all"
    split: int  # index of the split the splitter yields for this group
    model: str  # a key of topicutils.models.registry.MODELS
    tasks: tuple[str, ...] = ("three_class",)  # with both steps, the chained decision is added
    features: str = "all"  # a feature set of topicutils.data.features.feature_set


def _fingerprint(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:24]


class ExperimentRunner:
    """Run cells of the experiment grid on a table of utterances, with any splitter.

    Parameters
    ----------
    utterances : DataFrame
        From :func:`topicutils.data.dataset.load_utterances` (any variant).
    splitter : object with ``split(rows)``, optional
        Default: the paper's split over 5 seeds (:class:`topicutils.protocol.splits.PaperSplit`).
    quick : bool
        Use the models' quick grids.
    n_select : int
        Features ranked by forward selection per split and task (the balancing uses the
        first, the feature-based heuristic the first three).
    selector : classifier, optional
        The estimator whose CV score ranks the forward selection's candidates (default:
        the paper's RBF SVM, :func:`topicutils.tuning.selection.forward_selection`); a lighter one
        (e.g. linear discriminant analysis) where the selection is not what is studied.
    unseen : {"own", "global"}
        How to z-score participants without training rows (:mod:`topicutils.protocol.preprocessing`):
        with their own statistics, from all their utterances in the data (label-free), or
        the training set's. Evaluation sets with such participants are scored both ways:
        :meth:`run` returns the rows of this setting, ``run(..., unseen=other)`` the other's.
    participant_stats : {"split", "task"}
        Rows a training participant's statistics come from: all the split's training rows
        (no label is read, so step 2's participants are centred on all their speech, not
        only on their *appropriate*/*needed* utterances), or the task's training rows only.
    min_std : float or None
        Columns below this training std are float noise and set to 0 (None: keep).
    inner : {"stratified", "session"}
        Folds of the tuning CV (and of the feature selection) inside a split's training
        rows: stratified over utterances, as the paper does, or stratified and grouped by
        session (no session in both an inner training and an inner validation fold), for
        evaluation on unseen groups. Grouped, a validation fold's participants are
        z-scored on their own rows of that fold, as an unseen session's are.
    grids : dict, optional
        Grids to search instead of the models' own, by model name (``{"GRU": {"hidden_size":
        [16, 32]}}``), e.g. a lighter one where a study has many splits.
    keep_predictions : bool
        Also keep, per cell, the class scores of its fold models together on every
        evaluated row and their out-of-fold scores on the training rows
        (:meth:`predictions`), for metrics over rows and operating thresholds.
    n_jobs : int
        Parallel jobs of the grid search, the CV refit and the selection.
    use_cache : bool
        Reuse cells and rankings computed before with the same data, settings and code.
    data_dir : path, optional
        Dataset folder the sequences are read from (default: as :func:`topicutils.utils.paths.data_dir`).
    sequences : DataFrame, optional
        Wide ``signal@step`` table aligned row for row with ``utterances``, for sequence
        models (default: the dataset's 4 Hz features, loaded when first needed).
    client : distributed.Client, optional
        A Dask cluster to compute the cells on (:mod:`topicutils.experiments.backends`); default: here
        and in ``n_jobs`` local processes.
    """

    def __init__(self, utterances: pd.DataFrame, splitter=None, *, quick: bool = False, n_select: int = 3,
                 selector=None, cv: int = 5, unseen: str = "own", participant_stats: str = "split",
                 min_std: float | None = 1e-6, inner: str = "stratified", grids: dict | None = None,
                 keep_predictions: bool = False, n_jobs: int | None = None, use_cache: bool = True, data_dir=None,
                 sequences: pd.DataFrame | None = None, client=None):
        self.utterances = utterances.reset_index(drop=True)
        self.splitter = splitter if splitter is not None else PaperSplit()
        if unseen not in UNSEEN or participant_stats not in ("split", "task"):
            raise ValueError(f"unseen must be one of {UNSEEN} (not {unseen!r}) and participant_stats 'split' or "
                             f"'task' (not {participant_stats!r})")
        self.quick, self.n_select, self.cv, self.unseen, self.min_std = quick, n_select, cv, unseen, min_std
        self.selector = selector
        self.participant_stats = participant_stats
        if inner not in INNER:
            raise ValueError(f"inner must be one of {INNER}, not {inner!r}")
        self.inner, self.grids, self.keep_predictions = inner, dict(grids or {}), keep_predictions
        unknown = set(self.grids) - set(MODELS)
        if unknown:
            raise ValueError(f"grids names unknown models {sorted(unknown)}; choose from {list(MODELS)}")
        self.n_jobs, self.use_cache, self.client = n_jobs, use_cache, client
        self._splits: dict[str, list[Split]] = {}
        self._rows: dict[str, pd.DataFrame] = {}
        self._selections: dict[Path, dict] = {}
        self._sequences = None if sequences is None else sequences.set_axis(self.utterances.index)
        self._searched: dict[tuple[Cell, str], tuple[FoldGridSearchCV, float]] = {}
        self._fitted: dict[tuple[Cell, str], Fitted] = {}
        self.data_dir = data_dir  # where the sequences are read, for sequence models
        data = [int(pd.util.hash_pandas_object(self.utterances.astype({"label": str}), index=True).sum())]
        if sequences is not None:
            data.append(int(pd.util.hash_pandas_object(sequences, index=False).sum()))
        self._key = dict(data=data, splitter=repr(vars(self.splitter)), quick=quick, n_select=n_select, cv=cv,
                         # by its hash, not its repr, which elides long parameters
                         selector=None if selector is None else f"{type(selector).__name__}:{joblib.hash(selector)}",
                         unseen=unseen, participant_stats=participant_stats, min_std=min_std, inner=inner,
                         code=code_fingerprint(), environment=environment_fingerprint())

    # -- data ------------------------------------------------------------------------
    def rows(self, group: str) -> pd.DataFrame:
        """The utterances of a group of sessions, indexed from 0 (memoised)."""
        if group not in self._rows:
            self._rows[group] = select_group(self.utterances, group).reset_index(names="utterance_row")
        return self._rows[group]

    def sequence_table(self) -> pd.DataFrame:
        """The 4 Hz sequences of every utterance as a wide ``signal@step`` table (loaded once)."""
        if self._sequences is None:
            sequences = load_sequences(self.utterances, self.data_dir)
            self._sequences = wide_sequences(sequences.values, sequences.signals, index=self.utterances.index)
        return self._sequences

    def split_indices(self, group: str = "all") -> range:
        """Indices of the splits drawn for a group."""
        return range(len(self.splits(group)))

    def splits(self, group: str) -> list[Split]:
        """Every split the splitter draws for a group (memoised)."""
        if group not in self._splits:
            self._splits[group] = list(self.splitter.split(self.rows(group)))
        return self._splits[group]

    def holdout_table(self, groups=GROUPS) -> pd.DataFrame:
        """Which session each seed held out, per group, with how many sessions could be
        drawn and whether the run had to hold some out twice."""
        eligible = getattr(self.splitter, "eligible_sessions", None)
        return pd.DataFrame([dict(group=g, seed=s.seed, holdout_session=s.info.get("holdout_session"),
                                  eligible=len(eligible(self.rows(g))) if eligible else np.nan,
                                  repeated=bool(s.info.get("holdouts_repeat", False)))
                             for g in groups for s in self.splits(g)])

    def task_data(self, group: str, split: int, task_name: str, columns: list[str]):
        """Return ``(split for the task, X, y)``: X has ``columns`` and the participant."""
        rows = self.rows(group)
        view = self.splits(group)[split].for_task(rows["label"], task(task_name))
        _, y = task(task_name).select(rows)
        wide = [c for c in columns if "@" in c]
        X = rows[[c for c in columns if "@" not in c] + ["participant"] + RULE_COLUMNS]
        if wide:
            signal = {c: c.split("@")[0] for c in wide}
            state = {c: rows[s].to_numpy() for c, s in signal.items() if s in STATE_COLUMNS}  # repeated per step
            sampled = [c for c in wide if c not in state]
            parts = [pd.DataFrame(state, index=rows.index)]
            if sampled:
                parts.insert(0, self.sequence_table().loc[rows["utterance_row"], sampled].set_axis(rows.index))
            X = pd.concat([pd.concat(parts, axis=1)[wide], X], axis=1)
        return view, X, y.reindex(rows.index)

    def scaling(self, group: str, split: int, task_name: str, X: pd.DataFrame) -> dict:
        """The preprocessing's settings for a split and task, as :func:`make_preprocessor`
        takes them: the runner's, the label-free ``context`` rows of the split's training
        set outside the task (with ``participant_stats="split"``) and, for participants
        without training rows, all their rows (``unseen_rows``)."""
        whole, view = self.splits(group)[split], self.splits(group)[split].for_task(self.rows(group)["label"], task(task_name))
        outside = np.setdiff1d(whole.train, view.train)
        trained = set(X["participant"].iloc[whole.train])
        unseen_rows = X[~X["participant"].isin(trained)]
        return dict(unseen=self.unseen, min_std=self.min_std,
                    context=X.iloc[outside] if self.participant_stats == "split" and len(outside) else None,
                    unseen_rows=unseen_rows if len(unseen_rows) else None)

    def inner_folds(self, group: str, split: int, task_name: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """The tuning CV's folds ``(training, validation)``, as positions within the
        task's training rows of a split (see ``inner``)."""
        view, _, y = self.task_data(group, split, task_name, [])
        y_train = y.iloc[view.train].astype(str).to_numpy()
        if self.inner == "stratified":
            folds = StratifiedKFold(self.cv, shuffle=True, random_state=view.seed)
            return list(folds.split(np.zeros(len(y_train)), y_train))
        sessions = self.rows(group)["session"].to_numpy()[view.train]
        folds = StratifiedGroupKFold(self.cv, shuffle=True, random_state=view.seed)
        return list(folds.split(np.zeros(len(y_train)), y_train, groups=sessions))

    def _selection_groups(self, group: str, view: Split):
        """Each training row's session where the inner folds group by session, else None."""
        return self.rows(group)["session"].to_numpy()[view.train] if self.inner == "session" else None

    # -- caching ---------------------------------------------------------------------
    def _cache_path(self, kind: str, key: dict) -> Path:
        """Where a result of ``kind`` is kept: named by the runner's settings and ``key``.
        A cell's results, fitted models and predictions are named by their own model's
        grid too, not by the whole ``grids``: naming one model's grid leaves every other
        model's cells, and the selections (which no grid shapes), where they were."""
        if "model" in key:
            key = key | {"grid": self.grids.get(key["model"])}
            spec = MODELS.get(key["model"])
            if spec is not None and spec.stacked:  # a torch network: which recurrence trained it
                from topicutils.models.nn.fused_recurrent import path as recurrence_path

                key = key | {"recurrence": recurrence_path()}
        if kind == "cell":  # a cached cell of a runner without predictions has none to read
            key = key | {"keep_predictions": self.keep_predictions}
        return cache_dir() / "experiments" / f"{kind}-{_fingerprint(self._key, key)}.json"

    def _cached(self, kind: str, key: dict, compute):
        """The cached value of ``kind`` and ``key`` (JSON), computed once (see :meth:`_once`)."""
        return self._once(self._cache_path(kind, key), lambda path: json.loads(path.read_text()), compute, atomic_json)

    def _once(self, path: Path, read, compute, write):
        """``read(path)`` if the cache holds ``path``, else ``compute()``, written with
        ``write(path, value)``. A process that needs it while another computes it waits for
        it (:func:`topicutils.utils.cache.computing`). Locks nest in one order only, stacked
        cells, a cell, its predictions, a fitted model, a selection, so no two processes
        wait on each other."""
        if not self.use_cache:
            return compute()
        if path.is_file():  # written whole or not at all (atomic writes): no lock needed to read it
            return read(path)
        with computing(path):
            if path.is_file():
                return read(path)
            value = compute()
            write(path, value)
        return value

    def _computing(self, cells: list[Cell]) -> ExitStack:
        """The locks of several cells, taken in one order (see :meth:`_cached`)."""
        stack = ExitStack()
        if self.use_cache:
            for path in sorted(self._cache_path("cell", asdict(c)) for c in cells):
                stack.enter_context(computing(path))
        return stack

    def selection_table(self, group: str, split: int, task_name: str, features: str = "all",
                        n: int | None = None) -> pd.DataFrame:
        """Forward selection (step, feature, CV score) on the training rows of a split and
        task, over the columns of a feature set. One search is kept per split, task and
        feature set (cached), continued when more steps are asked for than it has."""
        n = n or self.n_select
        key = dict(group=group, split=split, task=task_name, features=features)
        path = self._cache_path("selection", key)
        stored = self._selections.get(path)
        if stored is None:
            stored = json.loads(path.read_text()) if self.use_cache and path.is_file() else {"complete": False, "steps": []}
        if len(stored["steps"]) < n and not stored["complete"]:
            with computing(path) if self.use_cache else ExitStack():  # another process may be running it
                stored = self._extend_selection(path, group, split, task_name, features, n)
        self._selections[path] = stored  # memoised here too, also without the disk cache
        return pd.DataFrame(stored["steps"][:n], columns=SELECTION_COLUMNS)

    def _extend_selection(self, path: Path, group: str, split: int, task_name: str, features: str, n: int) -> dict:
        """The stored selection at ``path`` (or a new one), run on to ``n`` steps."""
        stored = json.loads(path.read_text()) if self.use_cache and path.is_file() else \
            self._selections.get(path, {"complete": False, "steps": []})
        if len(stored["steps"]) < n and not stored["complete"]:
            columns = self.columns(features)
            view, X, y = self.task_data(group, split, task_name, columns)
            prepared = make_preprocessor(columns, **self.scaling(group, split, task_name, X)).fit_transform(X.iloc[view.train])
            with timed("forward selection", group=group, task=task_name, steps=n - len(stored["steps"])):
                steps = forward_selection(prepared, y.iloc[view.train].astype(str), n, estimator=self.selector,
                                          cv=self.cv, random_state=view.seed, n_jobs=self.n_jobs,
                                          start=pd.DataFrame(stored["steps"], columns=SELECTION_COLUMNS),
                                          groups=self._selection_groups(group, view))
            stored = {"complete": len(steps) < n, "steps": steps.to_dict("records")}
            if self.use_cache:
                atomic_json(path, stored)
        return stored

    def rankings(self, groups, task_name: str = "three_class", progress: bool = True) -> pd.DataFrame:
        """The first ``n_select`` features of the selection on every split of each group:
        one row per group, seed and step, with the feature and its CV score."""
        pairs = [(g, s) for g in groups for s in self.split_indices(g)]
        return pd.concat([self.selection_table(g, s, task_name).assign(group=g, seed=self.splits(g)[s].seed)
                          for g, s in tqdm(pairs, desc="feature rankings", disable=not progress)],
                         ignore_index=True)[["group", "seed", *SELECTION_COLUMNS]]

    def ranking(self, group: str, split: int, task_name: str, features: str = "all") -> list[str]:
        """The first ``n_select`` features of the selection, in the order they were chosen."""
        return self.selection_table(group, split, task_name, features)["feature"].tolist()

    def columns(self, features: str, inputs: str = "aggregated") -> list[str]:
        """The columns of a named feature set (``all``, ``acoustic``, ``kinect``)."""
        return self._for_inputs(feature_set(features), inputs)

    @staticmethod
    def _for_inputs(aggregated: list[str], inputs: str) -> list[str]:
        """Aggregated columns as a model reads them: as they are, or for sequence models
        the signals they summarise at every step, followed by the aggregated features and
        the set's state (which only the balancing reads: it may balance on either)."""
        if inputs == "aggregated":
            return aggregated
        signals = list(dict.fromkeys(s for s in map(sequence_signal, aggregated) if s is not None))
        state = [c for c in aggregated if c in STATE_COLUMNS]  # the discussion's state: the same at every step
        steps = [sequence_column(s, t) for t in range(len(SEQUENCE_OFFSETS)) for s in signals + state]
        return steps + list(FEATURE_COLUMNS) + state

    def cell_columns(self, cell: Cell, task_name: str, inputs: str = "aggregated") -> list[str]:
        """The columns a cell's model reads for a task. ``top<k>`` is the first k features of
        the forward selection on that split's training rows for that task; for sequence
        models, the sequential signals of those features (the utterance's duration has none)."""
        if cell.features.startswith("top"):
            k = int(cell.features.removeprefix("top"))
            aggregated = self.selection_table(cell.group, cell.split, task_name, "all", n=k)["feature"].tolist()
            return self._for_inputs(aggregated, inputs)
        return self.columns(cell.features, inputs)

    def balance_feature(self, cell: Cell, task_name: str) -> str:
        """The feature the selective oversampling reads: the highest-ranked of the
        forward selection that the cell's feature set contains."""
        allowed = set(self.cell_columns(cell, task_name))
        for feature in self.ranking(cell.group, cell.split, task_name):
            if feature in allowed:
                return feature
        return self.selection_table(cell.group, cell.split, task_name, cell.features, n=1)["feature"].iloc[0]

    def set_counts(self, group: str, split: int, tasks=("three_class", "step1", "step2")) -> pd.DataFrame:
        """Class counts of every set of a split, per task: the training rows before and
        after balancing (as one fit sees them), the test and the holdout rows."""
        rows = []
        columns = self.columns("all")
        for task_name in tasks:
            view, X, y = self.task_data(group, split, task_name, columns)
            train = make_preprocessor(columns, **self.scaling(group, split, task_name, X)).fit_transform(X.iloc[view.train])
            balancer = make_balancer(self.ranking(group, split, task_name)[0], random_state=view.seed)
            _, balanced = balancer.fit_resample(train, y.iloc[view.train].astype(str))
            sets = {"train": y.iloc[view.train].astype(str), "train, balanced": balanced,
                    **{name: y.iloc[p].astype(str) for name, p in view.evaluate.items()}}
            for name, labels in sets.items():
                for label, count in pd.Series(labels).value_counts(sort=False).items():
                    rows.append(dict(task=task_name, set=name, **{"class": label}, count=int(count)))
        return pd.DataFrame(rows)

    # -- fitting ---------------------------------------------------------------------
    def pipeline(self, spec: ModelSpec, columns: list[str], balance_on: str | None, seed: int,
                 scaling: dict | None = None) -> Pipeline:
        """The model's full pipeline: preprocessing (with the settings of :meth:`scaling`;
        default: the runner's alone), balancing on feature ``balance_on`` (none for a
        model that weighs its classes instead), the model."""
        scaling = scaling or dict(unseen=self.unseen, min_std=self.min_std)
        if spec.inputs == "sequence":
            scaling = [("scale", SequenceScaler(len(SEQUENCE_OFFSETS), **scaling))]
        else:
            scaling = preprocessing_steps(columns, **scaling)
        balance = [("balance", make_balancer(balance_on, random_state=seed))] if spec.balance else []
        return Pipeline(scaling + balance + [("model", spec.make(seed))]).set_output(transform="pandas")

    def param_grid(self, spec: ModelSpec) -> dict:
        """The grid searched for a model: the runner's ``grids`` entry, else the model's
        (quick or full), with the pipeline's ``model__`` prefix."""
        if spec.name in self.grids:
            return {f"model__{k}": v for k, v in self.grids[spec.name].items()}
        return spec.param_grid(self.quick)

    def fitted(self, cell: Cell, task_name: str) -> Fitted:
        """The model of a cell fitted for one task (its fold models, chosen setting and CV
        score): fitted once, then read back from the disk cache each time it is asked for,
        so that the process holds it only while its caller does (a study that explains
        every held-out session's model holds one at a time). Without the disk cache it is
        kept in this process, as nothing else would keep it."""
        key = (replace(cell, tasks=(task_name,)), task_name)
        if key in self._fitted:
            return self._fitted[key]
        fitted = self._once(self._fitted_path(cell, task_name), _load_fitted,
                            lambda: self._fit(model(cell.model), cell, task_name), _dump_fitted)
        if not self.use_cache:
            self._fitted[key] = fitted
        return fitted

    def _fitted_path(self, cell: Cell, task_name: str) -> Path:
        """Where the model of a cell fitted for one task is kept."""
        return self._cache_path("fitted", asdict(replace(cell, tasks=(task_name,))) | {"task": task_name}).with_suffix(".joblib")

    def _release(self, cells: list[Cell]) -> None:
        """Let go of the torch networks searched for ``cells``, once their results and
        predictions are cached: each fitted model is kept on disk (:meth:`fitted` reads it
        back), not in this process, so a study's memory does not grow with its splits.
        Without the disk cache they stay, as nothing else would keep them."""
        if not self.use_cache:
            return
        for cell in cells:
            for task_name in cell.tasks:
                searched = self._searched.pop((cell, task_name), None)
                path = self._fitted_path(cell, task_name)
                if searched is not None and not path.is_file():
                    search = searched[0]
                    _dump_fitted(path, Fitted(search.best_estimators_, search.best_params_, float(search.best_score_)))

    def _fit(self, spec: ModelSpec, cell: Cell, task_name: str) -> Fitted:
        """Fit a model for one task (see :meth:`fitted`)."""
        columns = self.cell_columns(cell, task_name, spec.inputs)
        view, X, y = self.task_data(cell.group, cell.split, task_name, columns)
        X_train, y_train = X.iloc[view.train], y.iloc[view.train].astype(str)
        if spec.kind == "rule":
            return Fitted([spec.make(view.seed).fit(X_train, y_train)], {}, np.nan)
        balance_on = self.balance_feature(cell, task_name) if spec.balance else None
        scaling = self.scaling(cell.group, cell.split, task_name, X)
        if spec.kind == "heuristic":
            ranking = self.ranking(cell.group, cell.split, task_name, cell.features)
            fitted = [self.pipeline(spec, columns, balance_on, view.seed, scaling).set_params(model__feature=f)
                      .fit(X_train, y_train) for f in ranking[:3]]
            return Fitted(fitted, {"features": ranking[:3]}, np.nan)
        if spec.stacked:
            key = (cell, task_name)
            if key not in self._searched:
                key = (replace(cell, tasks=(task_name,)), task_name)
                self.search_stacked([key[0]], progress=False)
            search = self._searched[key][0]
            return Fitted(search.best_estimators_, search.best_params_, float(search.best_score_))
        pipe = self.pipeline(spec, columns, balance_on, view.seed, scaling)
        folds = self.inner_folds(cell.group, cell.split, task_name)
        search = FoldGridSearchCV(pipe, self.param_grid(spec), cv=folds, n_jobs=self.n_jobs).fit(X_train, y_train)
        return Fitted(search.best_estimators_, search.best_params_, float(search.best_score_))

    def search_stacked(self, cells: list[Cell], progress: bool = True) -> None:
        """Grid-search the torch networks (LSTM, GRU, MLP) of ``cells`` (every task of each), training all
        their fits together (:func:`topicutils.tuning.search.fit_searches`); :meth:`fitted`
        then reads the results. The fits of all cells with one model and group share stacks
        (whatever their feature sets), so passing the cells of every seed at once is fastest."""
        searches, keys = [], []
        for cell in cells:
            spec = model(cell.model)
            for task_name in (t for t in cell.tasks if t in spec.tasks):
                columns = self.cell_columns(cell, task_name, spec.inputs)
                view, X, _ = self.task_data(cell.group, cell.split, task_name, columns)
                pipe = self.pipeline(spec, columns, self.balance_feature(cell, task_name) if spec.balance else None,
                                     view.seed, self.scaling(cell.group, cell.split, task_name, X))
                folds = self.inner_folds(cell.group, cell.split, task_name)
                searches.append(FoldGridSearchCV(pipe, self.param_grid(spec), cv=folds))
                keys.append((cell, task_name))

        def training_rows():  # built again search by search: every split's rows are not held at once
            for cell, task_name in keys:
                view, X, y = self.task_data(cell.group, cell.split, task_name,
                                            self.cell_columns(cell, task_name, model(cell.model).inputs))
                yield X.iloc[view.train], y.iloc[view.train].astype(str)

        start = time.perf_counter()
        fit_searches(searches, training_rows(), n_jobs=self.n_jobs, progress=progress)
        share = (time.perf_counter() - start) / max(len(keys), 1)  # wall time, shared out evenly
        self._searched.update({key: (search, share) for key, search in zip(keys, searches)})

    def run_cell(self, cell: Cell, unseen: str | None = None) -> pd.DataFrame:
        """Run (or read from the cache) one cell; return its tidy results (``unseen`` as
        :meth:`run` takes it; ``"both"``: every row)."""
        return self._chosen(pd.DataFrame(self._cached("cell", asdict(cell), lambda: self._compute_cell(cell))), unseen)

    def _chosen(self, results: pd.DataFrame, unseen: str | None) -> pd.DataFrame:
        """The rows of a setting of ``unseen`` (default the runner's; ``"both"``: all)."""
        if unseen == "both" or results.empty:
            return results
        if (unseen or self.unseen) not in UNSEEN:
            raise ValueError(f"unseen must be one of {UNSEEN} or 'both', not {unseen!r}")
        return results[results["unseen"].isna() | (results["unseen"] == (unseen or self.unseen))].reset_index(drop=True)

    def _compute_cell(self, cell: Cell) -> list[dict]:
        spec = model(cell.model)
        tasks = [t for t in cell.tasks if t in spec.tasks]
        fitted, records = {}, []
        for task_name in tasks:
            start = time.perf_counter()
            members, params, cv_score = self._fit(spec, cell, task_name)
            seconds = time.perf_counter() - start + self._searched.get((cell, task_name), (None, 0.0))[1]
            fitted[task_name] = members
            records += self._score(cell, task_name, members, dict(best_params=json.dumps(params, default=str),
                                                                  cv_f1=cv_score, fit_seconds=seconds))
        if {"step1", "step2"} <= set(fitted) and spec.kind == "learned":
            chained = [TwoStepDecision(a, b) for a, b in zip(fitted["step1"], fitted["step2"])]
            records += self._score(cell, TWO_STEP, chained, dict(best_params="", cv_f1=np.nan, fit_seconds=0.0))
        if self.keep_predictions:
            self._cached("predictions", asdict(cell), lambda: self._predict(cell, fitted))
        return records

    def predictions(self, cell: Cell) -> dict:
        """A cell's class scores (runner with ``keep_predictions``): per task (and the
        chained two-step decision), its ``classes`` and, per evaluation set and for the
        training rows out of fold (``"oof"``, models tuned by CV only), the rows
        (``utterance_row``) and the scores of :func:`topicutils.protocol.evaluate.ensemble_scores`.
        A training row's out-of-fold scores come from the fold model it validated."""
        if not self.keep_predictions:
            raise ValueError("this runner keeps no predictions: make it with keep_predictions=True")
        return self._cached("predictions", asdict(cell), lambda: self._predict(
            cell, {t: self.fitted(cell, t).members for t in cell.tasks if t in model(cell.model).tasks}))

    def _scored(self, members, X: pd.DataFrame, rows: np.ndarray, positions: np.ndarray, classes) -> dict:
        """The members' scores together on rows ``positions`` of ``X`` (as the runner
        z-scores unseen participants), with those rows' ``utterance_row``."""
        with ExitStack() as stack:
            for member in members:
                stack.enter_context(unseen_as(member, self.unseen))
            scores = ensemble_scores(members, X.iloc[positions], classes)
        return dict(rows=rows[positions].tolist(), scores=scores.round(6).tolist())

    def _predict(self, cell: Cell, fitted: dict) -> dict:
        spec = model(cell.model)
        rows = self.rows(cell.group)["utterance_row"].to_numpy()
        out = {}
        for task_name, members in fitted.items():
            classes = task(task_name).classes
            view, X, _ = self.task_data(cell.group, cell.split, task_name, self.cell_columns(cell, task_name, spec.inputs))
            entry = dict(classes=list(classes),
                         sets={n: self._scored(members, X, rows, p, classes) for n, p in view.evaluate.items()})
            if spec.kind == "learned":
                folds = self.inner_folds(cell.group, cell.split, task_name)
                parts = [self._scored([m], X, rows, view.train[val], classes) for m, (_, val) in zip(members, folds)]
                entry["oof"] = dict(rows=sum((p["rows"] for p in parts), []), scores=sum((p["scores"] for p in parts), []))
            out[task_name] = entry
        if {"step1", "step2"} <= set(out) and spec.kind == "learned":  # on the rows the chained decision is scored on
            columns = list(dict.fromkeys(c for t in ("step1", "step2") for c in self.cell_columns(cell, t, spec.inputs)))
            view, X, _ = self.task_data(cell.group, cell.split, "three_class", columns)
            out[TWO_STEP] = dict(classes=list(task("three_class").classes), sets={
                name: _chain(*(self._scored(fitted[t], X, rows, p, task(t).classes) for t in ("step1", "step2")))
                for name, p in view.evaluate.items()})
        return out

    def _score(self, cell: Cell, task_name: str, members, extra: dict) -> list[dict]:
        scored_task = "three_class" if task_name == TWO_STEP else task_name
        inputs = model(cell.model).inputs
        used = ("step1", "step2") if task_name == TWO_STEP else (task_name,)
        columns = list(dict.fromkeys(c for t in used for c in self.cell_columns(cell, t, inputs)))
        view, X, y = self.task_data(cell.group, cell.split, scored_task, columns)
        trained = set(X["participant"].iloc[self.splits(cell.group)[cell.split].train])
        keys = dict(group=cell.group, model=cell.model, task=task_name, features=cell.features, split=cell.split,
                    seed=view.seed, holdout_session=view.info.get("holdout_session"))
        scored = score_members(members, X, y, view.evaluate, task(scored_task).classes, trained, self.unseen)
        return [keys | row | extra for row in scored]

    def run(self, cells: list[Cell], *, progress: bool = True, unseen: str | None = None) -> pd.DataFrame:
        """Run every cell (cached ones are read back) and return all results in one table:
        on evaluation sets with participants unseen in training, the rows of the runner's
        ``unseen`` setting, or of the one given (``"both"``: every row, column ``unseen``).

        Cells not cached yet are computed in batches (:mod:`topicutils.experiments.backends`): the
        cells of one torch network (LSTM, GRU, MLP) and group together (the
        fits of all their splits trained at once as stacked networks), each other cell on
        its own, after the feature selections they need. With a Dask ``client`` every
        batch goes to the cluster; otherwise the stacked batches run here (their stacks
        spread over ``n_jobs`` processes) and the other cells over ``n_jobs`` local
        processes."""
        unique = list(dict.fromkeys(cells))
        todo = [c for c in unique if not self._done(c)]
        stacked, classic = defaultdict(list), []
        for c in todo:
            if model(c.model).stacked:
                stacked[(c.group, c.model)].append(c)  # every feature set in one stack: they differ in inputs only
            else:
                classic.append([c])
        if progress and unique:
            tqdm.write(f"{len(unique)} cell{'s' * (len(unique) != 1)}: {len(unique) - len(todo)} cached, "
                       f"{len(todo)} to compute")
        finished = {}
        shipped = self
        if self.client is None:
            for batch in tqdm(list(stacked.values()), desc="stacked networks", disable=not progress or not stacked):
                with self._computing(batch):  # cells another process computed meanwhile are read back below
                    batch = [c for c in batch if not self._done(c)]
                    if batch:
                        self.search_stacked(batch, progress=False)
                    finished.update({c: self.run_cell(c, "both") for c in batch})  # cached at once: a stopped run keeps it
                    self._release(batch)
            remote, shipped = classic, self.worker()
            shipped._sequences = None  # classic cells do not read the sequences: do not copy them to every process
        else:
            remote = list(stacked.values()) + classic
        for cell in tqdm([c for batch in remote for c in batch], desc="feature selections", disable=not progress or not remote):
            self._select_for(cell)  # the selections the cells share, once, before the cells spread out
        for batch, tables in zip(remote, map_batches(_run_batch, shipped, remote, n_jobs=self.n_jobs, client=self.client,
                                                     progress=progress, desc="cells")):
            finished.update(zip(batch, tables))
        parts = [finished[c] if c in finished else self.run_cell(c, "both") for c in cells]
        return self._chosen(pd.concat(parts, ignore_index=True), unseen) if parts else pd.DataFrame()

    def _done(self, cell: Cell) -> bool:
        """Whether a cell's results can be read back without computing."""
        fitted = all((cell, t) in self._searched for t in cell.tasks)
        return fitted or (self.use_cache and self._cache_path("cell", asdict(cell)).is_file())

    def _select_for(self, cell: Cell) -> None:
        """Run (or read) the feature selections a cell reads: its balancing feature, its
        ``top<k>`` set, the heuristics' ranking."""
        spec = model(cell.model)
        if spec.kind == "rule":
            return
        for task_name in (t for t in cell.tasks if t in spec.tasks):
            self.cell_columns(cell, task_name)
            if spec.balance:
                self.balance_feature(cell, task_name)
            if spec.kind == "heuristic":
                self.ranking(cell.group, cell.split, task_name, cell.features)

    def worker(self) -> ExperimentRunner:
        """A copy of the runner that computes in its own process only (no parallel jobs, no
        cluster), sharing the data and the cache."""
        copy = object.__new__(ExperimentRunner)
        copy.__dict__.update(self.__getstate__(), n_jobs=1)
        return copy

    def __getstate__(self) -> dict:
        # what a worker needs: not the fitted searches of this process, nor the cluster's client
        return {**self.__dict__, "_searched": {}, "_fitted": {}, "client": None}


def _load_fitted(path: Path) -> Fitted:
    return Fitted(*joblib.load(path))  # written by this code, in this cache only


def _dump_fitted(path: Path, value: Fitted) -> None:
    """Keep a fitted model on disk, without the rows its scalers read at fit (only their
    statistics transform: :func:`topicutils.protocol.preprocessing.without_rows`)."""
    for member in value.members:
        without_rows(member)
    atomic_write(path, lambda partial: joblib.dump(tuple(value), partial))


def _chain(step1: dict, step2: dict) -> dict:
    """The chained decision's three-class scores: P(not) from step 1, and step 1's
    P(change) shared out by step 2's probabilities."""
    first, second = np.asarray(step1["scores"]), np.asarray(step2["scores"])
    scores = np.column_stack([first[:, 0], first[:, 1:2] * second])
    return dict(rows=step1["rows"], scores=scores.round(6).tolist())


def _run_batch(runner: ExperimentRunner, cells: list[Cell]) -> list[pd.DataFrame]:
    """Compute a batch of cells in a worker copy of the runner; return their tables."""
    worker = runner.worker()
    if not model(cells[0].model).stacked:
        return [worker.run_cell(c, "both") for c in cells]
    with worker._computing(cells):
        todo = [c for c in cells if not worker._done(c)]
        if todo:
            worker.search_stacked(todo, progress=False)
        tables = [worker.run_cell(c, "both") for c in cells]
        worker._release(todo)  # the fitted networks to the cache, which the caller shares
        return tables


def grid(groups, models, splits, tasks=("three_class",), features=("all",)) -> list[Cell]:
    """Every combination of groups, models, split indices and feature sets, as cells."""
    return [Cell(g, s, m, tuple(tasks), f) for g in groups for m in models for s in splits for f in features]


#: The inner folds (tuning, forward selection) of the quick variant; the paper's 5 otherwise.
QUICK_FOLDS = 3


def tuning_folds(quick: bool = False) -> int:
    """The inner folds of the tuning and forward selection: the paper's 5, or
    :data:`QUICK_FOLDS` in the quick variant."""
    return QUICK_FOLDS if quick else 5


def paper_runner(variant: str = "paper", *, quick: bool = False, seed: int = 0, n_seeds: int | None = None,
                 n_jobs: int | None = None, data_dir=None, **settings) -> ExperimentRunner:
    """The runner of the paper's protocol on a data variant (``paper`` or ``public``):
    the paper's split over ``n_seeds`` seeds from ``seed`` (0 or None: 5, or 1 when ``quick``),
    its inner CV over 5 folds (:data:`QUICK_FOLDS` when ``quick``), on the Dask cluster of
    ``$TOPICUTILS_SCHEDULER`` if it is set."""
    settings.setdefault("client", client_from_env())
    settings.setdefault("cv", tuning_folds(quick))
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose one of {list(VARIANTS)}")
    splitter = PaperSplit(n_repeats=n_seeds or (1 if quick else 5), random_state=seed)
    return ExperimentRunner(load_utterances(data_dir, **VARIANTS[variant]), splitter, quick=quick, n_jobs=n_jobs,
                            data_dir=data_dir, **settings)
