"""The paper's classification tasks and groups of sessions.

A task maps the three annotated classes to the classes a model predicts: the three-class
task keeps them; the two-step binary classification splits it into *step 1*, ``not
appropriate`` vs ``appropriate/needed``, and *step 2*, ``appropriate`` vs ``needed`` on
the rows of those two classes only (Hadjiantonis et al., 2024, Sec. V-A, Q2).
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from topicutils.data.features import LABELS

NOT_APPROPRIATE, APPROPRIATE, NEEDED = LABELS
APPROPRIATE_OR_NEEDED = "appropriate/needed"


@dataclass(frozen=True)
class Task:
    """A classification task: which annotated rows it uses and what it calls their class."""

    name: str
    classes: tuple[str, ...]  # the task's classes, in order
    mapping: dict[str, str]  # annotated label -> task class; labels absent here are not used

    def select(self, utterances: pd.DataFrame) -> tuple[pd.DataFrame, pd.Series]:
        """Return the task's rows (index kept) and their class as a categorical Series."""
        rows = utterances[utterances["label"].isin(list(self.mapping))]
        target = rows["label"].astype(str).map(self.mapping)
        return rows, pd.Series(pd.Categorical(target, categories=list(self.classes)), index=rows.index, name="y")


TASKS = {
    "three_class": Task("three_class", LABELS, {label: label for label in LABELS}),
    "step1": Task("step1", (NOT_APPROPRIATE, APPROPRIATE_OR_NEEDED),
                  {NOT_APPROPRIATE: NOT_APPROPRIATE, APPROPRIATE: APPROPRIATE_OR_NEEDED, NEEDED: APPROPRIATE_OR_NEEDED}),
    "step2": Task("step2", (APPROPRIATE, NEEDED), {APPROPRIATE: APPROPRIATE, NEEDED: NEEDED}),
}

#: Groups of sessions, by number of participants: the paper's three columns of Table 1.
GROUPS = {"2-person": (2,), "3-person": (3,), "all": (2, 3)}


def task(name: str) -> Task:
    """Return a task by name: ``three_class``, ``step1`` or ``step2``."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose one of {list(TASKS)}")
    return TASKS[name]


def select_group(utterances: pd.DataFrame, group: str) -> pd.DataFrame:
    """Return the utterances of a group of sessions: ``2-person``, ``3-person`` or ``all``."""
    if group not in GROUPS:
        raise ValueError(f"unknown group {group!r}; choose one of {list(GROUPS)}")
    return utterances[utterances["group_size"].isin(GROUPS[group])]
