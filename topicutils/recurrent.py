"""LSTM and GRU classifiers for the 4 Hz sequences, as scikit-learn estimators.

The paper's sequential models (Hadjiantonis et al., 2024, Sec. IV-C) have one recurrent
layer (sigmoid recurrent activation, tanh hidden activation) whose last hidden state feeds
a dense softmax layer, trained with cross-entropy and Adam, with a dropout of 0.1 on the
inputs and on the recurrent connections. That is Keras' ``dropout`` and
``recurrent_dropout``: one mask per sequence, the same at every step (variational
dropout, Gal & Ghahramani 2016), on the inputs and on the previous hidden state where it
enters the gates. PyTorch's fused ``nn.LSTM``/``nn.GRU`` have no recurrent dropout, so
:class:`VariationalRecurrent` unrolls the 17 steps itself.

:class:`RecurrentClassifier` wraps it with ``fit``/``predict``/``predict_proba`` and
``random_state``, so the grid search, the runner and pipelines drive it like any other
model. Such small networks spend most of their time on a CPU in per-batch overhead, so
training is done by :func:`topicutils.stacked.fit_together`, which fits many classifiers
at once as one :class:`RecurrentStack`: a member learns as it would alone, in a fraction
of the time (``benchmarks/`` has the numbers). That, more than anything, is why this is a wrapper of
our own rather than skorch, which trains one network per ``fit``; the rest it would give
(reshaping the wide ``signal@step`` table, a validation split, class names in and out)
is a few lines here.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch
from sklearn.base import BaseEstimator, ClassifierMixin, TransformerMixin
from sklearn.utils.validation import check_is_fitted
from torch import nn

from topicutils.stacked import dropout_mask, fit_alone


def sequence_column(signal: str, step: int) -> str:
    """Name of the wide-table column holding ``signal`` at time step ``step``."""
    return f"{signal}@{step:02d}"


def to_tensor(X, n_steps: int) -> torch.Tensor:
    """Turn a wide table of ``signal@step`` columns (or a 3-D array) into a float tensor
    shaped (utterances, steps, signals)."""
    if isinstance(X, pd.DataFrame):
        columns = [c for c in X.columns if "@" in c]
        signals = list(dict.fromkeys(c.split("@")[0] for c in columns))
        ordered = [sequence_column(s, t) for t in range(n_steps) for s in signals]
        values = X[ordered].to_numpy(dtype=np.float32).reshape(len(X), n_steps, len(signals))
    else:
        values = np.asarray(X, dtype=np.float32)
    if values.ndim != 3 or values.shape[1] != n_steps:
        raise ValueError(f"expected sequences of {n_steps} steps, got an array of shape {values.shape}")
    return torch.from_numpy(np.require(values, dtype=np.float32, requirements=["C", "W"]))  # pandas may hand out read-only views


#: Gate blocks of each cell kind, in the order their weights are laid out.
GATES = {"lstm": 4, "gru": 3}


def _uniform(shape, bound: float, generator) -> torch.Tensor:
    return torch.empty(shape).uniform_(-bound, bound, generator=generator)


class RecurrentStack(nn.Module):
    """Several one-layer LSTMs or GRUs, each with a dense output layer on its last state,
    stacked on a leading *model* axis so that one call runs them all.

    The members may differ in hidden size: their weights are padded to the largest and
    the padded units are masked to zero in every call, so they stay zero and get no
    gradient. Each member is initialised as :class:`torch.nn.Linear` would be (uniform in
    ±1/√fan-in), from its own generator, so a member does not depend on its neighbours.
    """

    def __init__(self, n_inputs: int, hidden_sizes, n_classes: int, cell: str = "gru", generators=None):
        super().__init__()
        if cell not in GATES:
            raise ValueError(f"cell must be 'lstm' or 'gru', not {cell!r}")
        self.cell, self.hidden_sizes, self.n_inputs, self.n_classes = cell, [int(h) for h in hidden_sizes], n_inputs, n_classes
        m, width, gates = len(self.hidden_sizes), max(self.hidden_sizes), GATES[cell]
        self.register_buffer("units", (torch.arange(width)[None] < torch.tensor(self.hidden_sizes)[:, None]).float())
        self.w_input = nn.Parameter(torch.zeros(m, n_inputs, gates, width))
        self.b_input = nn.Parameter(torch.zeros(m, gates, width))
        self.w_state = nn.Parameter(torch.zeros(m, width, gates, width))
        self.b_state = nn.Parameter(torch.zeros(m, gates, width))
        self.w_output = nn.Parameter(torch.zeros(m, width, n_classes))
        self.b_output = nn.Parameter(torch.zeros(m, n_classes))
        generators = generators or [None] * m
        with torch.no_grad():
            for k, (h, generator) in enumerate(zip(self.hidden_sizes, generators)):
                self.w_input[k, :, :, :h] = _uniform((n_inputs, gates, h), n_inputs ** -0.5, generator)
                self.b_input[k, :, :h] = _uniform((gates, h), n_inputs ** -0.5, generator)
                self.w_state[k, :h, :, :h] = _uniform((h, gates, h), h ** -0.5, generator)
                self.b_state[k, :, :h] = _uniform((gates, h), h ** -0.5, generator)
                self.w_output[k, :h] = _uniform((h, n_classes), h ** -0.5, generator)
                self.b_output[k] = _uniform((n_classes,), h ** -0.5, generator)

    @property
    def width(self) -> int:
        """Hidden size of the padded state (the largest member's)."""
        return self.units.shape[1]

    def forward(self, x: torch.Tensor, input_mask=None, state_mask=None, members=None) -> torch.Tensor:
        """Logits (models, batch, classes) of sequences ``x`` (models, batch, steps, inputs).

        ``input_mask`` (models, batch, inputs) multiplies the inputs and ``state_mask``
        (models, batch, width) the previous state where it enters the gates, the same at
        every step. ``members`` (indices) runs only those members, on the leading axis of ``x``.
        """
        pick = slice(None) if members is None else members
        units = self.units[pick]
        gate_units = units[:, None, :]  # (models, 1, width): zero for the padded units of every gate
        m, batch, steps, n_inputs = x.shape
        gates, width = GATES[self.cell], self.width
        if input_mask is not None:
            x = x * input_mask[:, :, None, :]
        w_input = (self.w_input[pick] * gate_units[:, None]).reshape(m, n_inputs, gates * width)
        projected = torch.bmm(x.reshape(m, batch * steps, n_inputs), w_input).view(m, batch, steps, gates, width)
        projected = projected + (self.b_input[pick] * gate_units)[:, None, None]  # every step at once
        w_state = (self.w_state[pick] * units[:, :, None, None] * gate_units[:, None]).reshape(m, width, gates * width)
        b_state = (self.b_state[pick] * gate_units)[:, None]
        h = x.new_zeros(m, batch, width)
        c = x.new_zeros(m, batch, width)
        for step in range(steps):
            gi = projected[:, :, step]
            gh = torch.bmm(h if state_mask is None else h * state_mask, w_state).view(m, batch, gates, width) + b_state
            if self.cell == "lstm":
                i, f, g, o = (gi + gh).unbind(2)
                c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
                h = torch.sigmoid(o) * torch.tanh(c)
            else:
                r = torch.sigmoid(gi[:, :, 0] + gh[:, :, 0])
                z = torch.sigmoid(gi[:, :, 1] + gh[:, :, 1])
                h = (1 - z) * torch.tanh(gi[:, :, 2] + r * gh[:, :, 2]) + z * h  # the carried state is not masked
        return torch.bmm(h, self.w_output[pick] * units[:, :, None]) + self.b_output[pick][:, None]

    def member(self, k: int) -> RecurrentStack:
        """A stack of one: a copy of member ``k`` at its own hidden size."""
        h = self.hidden_sizes[k]
        one = RecurrentStack(self.n_inputs, [h], self.n_classes, self.cell)
        with torch.no_grad():
            one.w_input.copy_(self.w_input[k:k + 1, :, :, :h])
            one.b_input.copy_(self.b_input[k:k + 1, :, :h])
            one.w_state.copy_(self.w_state[k:k + 1, :h, :, :h])
            one.b_state.copy_(self.b_state[k:k + 1, :, :h])
            one.w_output.copy_(self.w_output[k:k + 1, :h])
            one.b_output.copy_(self.b_output[k:k + 1])
        return one


class VariationalRecurrent(nn.Module):
    """One LSTM or GRU layer unrolled over the steps, with per-sequence dropout masks on
    the inputs and on the recurrent state (in training mode), and a dense output layer on
    the last state: a :class:`RecurrentStack` of one, called on (batch, steps, inputs)."""

    def __init__(self, n_inputs: int, hidden: int, n_classes: int, cell: str = "gru",
                 dropout: float = 0.1, recurrent_dropout: float = 0.1, stack: RecurrentStack | None = None):
        super().__init__()
        self.stack = stack if stack is not None else RecurrentStack(n_inputs, [hidden], n_classes, cell)
        self.cell, self.hidden, self.dropout, self.recurrent_dropout = cell, hidden, dropout, recurrent_dropout

    def _mask(self, like: torch.Tensor, rate: float) -> torch.Tensor:
        return dropout_mask(like.shape, rate if self.training else 0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return class logits for a batch of sequences (batch, steps, inputs)."""
        input_mask = self._mask(x[:, 0], self.dropout)
        state_mask = self._mask(x.new_empty(x.shape[0], self.hidden), self.recurrent_dropout)
        return self.stack(x[None], input_mask[None], state_mask[None])[0]


class RecurrentClassifier(ClassifierMixin, BaseEstimator):
    """An LSTM or GRU sequence classifier with early stopping on validation rows.

    Parameters
    ----------
    cell : {"lstm", "gru"}
    hidden_size : int
        Dimension of the recurrent state (tuned by the paper over 8, 16, 32).
    batch_size : int
        Mini-batch size (tuned by the paper over 8, 16, 32).
    dropout, recurrent_dropout : float
        Rates of the input and recurrent dropout masks (the paper: 0.1 each).
    learning_rate : float
        Adam's step size.
    max_epochs, patience : int
        Training stops after ``patience`` epochs without a lower validation loss; the
        weights of the best epoch are kept.
    validation_fraction : float
        Stratified share of the training rows held out for early stopping when ``fit``
        is given no validation rows.
    n_steps : int
        Time steps per sequence (17: 2 s before to 2 s after the utterance's end at 4 Hz).
    random_state : int or None
        Seeds the weights, the dropout masks, the batches and the validation split.
    threads : int
        Torch threads of one fit (1 lets the grid search run fits in parallel).
    """

    def __init__(self, cell="gru", hidden_size=16, batch_size=16, dropout=0.1, recurrent_dropout=0.1,
                 learning_rate=1e-3, max_epochs=100, patience=10, validation_fraction=0.1, n_steps=17,
                 random_state=None, threads=1):
        self.cell = cell
        self.hidden_size = hidden_size
        self.batch_size = batch_size
        self.dropout = dropout
        self.recurrent_dropout = recurrent_dropout
        self.learning_rate = learning_rate
        self.max_epochs = max_epochs
        self.patience = patience
        self.validation_fraction = validation_fraction
        self.n_steps = n_steps
        self.random_state = random_state
        self.threads = threads

    def fit(self, X, y, validation_data=None):
        """Train on sequences ``X`` (wide table or 3-D array) and classes ``y``, stopping
        early on ``validation_data`` = (X, y) if given, else on a stratified share of ``X``."""
        return fit_alone(self, X, y, validation_data)

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities (softmax of the output layer), in the order of ``classes_``."""
        check_is_fitted(self)
        with torch.no_grad():
            return torch.softmax(self.module_(to_tensor(X, self.n_steps)), dim=1).numpy()

    def predict(self, X) -> np.ndarray:
        """The most probable class of each row."""
        probabilities = self.predict_proba(X)  # first: it says so if the model is not fitted
        return self.classes_[probabilities.argmax(axis=1)]

    # -- how topicutils.stacked.fit_together trains it ---------------------------------
    #: Settings of the fits trained in one stack: members that share them waste no padding.
    stack_by = ("batch_size", "hidden_size")

    def _stack_key(self):
        """cell and n_steps"""
        return self.cell, self.n_steps

    def _inputs(self, X) -> torch.Tensor:
        return to_tensor(X, self.n_steps)

    def _dropout(self) -> tuple[float, float, int]:
        return self.dropout, self.recurrent_dropout, self.hidden_size

    @staticmethod
    def _new_stack(estimators, n_inputs: int, n_classes: int, generators) -> RecurrentStack:
        return RecurrentStack(n_inputs, [e.hidden_size for e in estimators], n_classes, estimators[0].cell, generators)

    def _keep(self, member: RecurrentStack, n_inputs: int, n_classes: int) -> None:
        self.module_ = VariationalRecurrent(n_inputs, self.hidden_size, n_classes, self.cell, self.dropout,
                                            self.recurrent_dropout, stack=member).eval()


class SequenceScaler(TransformerMixin, BaseEstimator):
    """The paper's preprocessing for sequences: per-participant z-score, imputation and
    min–max to [−1, 1] of each signal, with statistics pooled over the time steps (so the
    shape of a signal over the 4 s survives), fitted on training rows only.

    Works on a wide table of ``signal@step`` columns plus ``group``; other columns (e.g.
    an aggregated feature the balancing needs) are passed through unchanged. ``context``
    and ``unseen_rows`` are wide rows, as :class:`topicutils.preprocessing.ParticipantScaler`
    takes them.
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
        from topicutils.preprocessing import make_preprocessor

        self.signals_ = list(dict.fromkeys(c.split("@")[0] for c in X.columns if "@" in c))
        self.passthrough_ = [c for c in X.columns if "@" not in c and c != self.group]  # e.g. for balancing
        extra = {name: None if rows is None or not len(rows) else self._long(rows)
                 for name, rows in (("context", self.context), ("unseen_rows", self.unseen_rows))}
        self.preprocessor_ = make_preprocessor(self.signals_, unseen=self.unseen, min_std=self.min_std, **extra)
        self.preprocessor_.fit(self._long(X))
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


def wide_sequences(values: np.ndarray, signals, index=None) -> pd.DataFrame:
    """Turn a (utterances, steps, signals) array into the wide table of ``signal@step`` columns."""
    n, steps, _ = values.shape
    columns = [sequence_column(s, t) for t in range(steps) for s in signals]
    return pd.DataFrame(values.reshape(n, -1), columns=columns, index=index)
