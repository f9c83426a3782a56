"""Statistics of a session-wise evaluation: each session held out in turn, scored on its
natural mix of classes, summarised over sessions with bootstrap confidence intervals, and
compared session by session with a baseline.

The unit of a robot's deployment is a group, so the unit here is a session: a mean over
sessions weighs every group alike, the bootstrap resamples sessions (not utterances, which
are not independent within a group), and the paired comparison asks in how many groups a
model does better than the robot's rule.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy.stats import wilcoxon
from sklearn.metrics import average_precision_score, balanced_accuracy_score, f1_score, roc_auc_score

from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE, TASKS

#: Columns that identify one model's scores of one session in :func:`session_scores`.
SESSION_KEYS = ["task", "model", "holdout_session"]
#: A prediction table's column of step 1's score of change, and of its complement.
CHANGE, STAY = f"p[{APPROPRIATE_OR_NEEDED}]", f"p[{NOT_APPROPRIATE}]"


def topic_ends(labels) -> list[tuple[int, int]]:
    """The runs of consecutive *appropriate*/*needed* utterances, as (first, last) positions,
    of a session's labels in time order: the moments a robot should catch."""
    possible = (np.asarray(labels, dtype=str) != NOT_APPROPRIATE).astype(int)
    edges = np.diff(np.concatenate([[0], possible, [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def says_yes_or_no(change_score) -> bool:
    """Whether a model's scores of change take two values at most (a rule that decides
    without a graded score, which has no curve to threshold or calibrate)."""
    return pd.Series(change_score).nunique() <= 2


def row_metrics(y_true, y_pred, classes, change_score=None) -> dict:
    """Macro and per-class F1 and balanced accuracy of one set of decisions; given
    ``change_score`` (step 1's score of *appropriate/needed*), also ROC-AUC and PR-AUC
    (average precision) of detecting a change, NaN where the rows hold one class only."""
    y_true, y_pred = np.asarray(y_true, dtype=object), np.asarray(y_pred, dtype=object)
    per_class = f1_score(y_true, y_pred, labels=list(classes), average=None, zero_division=0)
    present = [c for c in classes if (y_true == c).any()]
    with warnings.catch_warnings():  # a session may lack a class the model predicts: its recall is not counted
        warnings.filterwarnings("ignore", message="y_pred contains classes not in y_true")
        warnings.filterwarnings("ignore", message="A single label was found")
        balanced = float(balanced_accuracy_score(y_true, y_pred)) if present else np.nan
    out = {"f1_macro": float(per_class.mean()), **{f"f1[{c}]": float(f) for c, f in zip(classes, per_class)},
           "balanced_accuracy": balanced,
           "n": int(len(y_true)), "classes_present": len(present)}
    if change_score is not None:
        change = y_true == APPROPRIATE_OR_NEEDED
        both = 0 < change.sum() < len(change)
        out["roc_auc"] = float(roc_auc_score(change, change_score)) if both else np.nan
        out["pr_auc"] = float(average_precision_score(change, change_score)) if both else np.nan
    return out


def heldout_with_training(holdout: pd.DataFrame, oof: pd.DataFrame, task_name: str = "step1"):
    """Yield ``(model, held-out session, its held-out rows, that split's training rows out
    of fold)`` for each model and held-out session of ``holdout`` (prediction tables of
    :func:`topicutils.studies.generalization.prediction_table`, ``oof`` with ``oof=True``) on one
    task; a held-out session without training rows is passed over, and training rows from
    the held-out session itself are an error (what is fitted on them would have seen it)."""
    oof, holdout = oof[oof["task"] == task_name], holdout[holdout["task"] == task_name]
    for (model, session), part in holdout.groupby(["model", "holdout_session"], sort=False):
        train = oof[(oof["model"] == model) & (oof["holdout_session"] == session)]
        if train.empty:
            continue
        if set(str(session).split(",")) & set(train["session"]):
            raise ValueError(f"the out-of-fold rows for {model} include the held-out session {session}")
        yield model, session, part, train


def _scored(table: pd.DataFrame, keys) -> pd.DataFrame:
    from topicutils.experiments.runner import TWO_STEP

    rows = []
    for key, part in table.groupby(keys, sort=False):
        task_name = dict(zip(keys, key))["task"]
        classes = TASKS["three_class" if task_name == TWO_STEP else task_name].classes
        change = part[CHANGE].to_numpy() if task_name == "step1" else None
        rows.append(dict(zip(keys, key)) | row_metrics(part["y"], part["pred"], classes, change))
    return pd.DataFrame(rows)


def session_scores(table: pd.DataFrame) -> pd.DataFrame:
    """Per task, model and held-out session, the metrics of :func:`row_metrics` on the
    session's rows (a :func:`topicutils.studies.generalization.prediction_table`)."""
    return _scored(table, SESSION_KEYS)


def pooled_scores(table: pd.DataFrame) -> pd.DataFrame:
    """Per task and model, the metrics of :func:`row_metrics` on the rows of every
    held-out session at once (a session weighs as much as it has utterances)."""
    return _scored(table, ["task", "model"])


def per_session(results: pd.DataFrame, metric: str = "f1_macro") -> pd.DataFrame:
    """One row per model, task and held-out session: the mean of ``metric`` over the fold
    models (rows of :meth:`ExperimentRunner.run` with a :class:`SessionSplit`)."""
    held = results[results["set"] == "holdout"]
    return (held.groupby(["task", "model", "holdout_session"], sort=False)[metric].mean()
            .rename(metric).reset_index())


def bootstrap_ci(values, n_resamples: int = 2000, level: float = 0.95, random_state: int = 0) -> tuple[float, float]:
    """Percentile interval of the mean of ``values`` (one per session), resampling sessions."""
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        raise ValueError(f"a bootstrap over sessions needs at least two sessions, got {len(values)}")
    rng = np.random.default_rng(random_state)
    means = values[rng.integers(len(values), size=(n_resamples, len(values)))].mean(axis=1)
    tail = (1 - level) / 2 * 100
    return float(np.percentile(means, tail)), float(np.percentile(means, 100 - tail))


def summarise(scores: pd.DataFrame, metric: str = "f1_macro", **bootstrap) -> pd.DataFrame:
    """Per task and model: the mean over sessions, its bootstrap CI and the number of sessions."""
    rows = []
    for (task_name, model), part in scores.groupby(["task", "model"], sort=False):
        low, high = bootstrap_ci(part[metric], **bootstrap)
        rows.append(dict(task=task_name, model=model, mean=float(part[metric].mean()), ci_low=low, ci_high=high,
                         sessions=len(part)))
    return pd.DataFrame(rows)


def paired_comparison(scores: pd.DataFrame, baseline: str, metric: str = "f1_macro") -> pd.DataFrame:
    """Each model against ``baseline`` on the sessions both were scored on, per task: wins,
    ties, losses, the mean difference and the Wilcoxon signed-rank test's p-value."""
    rows = []
    for task_name, part in scores.groupby("task", sort=False):
        wide = part.pivot(index="holdout_session", columns="model", values=metric)
        if baseline not in wide:
            continue
        for model in (m for m in wide.columns if m != baseline):
            pair = wide[[model, baseline]].dropna()
            difference = pair[model] - pair[baseline]
            p = wilcoxon(difference).pvalue if (difference != 0).any() else 1.0
            rows.append(dict(task=task_name, model=model, baseline=baseline, sessions=len(pair),
                             wins=int((difference > 0).sum()), ties=int((difference == 0).sum()),
                             losses=int((difference < 0).sum()), mean_difference=float(difference.mean()),
                             wilcoxon_p=float(p)))
    return pd.DataFrame(rows)


def chance_scores(sessions: pd.Series, labels: pd.Series, classes) -> pd.DataFrame:
    """Expected macro F1 (over the task's ``classes``) per session of the two chance
    baselines, from its labels alone: ``majority`` always says *not appropriate* (its F1
    on that class is 2p / (1 + p), p the class's share; 0 on the others); ``stratified``
    draws each decision from the session's own class mix (each class's F1 is then its
    share, so the macro F1 is 1 / classes when every class occurs)."""
    out = []
    for session, part in pd.Series(np.asarray(labels, dtype=str)).groupby(np.asarray(sessions)):
        shares = part.value_counts(normalize=True)
        p = float(shares.get(NOT_APPROPRIATE, 0.0))
        out.append(dict(holdout_session=session, majority=2 * p / (1 + p) / len(classes),
                        stratified=float(shares.reindex(list(classes), fill_value=0).sum() / len(classes))))
    return pd.DataFrame(out)
