"""Splitting the utterances into training and evaluation sets.

A *splitter* has a method ``split(rows) -> Iterator[Split]``; a :class:`Split` holds row
positions of ``rows`` for training and for each named evaluation set. The experiment
runner takes any splitter: :class:`PaperSplit` is the paper's protocol, and
:class:`SessionSplit` wraps any scikit-learn group splitter (e.g. ``LeaveOneGroupOut``)
over sessions, for evaluation on unseen groups.

The paper's protocol (Hadjiantonis et al., 2024, Sec. V-B), per seed:

1. one whole session, drawn at random, is the **holdout** set, balanced by randomly
   undersampling its larger classes (the seeds of one run hold out distinct sessions, as
   long as there are enough: the paper does not say how it drew them, and independent
   draws would repeat sessions, so that a mean over seeds stands for fewer groups);
2. the **test** set draws, from the other sessions, for each class a number of rows equal
   to 20 % of the size of the smallest class there;
3. the rest is the **training** set (balanced later, inside each fit: :mod:`topicutils.protocol.sampling`).

Splits are drawn on the three annotated classes; :meth:`Split.for_task` derives the rows
of a binary task from them (its evaluation sets balanced again for the task's classes), so
that both steps of the two-step classification share one split and can be chained.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from topicutils.protocol.tasks import Task


def _undersample(positions: np.ndarray, labels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Randomly keep, of each class present, as many rows as the smallest class has."""
    classes, counts = np.unique(labels, return_counts=True)
    keep = [rng.choice(positions[labels == c], counts.min(), replace=False) for c in classes]
    return np.sort(np.concatenate(keep))


@dataclass(frozen=True)
class Split:
    """Row positions for training and for each evaluation set, with how they were drawn."""

    train: np.ndarray
    evaluate: dict[str, np.ndarray]
    seed: int
    info: dict = field(default_factory=dict)
    balanced: bool = True  # evaluation sets have equal class counts (re-balanced per task)

    def for_task(self, labels: pd.Series, task: Task) -> "Split":
        """Return the split restricted to the task's rows, its evaluation sets re-balanced
        to the task's classes if the split's are balanced.

        ``labels`` are the three annotated classes of the rows the split was drawn on."""
        target = labels.astype(str).map(task.mapping).to_numpy()
        used = pd.notna(target)
        rng = np.random.default_rng([self.seed, zlib.crc32(task.name.encode())])  # its own stream per task

        def restrict(positions: np.ndarray, balance: bool) -> np.ndarray:
            positions = positions[used[positions]]
            return _undersample(positions, target[positions], rng) if balance else positions

        evaluate = {name: restrict(p, self.balanced) for name, p in self.evaluate.items()}
        return replace(self, train=restrict(self.train, False), evaluate=evaluate)


class PaperSplit:
    """The paper's split, repeated for ``n_repeats`` seeds starting at ``random_state``.

    Parameters
    ----------
    n_repeats : int
        Number of splits (seeds ``random_state``, ``random_state + 1``, ...).
    random_state : int
        First seed.
    test_fraction : float
        Test rows per class, as a fraction of the smallest class outside the holdout session.
    min_holdout_per_class : int
        Only sessions with at least this many rows of every class may be the holdout
        (several sessions have no *needed* at all; a holdout without a class cannot be
        balanced). The paper does not say how it handled this.
    distinct_holdouts : bool
        The seeds hold out distinct sessions, in an order drawn from ``random_state``
        (repeating only once every eligible session has been held out); False draws each
        seed's holdout independently, as a first version of this code did.
    """

    def __init__(self, n_repeats: int = 5, random_state: int = 0, test_fraction: float = 0.2,
                 min_holdout_per_class: int = 5, distinct_holdouts: bool = True):
        self.n_repeats = n_repeats
        self.random_state = random_state
        self.test_fraction = test_fraction
        self.min_holdout_per_class = min_holdout_per_class
        self.distinct_holdouts = distinct_holdouts

    def eligible_sessions(self, rows: pd.DataFrame) -> list[str]:
        """Sessions that may be drawn as the holdout."""
        counts = rows.groupby("session")["label"].value_counts().unstack(fill_value=0)
        return sorted(counts.index[(counts >= self.min_holdout_per_class).all(axis=1)])

    def _eligible(self, rows: pd.DataFrame) -> list[str]:
        eligible = self.eligible_sessions(rows)
        if not eligible:
            raise ValueError(f"no session has {self.min_holdout_per_class} rows of every class to be the holdout")
        return eligible

    def holdout_sessions(self, rows: pd.DataFrame) -> list[str]:
        """The session each seed of the run holds out, in seed order."""
        eligible = self._eligible(rows)
        if not self.distinct_holdouts:
            return [eligible[np.random.default_rng(seed).integers(len(eligible))] for seed in self.seeds()]
        order = np.random.default_rng(self.random_state).permutation(eligible)
        return [str(order[i % len(order)]) for i in range(self.n_repeats)]

    def seeds(self) -> range:
        """The seeds of the run."""
        return range(self.random_state, self.random_state + self.n_repeats)

    def split_once(self, rows: pd.DataFrame, seed: int, holdout_session: str | None = None) -> Split:
        """Draw one split of ``rows`` (utterances with ``session`` and ``label``), holding
        out ``holdout_session`` (default: one drawn from ``seed``)."""
        rng = np.random.default_rng(seed)
        labels = rows["label"].astype(str).to_numpy()
        sessions = rows["session"].to_numpy()
        eligible = self._eligible(rows)
        if holdout_session is None:
            holdout_session = eligible[rng.integers(len(eligible))]
        elif holdout_session not in eligible:
            raise ValueError(f"session {holdout_session!r} cannot be the holdout: it lacks "
                             f"{self.min_holdout_per_class} rows of some class (eligible: {eligible})")
        in_holdout = sessions == holdout_session
        holdout = _undersample(np.flatnonzero(in_holdout), labels[in_holdout], rng)
        rest = np.flatnonzero(~in_holdout)
        classes, counts = np.unique(labels[rest], return_counts=True)
        n_test = int(round(self.test_fraction * counts.min()))
        test = np.sort(np.concatenate([rng.choice(rest[labels[rest] == c], n_test, replace=False) for c in classes]))
        train = np.setdiff1d(rest, test)
        return Split(train=train, evaluate={"test": test, "holdout": holdout}, seed=seed,
                     info={"holdout_session": holdout_session, "test_per_class": n_test})

    def split(self, rows: pd.DataFrame) -> Iterator[Split]:
        """Yield one split per seed; ``info["holdouts_repeat"]`` says whether the run has
        more seeds than eligible sessions, so that some are held out twice."""
        sessions = self.holdout_sessions(rows)
        repeat = len(set(sessions)) < len(sessions)
        for seed, session in zip(self.seeds(), sessions):
            split = self.split_once(rows, seed, session)
            yield replace(split, info={**split.info, "holdouts_repeat": repeat})


class SessionSplit:
    """Any scikit-learn group splitter over sessions (e.g. ``LeaveOneGroupOut()``): its test
    part becomes the evaluation set ``holdout``, unbalanced, as a robot would meet it."""

    def __init__(self, splitter, random_state: int = 0):
        self.splitter = splitter
        self.random_state = random_state

    def split(self, rows: pd.DataFrame) -> Iterator[Split]:
        groups = rows["session"].to_numpy()
        for i, (train, test) in enumerate(self.splitter.split(rows, groups=groups)):
            yield Split(train=train, evaluate={"holdout": test}, seed=self.random_state + i, balanced=False,
                        info={"holdout_session": ",".join(sorted(set(groups[test])))})
