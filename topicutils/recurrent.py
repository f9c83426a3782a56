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
model. It is a thin wrapper of our own rather than skorch: what it needs beyond a plain
training loop (reshaping the wide table of ``signal@step`` columns, a stratified
validation split for early stopping, class names in and out) is a few lines here, and
skorch would add a dependency and a second way of configuring the same loop.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.metrics import f1_score
from sklearn.model_selection import train_test_split
from sklearn.utils.validation import check_is_fitted
from torch import nn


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


class VariationalRecurrent(nn.Module):
    """One LSTM or GRU layer unrolled over the steps, with per-sequence dropout masks on
    the inputs and on the recurrent state, and a dense output layer on the last state."""

    def __init__(self, n_inputs: int, hidden: int, n_classes: int, cell: str = "gru",
                 dropout: float = 0.1, recurrent_dropout: float = 0.1):
        super().__init__()
        if cell not in ("lstm", "gru"):
            raise ValueError(f"cell must be 'lstm' or 'gru', not {cell!r}")
        self.cell, self.hidden, self.dropout, self.recurrent_dropout = cell, hidden, dropout, recurrent_dropout
        gates = 4 if cell == "lstm" else 3
        self.input_map = nn.Linear(n_inputs, gates * hidden)
        self.state_map = nn.Linear(hidden, gates * hidden)
        self.output = nn.Linear(hidden, n_classes)

    def _mask(self, like: torch.Tensor, rate: float) -> torch.Tensor:
        if not self.training or rate == 0:
            return torch.ones_like(like)
        return torch.bernoulli(torch.full_like(like, 1 - rate)) / (1 - rate)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return class logits for a batch of sequences (batch, steps, inputs)."""
        batch = x.shape[0]
        h = x.new_zeros(batch, self.hidden)
        c = x.new_zeros(batch, self.hidden)
        input_mask = self._mask(x[:, 0], self.dropout)
        state_mask = self._mask(h, self.recurrent_dropout)
        projected = self.input_map(x * input_mask[:, None, :])  # every step at once: (batch, steps, gates)
        for step in range(x.shape[1]):
            gi = projected[:, step]
            gh = self.state_map(h * state_mask)
            if self.cell == "lstm":
                i, f, g, o = (gi + gh).chunk(4, dim=1)
                c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
                h = torch.sigmoid(o) * torch.tanh(c)
            else:
                ir, iz, in_ = gi.chunk(3, dim=1)
                hr, hz, hn = gh.chunk(3, dim=1)
                r, z = torch.sigmoid(ir + hr), torch.sigmoid(iz + hz)
                h = (1 - z) * torch.tanh(in_ + r * hn) + z * h  # the carried state is not masked
        return self.output(h)


class RecurrentClassifier(ClassifierMixin, BaseEstimator):
    """An LSTM or GRU sequence classifier with early stopping on a validation split.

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
        Stratified share of the training rows held out for early stopping.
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

    def _epoch(self, model, optimiser, loss, X, y, generator) -> float:
        model.train()
        order = torch.randperm(len(X), generator=generator)
        total = 0.0
        for start in range(0, len(X), self.batch_size):
            batch = order[start:start + self.batch_size]
            optimiser.zero_grad()
            value = loss(model(X[batch]), y[batch])
            value.backward()
            optimiser.step()
            total += value.item() * len(batch)
        return total / len(X)

    def fit(self, X, y):
        """Train on sequences ``X`` (wide table or 3-D array) and classes ``y``."""
        torch.set_num_threads(self.threads)
        torch.manual_seed(0 if self.random_state is None else self.random_state)
        generator = torch.Generator().manual_seed(0 if self.random_state is None else self.random_state)
        self.classes_, codes = np.unique(np.asarray(y), return_inverse=True)
        data = to_tensor(X, self.n_steps)
        fit_rows, val_rows = train_test_split(np.arange(len(codes)), test_size=self.validation_fraction,
                                              stratify=codes, random_state=self.random_state)
        targets = torch.as_tensor(codes, dtype=torch.long)
        model = VariationalRecurrent(data.shape[2], self.hidden_size, len(self.classes_), self.cell,
                                     self.dropout, self.recurrent_dropout)
        optimiser = torch.optim.Adam(model.parameters(), lr=self.learning_rate)
        loss = nn.CrossEntropyLoss()
        best, best_state, waited, self.history_ = np.inf, None, 0, []
        for epoch in range(self.max_epochs):
            train_loss = self._epoch(model, optimiser, loss, data[fit_rows], targets[fit_rows], generator)
            model.eval()
            with torch.no_grad():
                logits = model(data[val_rows])
                val_loss = float(loss(logits, targets[val_rows]))
            val_f1 = f1_score(codes[val_rows], logits.argmax(1).numpy(), average="macro")
            self.history_.append(dict(epoch=epoch + 1, train_loss=train_loss, val_loss=val_loss, val_f1=val_f1))
            if val_loss < best - 1e-6:
                best, waited = val_loss, 0
                best_state = {k: v.clone() for k, v in model.state_dict().items()}
            else:
                waited += 1
                if waited >= self.patience:
                    break
        model.load_state_dict(best_state)
        self.module_ = model.eval()
        self.n_epochs_ = len(self.history_)
        return self

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities (softmax of the output layer), in the order of ``classes_``."""
        check_is_fitted(self)
        with torch.no_grad():
            return torch.softmax(self.module_(to_tensor(X, self.n_steps)), dim=1).numpy()

    def predict(self, X) -> np.ndarray:
        return self.classes_[self.predict_proba(X).argmax(axis=1)]


class SequenceScaler(BaseEstimator):
    """The paper's preprocessing for sequences: per-participant z-score, imputation and
    min–max to [−1, 1] of each signal, with statistics pooled over the time steps (so the
    shape of a signal over the 4 s survives), fitted on training rows only.

    Works on a wide table of ``signal@step`` columns plus ``group``; other columns (e.g.
    an aggregated feature the balancing needs) are passed through unchanged.
    """

    def __init__(self, n_steps: int = 17, group: str = "participant", unseen: str = "global",
                 min_std: float | None = 1e-6):
        self.n_steps = n_steps
        self.group = group
        self.unseen = unseen
        self.min_std = min_std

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
        self.preprocessor_ = make_preprocessor(self.signals_, unseen=self.unseen, min_std=self.min_std)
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
