"""A decision model a robot can run: trained with its preprocessing on chosen sessions,
saved as one file, deciding utterance by utterance as the discussion goes.

The paper z-scores each participant with the statistics of the whole session
(Hadjiantonis et al., 2024, Sec. V-C), which a robot does not have while the group talks.
:class:`Moderator` normalises *online* instead: a participant's mean and variance are
those of their utterances so far, blended with the training population's (as
``prior_weight`` pseudo-utterances), so the first decisions about a new speaker lean on
the population and later ones on the speaker. Everything after the z-score (imputation,
min–max scaling, the model) is the pipeline fitted on the training sessions.

A moderator is saved with :mod:`skops` (no pickle: only the types listed in
:data:`TRUSTED_TYPES` are loaded), with its metadata: features in order, classes,
training sessions, a hash of the training data, package versions and its CV score; its
model and preprocessing can also be exported to ONNX (:meth:`Moderator.to_onnx`).

    moderator = train_moderator(load_utterances(**PAPER_VARIANT), model="RF-cw", task="step1")
    moderator.save("moderator.skops")
    robot = Moderator.load("moderator.skops")
    robot.start(["s01_p1", "s01_p2"])
    robot.decide(utterance)      # a mapping or a row in the dataset's schema
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import sklearn
from imblearn.pipeline import Pipeline as ImbPipeline
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold
from sklearn.pipeline import Pipeline

from topicutils.data.features import feature_set
from topicutils.data.state import DECISION_DELAY, STATE_COLUMNS, StateTracker
from topicutils.models.baselines import SpeechPauseHeuristic
from topicutils.models.registry import model as model_spec
from topicutils.protocol.preprocessing import make_preprocessor, preprocessing_steps
from topicutils.protocol.sampling import make_balancer
from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE
from topicutils.protocol.tasks import task as get_task
from topicutils.tuning.search import FoldGridSearchCV
from topicutils.tuning.selection import forward_selection

#: The default decision model: the best model on unseen sessions (step 1's mean macro F1
#: over held-out sessions) that a moderator trains from the aggregated features, in the
#: committed record of chapter 09's full run (``benchmarks/results/sessionwise-full.json``;
#: a test keeps the two in step): the paper's random forest, with its selective resampling.
DEFAULT_MODEL = "RF"
#: Version of the saved file's layout; a file of another version is refused (2: the
#: discussion's state, its decision delay and the features left unscaled).
FORMAT = 2
#: What an utterance must carry besides its features: who spoke, and what the rule reads.
UTTERANCE_FIELDS = ("participant", "amount_speech", "duration_pause")
#: The only types a moderator file may contain (checked before anything is loaded).
TRUSTED_TYPES = [
    "numpy.dtype", "numpy.ndarray", "builtins.slice",
    "sklearn.pipeline.Pipeline", "sklearn.impute._base.SimpleImputer", "sklearn.preprocessing._data.MinMaxScaler",
    "sklearn.ensemble._forest.RandomForestClassifier", "sklearn.tree._classes.DecisionTreeClassifier",
    "sklearn.tree._tree.Tree", "sklearn.svm._classes.SVC",
    "sklearn.ensemble._hist_gradient_boosting.gradient_boosting.HistGradientBoostingClassifier",
    "sklearn.linear_model._logistic.LogisticRegression",
]


class ModeratorError(ValueError):
    """A moderator file, an utterance or a speaker the moderator cannot take."""


@dataclass(frozen=True)
class Decision:
    """What the moderator says 2 s after an utterance ends."""

    decision: str  # the model's class
    probabilities: dict[str, float]  # per class
    rule: str  # the robot's speech-and-pause rule, beside it
    change: bool  # whether the model says a change of topic is possible (not "not appropriate")

    def as_dict(self) -> dict:
        return asdict(self)


def onnx_session(graph: bytes):
    """An ONNX Runtime session for one decision at a time: on the CPU, on one thread (a
    pool of threads costs more than it saves on one row, and a robot's loop keeps its other
    cores)."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    return onnxruntime.InferenceSession(graph, options, providers=["CPUExecutionProvider"])


def speaker_stats(session: dict | None, speaker: str) -> "OnlineStats":
    """The running statistics of a discussion's speaker; an error if no discussion was
    started or the speaker is not in it."""
    if session is None:
        raise ModeratorError("no discussion started: call start(participants) first")
    if speaker not in session:
        raise ModeratorError(f"unknown speaker {speaker!r}: the discussion was started with {sorted(session)}")
    return session[speaker]


def choose(probabilities: dict[str, float], threshold: float | None) -> str:
    """The decision from the class probabilities: the most probable class, or for a
    binary task with a ``threshold``, *change* where its probability reaches it."""
    if threshold is None or len(probabilities) != 2:
        return max(probabilities, key=probabilities.get)
    change = next(c for c in probabilities if c != NOT_APPROPRIATE)
    return change if probabilities[change] >= threshold else NOT_APPROPRIATE


def rule_decision(rule: SpeechPauseHeuristic, amount_speech: float, duration_pause: float) -> str:
    """The speech-and-pause rule on one utterance: SpeechPauseHeuristic.predict's test
    on scalars (a one-row table would cost more than the model; tests hold them equal)."""
    pause = 0.0 if not math.isfinite(duration_pause) else duration_pause
    change = amount_speech >= rule.speech and pause >= rule.pause
    return APPROPRIATE_OR_NEEDED if change else NOT_APPROPRIATE


class OnlineStats:
    """Running mean and variance of one participant's features, starting from the
    training population's (``prior_weight`` pseudo-utterances of it); NaN values are
    left out of the running sums, feature by feature."""

    def __init__(self, prior_mean: np.ndarray, prior_var: np.ndarray, prior_weight: float):
        self.weight = np.full(len(prior_mean), float(prior_weight))
        self.mean = np.asarray(prior_mean, float).copy()
        self.sum_squares = np.asarray(prior_var, float) * prior_weight  # of deviations, as in Welford's update

    def update(self, x: np.ndarray) -> None:
        """Count one more utterance of the participant."""
        if np.isfinite(x).all():  # every feature seen: Welford's update as it is (the moderator's case)
            self.weight = self.weight + 1
            delta = x - self.mean
            self.mean = self.mean + delta / self.weight
            self.sum_squares = self.sum_squares + delta * (x - self.mean)
            return
        seen = np.isfinite(x)
        weight = self.weight + seen
        delta = np.where(seen, x - self.mean, 0.0)
        mean = self.mean + delta / weight
        self.sum_squares = self.sum_squares + np.where(seen, delta * (x - mean), 0.0)
        self.mean, self.weight = mean, weight

    def update_many(self, xs: np.ndarray) -> None:
        """Count several utterances (or samples) of the participant at once, rows of
        ``xs``: the same statistics as :meth:`update` on each row in turn, to rounding
        (Chan et al.'s pooled update where every value is finite)."""
        xs = np.asarray(xs, dtype=float)
        if not np.isfinite(xs).all():
            for x in xs:
                self.update(x)
            return
        n, mean = len(xs), xs.mean(axis=0)
        weight = self.weight + n
        delta = mean - self.mean
        self.sum_squares = self.sum_squares + ((xs - mean) ** 2).sum(axis=0) + delta ** 2 * self.weight * n / weight
        self.mean, self.weight = self.mean + delta * n / weight, weight

    def zscore(self, x: np.ndarray) -> np.ndarray:
        """``x`` standardised with the statistics so far (a zero spread counts as 1)."""
        std = np.sqrt(self.sum_squares / self.weight)
        return (x - self.mean) / np.where(std > 0, std, 1.0)


class FixedStats(OnlineStats):
    """A participant's mean and spread from all their utterances, fixed (the offline
    normalisation of the paper); :meth:`update` changes nothing."""

    def __init__(self, values: np.ndarray):
        self.weight = np.full(values.shape[1], float(len(values)))
        self.mean = np.nanmean(values, axis=0)
        self.sum_squares = np.nanvar(values, axis=0) * len(values)

    def update(self, x: np.ndarray) -> None:
        pass

    def update_many(self, xs: np.ndarray) -> None:
        pass


@dataclass
class Moderator:
    """A trained decision model with online per-participant normalisation.

    ``inference`` is the fitted pipeline after the z-score (imputation, min–max, model);
    ``prior_mean``/``prior_var`` the training participants' mean statistics per feature;
    ``constant`` the features the training set had no spread in (set to 0, as in training);
    ``unscaled`` those passed on as they are (the discussion's state). A moderator that reads
    the state (``delay`` set) keeps it itself (:class:`~topicutils.data.state.StateTracker`):
    it is told of its own topic changes and follow-up questions (:meth:`new_topic`,
    :meth:`follow_up`), and each utterance brings its times and the silence so far.
    """

    features: list[str]
    classes: list[str]
    task: str
    inference: Pipeline
    prior_mean: np.ndarray
    prior_var: np.ndarray
    constant: np.ndarray
    prior_weight: float = 5.0
    threshold: float | None = None  # on P(change) for a binary task; None: the most probable class
    metadata: dict = field(default_factory=dict)
    unscaled: np.ndarray | None = None  # per feature: passed on as it is (the discussion's state)
    delay: float | None = None  # the decision delay of the state's features; None: no state is read

    def __post_init__(self):
        self._session: dict[str, OnlineStats] | None = None
        self._tracker: StateTracker | None = None
        self.unscaled = np.zeros(len(self.features), bool) if self.unscaled is None else np.asarray(self.unscaled, bool)
        state = np.isin(self.features, STATE_COLUMNS)
        if state.any() and self.delay is None:
            raise ModeratorError("a moderator that reads the discussion's state needs its decision delay")
        self._state_at, self._inputs_at = np.flatnonzero(state), np.flatnonzero(~state)
        self._inputs = [self.features[i] for i in self._inputs_at]  # what an utterance brings itself
        self._values_of = operator.itemgetter(*self._inputs) if self._inputs else (lambda utterance: ())
        self._rule = SpeechPauseHeuristic().fit(None)
        self._onnx = None  # an ONNX Runtime session, once use_onnx() is called

    def use_onnx(self) -> "Moderator":
        """Decide with ONNX Runtime on the exported graph (:meth:`to_onnx`) instead of
        scikit-learn: the same probabilities to float precision, in a fraction of the time."""
        self._onnx = onnx_session(self._onnx_graph().SerializeToString())
        return self

    @property
    def backend(self) -> str:
        """``"onnx"`` after :meth:`use_onnx`, else ``"sklearn"``."""
        return "sklearn" if self._onnx is None else "onnx"

    # -- a discussion ----------------------------------------------------------------
    def start(self, participants, whole_session: pd.DataFrame | None = None) -> "Moderator":
        """Begin a discussion among ``participants`` (their ids): everybody's statistics
        start from the training population's and follow their utterances. Given
        ``whole_session`` (its rows, with ``participant`` and the features), each
        participant is z-scored with the statistics of all their utterances in it instead,
        as the paper does offline: a robot cannot, but it measures what going online costs."""
        participants = [str(p) for p in participants]
        if not participants:
            raise ModeratorError("start() needs the ids of the participants of the discussion")
        self._session = {p: OnlineStats(self.prior_mean, self.prior_var, self.prior_weight) for p in participants}
        self._tracker = StateTracker(len(participants), self.delay) if self.delay is not None else None
        if whole_session is not None:
            for participant, rows in whole_session.groupby(whole_session["participant"].astype(str)):
                if participant in self._session:
                    self._session[participant] = FixedStats(rows[self.features].to_numpy(float))
        return self

    @property
    def reads_state(self) -> bool:
        """Whether the model reads the discussion's state."""
        return self.delay is not None

    def new_topic(self) -> None:
        """The robot has just changed the topic (the state's counts start again)."""
        if self._session is None:
            raise ModeratorError("no discussion started: call start(participants) first")
        if self._tracker is not None:
            self._tracker.new_topic()

    def follow_up(self) -> None:
        """The robot has just asked a follow-up question on the current topic."""
        if self._session is None:
            raise ModeratorError("no discussion started: call start(participants) first")
        if self._tracker is not None:
            self._tracker.follow_up()

    def decide(self, utterance) -> Decision:
        """Decide after one utterance (a mapping or a row in the dataset's schema: its
        features, the speaker's ``participant`` id, ``amount_speech`` and ``duration_pause``,
        the silence so far; with the state, also ``start_0`` and ``end_0``, its times in
        seconds from the discussion's beginning)."""
        inputs, speaker, rule_inputs = self._read(utterance)
        stats = speaker_stats(self._session, speaker)
        values = self._with_state(inputs, utterance)
        stats.update(values)
        z = np.where(self.constant, 0.0, stats.zscore(values))
        z[self.unscaled] = values[self.unscaled]
        if self._onnx is None:
            probabilities = self.inference.predict_proba(pd.DataFrame([z], columns=self.features))[0]
        else:
            probabilities = self._onnx.run(["probabilities"], {"X": z[None].astype(np.float32)})[0][0]
        by_class = dict(zip(self.classes, map(float, probabilities)))
        decision = choose(by_class, self.threshold)
        return Decision(decision, by_class, self._rule_decision(**rule_inputs), decision != NOT_APPROPRIATE)

    def _rule_decision(self, amount_speech: float, duration_pause: float) -> str:
        return rule_decision(self._rule, amount_speech, duration_pause)

    def _with_state(self, inputs: np.ndarray, utterance) -> np.ndarray:
        """Every feature in order: the utterance's own, and the state the tracker keeps."""
        if self._tracker is None:
            return inputs
        try:
            state = self._tracker.observe(utterance)
        except ValueError as error:
            raise ModeratorError(str(error)) from None
        values = np.empty(len(self.features))
        values[self._inputs_at] = inputs
        values[self._state_at] = [state[self.features[i]] for i in self._state_at]
        return values

    def _named_problem(self, utterance: Mapping) -> np.ndarray:
        """Raise the error that names what is wrong with an utterance's fields (missing, or
        not a number); return its feature values if nothing is."""
        missing = [f for f in list(UTTERANCE_FIELDS) + self._inputs if f not in utterance]
        if missing:
            raise ModeratorError(f"the utterance lacks {len(missing)} field(s): {missing[:5]}"
                                 f"{' …' if len(missing) > 5 else ''}")
        values = np.empty(len(self._inputs))
        for i, name in enumerate(self._inputs):
            try:
                values[i] = float(utterance[name])
            except (TypeError, ValueError):
                raise ModeratorError(f"feature {name!r} is {utterance[name]!r}, not a number") from None
        return values

    def _read(self, utterance) -> tuple[np.ndarray, str, dict]:
        """The features (in order), the speaker and the rule's inputs of one utterance,
        checked: every field present, every feature a finite number."""
        if isinstance(utterance, pd.Series):
            utterance = utterance.to_dict()
        if not isinstance(utterance, Mapping):
            raise ModeratorError(f"an utterance is a mapping of field to value, not {type(utterance).__name__}")
        try:  # the common case in one pass; any problem is named below
            values = np.array(self._values_of(utterance), dtype=float).reshape(-1)
        except (KeyError, TypeError, ValueError):
            values = self._named_problem(utterance)
        if not all(field in utterance for field in UTTERANCE_FIELDS):
            self._named_problem(utterance)
        if not np.isfinite(values).all():
            values = self._named_problem(utterance)  # a None or a string is named as such, not as NaN
            bad = [name for name, v in zip(self._inputs, values) if not math.isfinite(v)]
            raise ModeratorError(f"feature(s) {bad[:5]} are not finite numbers (NaN or inf): the moderator does not "
                                 "guess a missing feature")
        speech = utterance["amount_speech"]
        pause = utterance["duration_pause"]
        try:
            rule_inputs = {"amount_speech": float(speech), "duration_pause": np.nan if pause is None else float(pause)}
        except (TypeError, ValueError):
            raise ModeratorError(f"amount_speech and duration_pause must be numbers (seconds), not "
                                 f"{speech!r} and {pause!r}") from None
        return values, str(utterance["participant"]), rule_inputs

    # -- the file ----------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the moderator to one skops file."""
        import skops.io as sio

        path = Path(path)
        state = {"format": FORMAT, "features": list(self.features), "classes": list(self.classes), "task": self.task,
                 "inference": self.inference, "prior_mean": self.prior_mean, "prior_var": self.prior_var,
                 "constant": self.constant.astype(bool), "prior_weight": float(self.prior_weight),
                 "threshold": self.threshold, "metadata": self.metadata, "unscaled": self.unscaled.astype(bool),
                 "delay": self.delay}
        sio.dump(state, path)
        return path

    def _onnx_graph(self):
        from skl2onnx import to_onnx

        model = self.inference.named_steps["model"]
        return to_onnx(self.inference, np.zeros((1, len(self.features)), dtype=np.float32),
                       options={id(model): {"zipmap": False}}, target_opset=17)

    def to_onnx(self, path) -> Path:
        """Write the pipeline after the z-score (imputation, min–max, model) as an ONNX
        graph (skl2onnx): input ``X``, float32 z-scores (rows × features, in
        :attr:`features` order; the :attr:`unscaled` ones, the discussion's state, as they
        are); outputs ``label`` and ``probabilities`` (in :attr:`classes` order). The online
        z-score, a few lines of arithmetic, stays with the caller (:class:`OnlineStats`), as
        does the state (:class:`~topicutils.data.state.StateTracker`)."""
        path = Path(path)
        path.write_bytes(self._onnx_graph().SerializeToString())
        return path

    @classmethod
    def load(cls, path) -> "Moderator":
        """Read a moderator file: its types are checked against :data:`TRUSTED_TYPES` before
        anything is loaded, then its layout version and scikit-learn version."""
        import skops.io as sio

        path = Path(path)
        if not path.is_file():
            raise ModeratorError(f"{path}: no such moderator file; make one with `python -m topicutils train`")
        try:
            untrusted = set(sio.get_untrusted_types(file=path)) - set(TRUSTED_TYPES)
        except Exception as error:  # a truncated or altered zip, or not a skops file at all
            raise ModeratorError(f"{path}: not a readable moderator file ({error})") from None
        if untrusted:
            raise ModeratorError(f"{path}: holds types a moderator never has, refused unread: {sorted(untrusted)}")
        try:
            state = sio.load(path, trusted=TRUSTED_TYPES)
        except Exception as error:
            raise ModeratorError(f"{path}: not a readable moderator file ({error})") from None
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise ModeratorError(f"{path}: a moderator file of layout {state.get('format') if isinstance(state, dict) else '?'}"
                                 f", this code reads layout {FORMAT}; train it again with this version")
        trained_with = state["metadata"].get("versions", {}).get("scikit-learn")
        if trained_with and trained_with.split(".")[:2] != sklearn.__version__.split(".")[:2]:
            raise ModeratorError(f"{path}: trained with scikit-learn {trained_with}, this is {sklearn.__version__}; "
                                 "train it again here, or install that version")
        return cls(state["features"], state["classes"], state["task"], state["inference"], state["prior_mean"],
                   state["prior_var"], state["constant"], state["prior_weight"], state["threshold"], state["metadata"],
                   state["unscaled"], state["delay"])


def _data_hash(rows: pd.DataFrame) -> str:
    return format(int(pd.util.hash_pandas_object(rows.astype({"label": str}), index=False).sum()) % 2**64, "016x")


def train_moderator(utterances: pd.DataFrame, *, model: str = DEFAULT_MODEL, task: str = "step1", features: str = "all",
                    sessions=None, quick: bool = False, balance_on: str | None = None, prior_weight: float = 5.0,
                    threshold: float | None = None, cost_untimely: float | None = None, inner: str = "session",
                    random_state: int = 0, n_jobs: int | None = None, delay: float = DECISION_DELAY) -> Moderator:
    """Train a moderator on ``sessions`` (default: all) of ``utterances``: the paper's
    preprocessing and balancing (none for a model that weighs its classes), the model's
    grid searched by 5-fold CV on macro F1 (the quick grid if ``quick``), then refitted on
    every training row. The CV's folds are grouped by session (``inner="session"``, as a
    moderator is for new groups) or stratified over utterances (``"stratified"``, the
    paper's). ``balance_on`` is the feature the balancing reads (default: the first of a
    forward selection on the same folds). Step 1 says *change* at ``threshold`` on
    P(change), or, given ``cost_untimely`` (an untimely change's cost in missed changes),
    at the threshold of least cost on the CV's out-of-fold scores
    (:func:`topicutils.studies.operating.cost_threshold`); else at the most probable class.
    A feature set with the discussion's state (``all+state``) needs utterances that carry it
    at the decision ``delay`` (:func:`topicutils.data.state.load_with_state`)."""
    spec = model_spec(model)
    if spec.kind != "learned" or spec.inputs != "aggregated" or spec.stacked:
        raise ModeratorError(f"a moderator is trained from a scikit-learn model on the aggregated features; "
                             f"{model!r} is not one (choose DT, RF, SVM, HGB, LR or RF-cw)")
    if inner not in ("session", "stratified"):
        raise ModeratorError(f"inner must be 'session' or 'stratified', not {inner!r}")
    if cost_untimely is not None and (threshold is not None or task != "step1"):
        raise ModeratorError("cost_untimely chooses step 1's threshold: give it for task step1, without threshold")
    chosen = utterances if sessions is None else utterances[utterances["session"].isin(list(sessions))]
    if chosen.empty:
        raise ModeratorError(f"none of the sessions {sessions} is in the data")
    rows, y = get_task(task).select(chosen)
    rows, y = rows.reset_index(drop=True), pd.Series(np.asarray(y, dtype=str))
    columns = feature_set(features)
    state = [c for c in columns if c in STATE_COLUMNS]
    absent = [c for c in state if c not in rows]
    if absent:
        raise ModeratorError(f"feature set {features!r} reads the discussion's state, which the utterances lack "
                             f"({absent[:3]}…): load them with topicutils.data.state.load_with_state(delay={delay})")
    if "state_silence" in state and (rows["state_silence"] > delay + 1e-9).any():
        raise ModeratorError(f"the utterances' silence runs past the decision delay of {delay} s: their state was "
                             "computed at another delay; load them again at this one")
    X = rows[columns + ["participant"]]
    groups = rows["session"].to_numpy() if inner == "session" else None
    if balance_on is None and spec.balance:
        prepared = make_preprocessor(columns).fit_transform(X)
        balance_on = forward_selection(prepared, y, 1, cv=5, random_state=random_state, n_jobs=n_jobs,
                                       groups=groups)["feature"].iloc[0]
    balance = [("balance", make_balancer(balance_on, random_state=random_state))] if spec.balance else []
    pipe = ImbPipeline(preprocessing_steps(columns) + balance + [("model", spec.make(random_state))]
                       ).set_output(transform="pandas")
    splitter = (StratifiedGroupKFold if inner == "session" else StratifiedKFold)(5, shuffle=True, random_state=random_state)
    folds = list(splitter.split(X, y, groups))
    search = FoldGridSearchCV(pipe, spec.param_grid(quick), cv=folds, n_jobs=n_jobs).fit(X, y)
    if cost_untimely is not None:
        threshold = _cost_threshold(search, X, y, folds, cost_untimely)
    final = pipe.set_params(**search.best_params_).fit(X, y)
    scaler = final.named_steps["zscore"]
    inference = Pipeline([(name, final.named_steps[name]) for name in ("impute", "minmax", "model")])
    metadata = {"model": model, "features_set": features, "delay": delay if state else None,
                "balance_on": balance_on if spec.balance else None,
                "inner_cv": inner, "cost_untimely": cost_untimely, "threshold": threshold,
                "training_sessions": sorted(map(str, chosen["session"].unique())), "data_hash": _data_hash(chosen),
                "cv_macro_f1": float(search.best_score_), "best_params": {k: str(v) for k, v in search.best_params_.items()},
                "versions": {"scikit-learn": sklearn.__version__, "numpy": np.__version__, "pandas": pd.__version__},
                "random_state": random_state}
    return Moderator(columns, [str(c) for c in final.classes_], task, inference,
                     scaler.participant_mean_.mean().to_numpy(), (scaler.participant_std_ ** 2).mean().to_numpy(),
                     scaler.near_constant_.to_numpy(), prior_weight, threshold, metadata,
                     np.isin(columns, scaler.unscaled or []), delay if state else None)


def _cost_threshold(search: FoldGridSearchCV, X: pd.DataFrame, y: pd.Series, folds, cost_untimely: float) -> float:
    """Step 1's threshold of least cost on the out-of-fold P(change) of the search's best
    fold models (each scores the validation rows it did not see)."""
    from topicutils.studies.operating import cost_threshold

    if not hasattr(search.best_estimators_[0], "predict_proba"):
        raise ModeratorError("cost_untimely needs a model with probabilities; the RBF SVM has none (choose another)")
    score = np.empty(len(y))
    for member, (_, val) in zip(search.best_estimators_, folds):
        proba = member.predict_proba(X.iloc[val])
        score[val] = proba[:, list(member.classes_).index(APPROPRIATE_OR_NEEDED)]
    return cost_threshold(y.to_numpy() == APPROPRIATE_OR_NEEDED, score, cost_untimely)
