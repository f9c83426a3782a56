"""A moderator on the 4 Hz sequences: the paper's GRU (or LSTM), as a robot runs it.

The same contract as :class:`topicutils.robot.moderator.Moderator` (``start``, ``decide``, a
file, ONNX), for the recurrent models: an utterance is the 17 samples of each of the 47
sequential signals, from 2 s before its end to 2 s after it (as a sequential file's
entry holds them), with the speaker's ``participant`` id and the rule's
``amount_speech`` and ``duration_pause``. Each speaker's signals are z-scored with running
statistics pooled over the time steps (as :class:`topicutils.protocol.preprocessing.SequenceScaler`
pools them), starting from the training population's; then min–max as in training, and
the network.

The file is a zip of ``moderator.json`` (everything but the weights, in plain JSON) and
``network.pt``, the network's ``state_dict`` read back with ``torch.load(weights_only=True)``,
which loads tensors only, never code. :meth:`SequenceModerator.to_onnx` exports the
min–max and the network as one graph (PyTorch's TorchScript-based exporter: the newer one
needs ``onnxscript``, which the project does not install).
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import sklearn
import torch
from imblearn.pipeline import Pipeline as ImbPipeline
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold
from torch import nn

from topicutils.data.features import SEQUENCE_SIGNALS
from topicutils.data.sequences import sequence_column
from topicutils.models.nn.recurrent import VariationalRecurrent
from topicutils.models.registry import model as model_spec
from topicutils.protocol.preprocessing import SequenceScaler
from topicutils.protocol.sampling import make_balancer
from topicutils.protocol.tasks import NOT_APPROPRIATE
from topicutils.protocol.tasks import task as get_task
from topicutils.robot.moderator import (
    UTTERANCE_FIELDS,
    Decision,
    ModeratorError,
    OnlineStats,
    choose,
    onnx_session,
    rule_decision,
    speaker_stats,
)
from topicutils.tuning.search import FoldGridSearchCV

FORMAT = "topicutils-sequence-moderator/1"
N_STEPS = 17


class SequenceDecision(nn.Module):
    """z-scores (batch, steps, signals) → near-constant signals to 0 → min–max → the
    network → class probabilities: what runs after the online z-score."""

    def __init__(self, network: VariationalRecurrent, scale, offset, constant):
        super().__init__()
        self.network = network
        self.register_buffer("scale", torch.as_tensor(np.asarray(scale), dtype=torch.float32))
        self.register_buffer("offset", torch.as_tensor(np.asarray(offset), dtype=torch.float32))
        self.register_buffer("keep", torch.as_tensor(~np.asarray(constant, dtype=bool), dtype=torch.float32))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.network(z * self.keep * self.scale + self.offset), dim=-1)


@dataclass
class SequenceModerator:
    """A trained sequence model with what it needs to decide online (see the module)."""

    signals: list[str]
    classes: list[str]
    task: str
    decision: SequenceDecision
    prior_mean: np.ndarray
    prior_var: np.ndarray
    prior_weight: float = 5.0  # in utterances (each counts its 17 samples)
    threshold: float | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        from topicutils.models.baselines import SpeechPauseHeuristic

        self._session, self._onnx = None, None
        self._rule = SpeechPauseHeuristic().fit(None)
        self.decision.eval()

    # -- a discussion ----------------------------------------------------------------
    def start(self, participants) -> "SequenceModerator":
        """Begin a discussion among ``participants``: statistics from the population's."""
        participants = [str(p) for p in participants]
        if not participants:
            raise ModeratorError("start() needs the ids of the participants of the discussion")
        weight = self.prior_weight * N_STEPS
        self._session = {p: OnlineStats(self.prior_mean, self.prior_var, weight) for p in participants}
        return self

    #: A sequence moderator reads no discussion's state: the robot's events change nothing.
    reads_state = False

    def new_topic(self) -> None:
        """The robot has changed the topic: nothing this model reads."""

    def follow_up(self) -> None:
        """The robot has asked a follow-up question: nothing this model reads."""

    def decide(self, utterance: Mapping) -> Decision:
        """Decide after one utterance: its 47 signals as 17 samples each, ``participant``,
        ``amount_speech`` and ``duration_pause``."""
        values, speaker, rule_inputs = self._read(utterance)
        stats = speaker_stats(self._session, speaker)
        stats.update_many(values)  # every sample counts, as the statistics are pooled over steps
        z = stats.zscore(values).astype(np.float32)
        if self._onnx is None:
            with torch.inference_mode():
                probabilities = self.decision(torch.from_numpy(z)[None])[0].numpy()
        else:
            probabilities = self._onnx.run(["probabilities"], {"Z": z[None]})[0][0]
        by_class = dict(zip(self.classes, map(float, probabilities)))
        chosen = choose(by_class, self.threshold)
        return Decision(chosen, by_class, rule_decision(self._rule, **rule_inputs), chosen != NOT_APPROPRIATE)

    def _read(self, utterance) -> tuple[np.ndarray, str, dict]:
        if isinstance(utterance, pd.Series):
            utterance = utterance.to_dict()
        if not isinstance(utterance, Mapping):
            raise ModeratorError(f"an utterance is a mapping of field to value, not {type(utterance).__name__}")
        missing = [f for f in list(UTTERANCE_FIELDS) + self.signals if f not in utterance]
        if missing:
            raise ModeratorError(f"the utterance lacks {len(missing)} field(s): {missing[:5]}"
                                 f"{' …' if len(missing) > 5 else ''}")
        values = np.empty((N_STEPS, len(self.signals)))
        for k, name in enumerate(self.signals):
            try:
                samples = np.asarray(utterance[name], dtype=float)
            except (TypeError, ValueError):
                raise ModeratorError(f"signal {name!r} is not a list of numbers") from None
            if samples.shape != (N_STEPS,):
                raise ModeratorError(f"signal {name!r} has {samples.size} samples; every signal needs {N_STEPS} "
                                     "(2 s before to 2 s after the end, at 4 Hz)")
            values[:, k] = samples
        if not np.isfinite(values).all():
            bad = [s for s, column in zip(self.signals, values.T) if not np.isfinite(column).all()]
            raise ModeratorError(f"signal(s) {bad[:5]} have samples that are not finite numbers: the moderator does "
                                 "not guess a missing sample")
        try:
            pause = utterance["duration_pause"]
            rule_inputs = {"amount_speech": float(utterance["amount_speech"]),
                           "duration_pause": np.nan if pause is None else float(pause)}
        except (TypeError, ValueError):
            raise ModeratorError("amount_speech and duration_pause must be numbers (seconds)") from None
        if not math.isfinite(rule_inputs["amount_speech"]):
            raise ModeratorError("amount_speech must be a finite number of seconds")
        return values, str(utterance["participant"]), rule_inputs

    # -- portable forms ----------------------------------------------------------------
    def to_onnx(self, path) -> Path:
        """Write the min–max and the network as an ONNX graph: input ``Z`` (float32
        z-scores, batch × 17 × 47), output ``probabilities`` (in :attr:`classes` order)."""
        import warnings

        path = Path(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript exporter: see the module
            torch.onnx.export(self.decision, (torch.zeros(1, N_STEPS, len(self.signals)),), str(path),
                              input_names=["Z"], output_names=["probabilities"], dynamo=False,
                              dynamic_axes={"Z": {0: "batch"}, "probabilities": {0: "batch"}})
        return path

    def use_onnx(self) -> "SequenceModerator":
        """Decide with ONNX Runtime on the exported graph instead of PyTorch."""
        import tempfile

        with tempfile.TemporaryDirectory() as folder:
            graph = self.to_onnx(Path(folder) / "decision.onnx").read_bytes()
        self._onnx = onnx_session(graph)
        return self

    @property
    def backend(self) -> str:
        """``"onnx"`` after :meth:`use_onnx`, else ``"torch"``."""
        return "torch" if self._onnx is None else "onnx"

    def save(self, path) -> Path:
        """Write the moderator as one zip file (``moderator.json`` and ``network.pt``)."""
        path = Path(path)
        network = self.decision.network
        state = dict(format=FORMAT, signals=self.signals, classes=self.classes, task=self.task,
                     cell=network.cell, hidden=network.hidden, prior_mean=self.prior_mean.tolist(),
                     prior_var=self.prior_var.tolist(), prior_weight=self.prior_weight, threshold=self.threshold,
                     scale=self.decision.scale.tolist(), offset=self.decision.offset.tolist(),
                     constant=(self.decision.keep == 0).tolist(), metadata=self.metadata,
                     versions={"torch": torch.__version__.split("+")[0]})
        weights = io.BytesIO()
        torch.save(network.state_dict(), weights)
        with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("moderator.json", json.dumps(state))
            archive.writestr("network.pt", weights.getvalue())
        return path

    @classmethod
    def load(cls, path) -> "SequenceModerator":
        """Read a file written by :meth:`save`: the JSON part checked first, then the
        weights as tensors only; anything else is refused with a message."""
        path = Path(path)
        if not path.is_file():
            raise ModeratorError(f"{path}: no such moderator file")
        try:
            with zipfile.ZipFile(path) as archive:
                state = json.loads(archive.read("moderator.json"))
                weights = archive.read("network.pt")
        except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, OSError) as error:
            raise ModeratorError(f"{path}: not a readable sequence-moderator file ({error})") from None
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise ModeratorError(f"{path}: a file of layout {state.get('format') if isinstance(state, dict) else '?'}, "
                                 f"not {FORMAT}; train the moderator again")
        try:
            tensors = torch.load(io.BytesIO(weights), weights_only=True)
            network = VariationalRecurrent(len(state["signals"]), state["hidden"], len(state["classes"]), state["cell"])
            network.load_state_dict(tensors)
        except Exception as error:
            raise ModeratorError(f"{path}: its network does not load ({error})") from None
        decision = SequenceDecision(network.eval(), state["scale"], state["offset"], state["constant"])
        return cls(state["signals"], state["classes"], state["task"], decision, np.asarray(state["prior_mean"]),
                   np.asarray(state["prior_var"]), state["prior_weight"], state["threshold"], state["metadata"])


def sequence_utterance(row: pd.Series, wide: pd.Series, signals=SEQUENCE_SIGNALS) -> dict:
    """One utterance as :meth:`SequenceModerator.decide` takes it, from a row of
    :func:`load_utterances` and its row of the wide ``signal@step`` table."""
    return {"participant": row["participant"], "amount_speech": row["amount_speech"],
            "duration_pause": row["duration_pause"],
            **{s: [float(wide[sequence_column(s, t)]) for t in range(N_STEPS)] for s in signals}}


def train_sequence_moderator(utterances: pd.DataFrame, sequences: pd.DataFrame, *, model: str = "GRU",
                             task: str = "step1", sessions=None, quick: bool = False,
                             balance_on: str = "acoustic_energy_max_after", grid: dict | None = None,
                             prior_weight: float = 5.0, threshold: float | None = None, inner: str = "session",
                             random_state: int = 0, n_jobs: int | None = None) -> SequenceModerator:
    """Train a sequence moderator on ``sessions`` (default: all) of ``utterances``, whose
    4 Hz sequences are the wide table ``sequences`` (aligned row for row): the paper's
    sequence preprocessing and balancing (on aggregated feature ``balance_on``), the
    model's grid (or ``grid``) searched by a 5-fold CV grouped by session (``inner``), the
    best setting refitted on every training row (stopping early on a held-out tenth)."""
    spec = model_spec(model)
    if spec.inputs != "sequence":
        raise ModeratorError(f"{model!r} is not a sequence model (choose GRU or LSTM)")
    if len(sequences) != len(utterances):
        raise ModeratorError(f"the sequences have {len(sequences)} rows, the utterances {len(utterances)}: align them")
    chosen = utterances["session"].isin(list(sessions)) if sessions is not None else pd.Series(True, utterances.index)
    rows, y = get_task(task).select(utterances[chosen])
    if rows.empty:
        raise ModeratorError(f"none of the sessions {sessions} is in the data")
    y = pd.Series(np.asarray(y, dtype=str), index=rows.index)
    wide = sequences.set_axis(utterances.index).loc[rows.index]
    X = pd.concat([wide[[sequence_column(s, t) for t in range(N_STEPS) for s in SEQUENCE_SIGNALS]],
                   rows[["participant", balance_on]]], axis=1).reset_index(drop=True)
    y, groups = y.reset_index(drop=True), rows["session"].to_numpy()
    pipe = ImbPipeline([("scale", SequenceScaler(N_STEPS)), ("balance", make_balancer(balance_on, random_state=random_state)),
                        ("model", spec.make(random_state))])
    splitter = (StratifiedGroupKFold if inner == "session" else StratifiedKFold)(5, shuffle=True, random_state=random_state)
    folds = list(splitter.split(X, y, groups if inner == "session" else None))
    search_grid = {f"model__{k}": v for k, v in grid.items()} if grid else spec.param_grid(quick)
    search = FoldGridSearchCV(pipe, search_grid, cv=folds, n_jobs=n_jobs).fit(X, y)
    final = pipe.set_params(**search.best_params_).fit(X, y)
    stages = final.named_steps["scale"].preprocessor_
    zscore, minmax = stages.named_steps["zscore"], stages.named_steps["minmax"]
    network = final.named_steps["model"].module_
    decision = SequenceDecision(network, minmax.scale_, minmax.min_, zscore.near_constant_.to_numpy())
    metadata = {"model": model, "balance_on": balance_on, "inner_cv": inner,
                "training_sessions": sorted(map(str, rows["session"].unique())), "cv_macro_f1": float(search.best_score_),
                "best_params": {k: str(v) for k, v in search.best_params_.items()},
                "versions": {"scikit-learn": sklearn.__version__, "torch": torch.__version__}, "random_state": random_state}
    return SequenceModerator(list(SEQUENCE_SIGNALS), [str(c) for c in final.classes_], task, decision,
                             zscore.participant_mean_.mean().to_numpy(), (zscore.participant_std_ ** 2).mean().to_numpy(),
                             prior_weight, threshold, metadata)


def load_moderator(path):
    """Read either kind of moderator file: a sequence moderator's zip, or a
    :class:`topicutils.robot.moderator.Moderator`'s skops file."""
    from topicutils.robot.moderator import Moderator

    try:
        with zipfile.ZipFile(path) as archive:
            sequence = "moderator.json" in archive.namelist()
    except (zipfile.BadZipFile, OSError):
        sequence = False
    return SequenceModerator.load(path) if sequence else Moderator.load(path)
