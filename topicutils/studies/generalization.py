"""Does it work for a new group? The session-wise study: every session held out in turn.

The paper's test rows come from the sessions it trains on, and its holdout is one session
balanced to its smallest class (Hadjiantonis et al., 2024, Sec. V-B). A robot meets a new
group with its natural mix of classes (about three quarters *not appropriate*). Here each
session is held out once (leave-one-session-out), the models are tuned by a CV whose
folds are grouped by session too (:class:`topicutils.experiments.runner.ExperimentRunner` with
``inner="session"``), and every statistic (scaler, selection, balancing, threshold) comes
from the training sessions; the held-out session is scored on all its rows.

A model's decision on a held-out session is its five fold models together (their mean
probabilities: :func:`topicutils.protocol.evaluate.ensemble_scores`), as a robot would deploy
them. :func:`prediction_table` gathers those scores row by row, :mod:`topicutils.studies.sessionwise`
scores them per session and pooled, and :mod:`topicutils.studies.operating` picks step 1's threshold.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd
from imblearn.pipeline import Pipeline
from scipy.stats import spearmanr
from sklearn.base import clone
from sklearn.model_selection import GroupKFold, LeaveOneGroupOut, StratifiedKFold, cross_val_score

from topicutils.data.dataset import load_utterances
from topicutils.data.state import load_with_state
from topicutils.experiments.runner import TWO_STEP, VARIANTS, Cell, ExperimentRunner, grid, paper_runner, tuning_folds
from topicutils.models.registry import model as model_spec
from topicutils.protocol.splits import SessionSplit
from topicutils.protocol.tasks import task
from topicutils.studies.sessionwise import chance_scores, session_scores

#: Score columns of :func:`prediction_table`: one per class of the three-class task and step 1.
PREFIX = "p["


def session_runner(variant: str = "public", *, quick: bool = False, n_jobs: int | None = None, data_dir=None,
                   splitter=None, delay: float | None = None, **settings) -> ExperimentRunner:
    """The runner of the session-wise study on a data variant (``public``: all 26
    sessions; ``paper``: the paper's 25): leave-one-session-out (or another group
    ``splitter`` of scikit-learn's over sessions), inner CV grouped by session,
    predictions kept, and a selection of one feature per split and task (the balancing
    reads only the first; no feature heuristic is run here), over 5 inner folds
    (:data:`~topicutils.experiments.runner.QUICK_FOLDS` when ``quick``). ``delay``: the
    utterances also carry the discussion's state at that decision delay (feature set ``state``)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose one of {list(VARIANTS)}")
    settings.setdefault("n_select", 1)
    settings.setdefault("cv", tuning_folds(quick))
    utterances = (load_utterances(data_dir, **VARIANTS[variant]) if delay is None
                  else load_with_state(data_dir, delay, **VARIANTS[variant]))
    return ExperimentRunner(utterances, SessionSplit(splitter or LeaveOneGroupOut()),
                            quick=quick, inner="session", keep_predictions=True, n_jobs=n_jobs, data_dir=data_dir,
                            **settings)


def kfold_splitters(n_splits: int = 5, repeats: int = 2) -> list[GroupKFold]:
    """The splitters of a repeated grouped K-fold over sessions, one per repeat ``r``:
    :class:`sklearn.model_selection.GroupKFold` with ``n_splits`` folds, shuffled with seed
    ``r``, so that each fold's sessions are held out together and the repeats deal them
    differently. (scikit-learn has no repeated group splitter; its ``RepeatedKFold``
    ignores groups.)"""
    if repeats < 1:
        raise ValueError("a repeated K-fold needs at least one repeat")
    return [GroupKFold(n_splits, shuffle=True, random_state=r) for r in range(repeats)]


def kfold_runners(variant: str = "public", *, n_splits: int = 5, repeats: int = 2, **settings) -> list[ExperimentRunner]:
    """The runners of a repeated grouped K-fold (:func:`kfold_splitters`), one per repeat
    (``settings``: those of :func:`session_runner`)."""
    return [session_runner(variant, splitter=s, **settings) for s in kfold_splitters(n_splits, repeats)]


def held_out(runner: ExperimentRunner, group: str = "all", per_size: int | None = None) -> list[int]:
    """Indices of the splits to run: every session, or the first ``per_size`` sessions
    (in name order) of each group size, for a quick run that still has both sizes."""
    splits = runner.splits(group)
    if per_size is None:
        return list(range(len(splits)))
    rows = runner.rows(group)
    size = rows.groupby("session")["group_size"].first()
    chosen = {s for n in sorted(size.unique()) for s in sorted(size.index[size == n])[:per_size]}
    return [i for i, s in enumerate(splits) if s.info["holdout_session"] in chosen]


def decisions(scores: np.ndarray, classes, task_name: str) -> np.ndarray:
    """The class each row's scores decide: the highest score, or for the chained two-step
    decision step 1 first (*not appropriate* if its probability is at least one half),
    then step 2's higher class."""
    scores = np.asarray(scores, dtype=float)
    classes = np.asarray(classes, dtype=object)
    if task_name == TWO_STEP:
        second = 1 + np.argmax(scores[:, 1:], axis=1)
        return classes[np.where(scores[:, 0] >= 0.5, 0, second)]
    return classes[np.argmax(scores, axis=1)]


def prediction_table(runner: ExperimentRunner, cells: list[Cell], set_name: str = "holdout",
                     oof: bool = False) -> pd.DataFrame:
    """One row per cell, task and evaluated utterance (or, with ``oof``, per training
    utterance scored out of fold): the held-out session, the row's session and true
    class, the scores (``p[<class>]``) and the decision."""
    labels = runner.utterances["label"].astype(str)
    sessions = runner.utterances["session"].astype(str)
    parts = []
    for cell in cells:
        split = runner.splits(cell.group)[cell.split]
        for task_name, entry in runner.predictions(cell).items():
            part = entry.get("oof") if oof else entry["sets"].get(set_name)
            if part is None:
                continue
            classes = entry["classes"]
            rows = np.asarray(part["rows"], dtype=int)
            scores = np.asarray(part["scores"], dtype=float).reshape(len(rows), len(classes))
            mapping = task("three_class" if task_name == TWO_STEP else task_name).mapping
            frame = pd.DataFrame({"task": task_name, "model": cell.model, "features": cell.features, "split": cell.split,
                                  "holdout_session": split.info.get("holdout_session"), "utterance_row": rows,
                                  "session": sessions.iloc[rows].to_numpy(),
                                  "y": labels.iloc[rows].map(mapping).to_numpy(),
                                  "pred": decisions(scores, classes, task_name)})
            for k, c in enumerate(classes):
                frame[f"{PREFIX}{c}]"] = scores[:, k]
            parts.append(frame)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def scores_of(table: pd.DataFrame, classes) -> np.ndarray:
    """The score columns of a :func:`prediction_table` for ``classes``, as an array."""
    return table[[f"{PREFIX}{c}]" for c in classes]].to_numpy(dtype=float)


#: The tasks of the study: the three-class task and both steps (whose chain is added).
STUDY_TASKS = ("three_class", "step1", "step2")
#: The chance baselines, as :func:`topicutils.studies.sessionwise.chance_scores` names them.
CHANCE = ("majority", "stratified")


@dataclass
class Study:
    """What a session-wise run gives: per held-out row (``predictions``), per training row
    out of fold (``oof``), per model, task and session (``scores``: the metrics of
    :func:`topicutils.studies.sessionwise.row_metrics`, with the chance baselines' expected macro
    F1 as models ``majority`` and ``stratified``), and the members' own scores as the
    runner reports them (``members``)."""

    predictions: pd.DataFrame
    oof: pd.DataFrame
    scores: pd.DataFrame
    members: pd.DataFrame


def blend(table: pd.DataFrame, models, name: str | None = None) -> pd.DataFrame:
    """The rows of a :func:`prediction_table` for a blend of ``models``: the mean of their
    scores on each row they all scored (e.g. the GRU on the 4 Hz sequences with the random
    forest on the aggregated features), and the decision of those mean scores."""
    models = list(models)
    keys = ["task", "split", "holdout_session", "utterance_row", "session", "y"]
    parts = table[table["model"].isin(models)]
    count = parts.groupby(keys, sort=False)["model"].nunique()
    if len(count) == 0 or (count != len(models)).any():
        raise ValueError(f"cannot blend {models}: they were not all scored on the same rows")
    columns = [c for c in table.columns if c.startswith(PREFIX)]
    mean = parts.groupby(keys, sort=False)[columns].mean().reset_index()
    mean.insert(1, "model", name or "+".join(models))
    mean.insert(2, "features", " & ".join(parts["features"].astype(str).unique()))
    mean["pred"] = None
    for task_name, rows in mean.groupby("task", sort=False).groups.items():
        classes = task("three_class" if task_name == TWO_STEP else task_name).classes
        mean.loc[rows, "pred"] = decisions(scores_of(mean.loc[rows], classes), classes, task_name)
    return mean[table.columns]


def run_study(runner: ExperimentRunner, models, splits, tasks=STUDY_TASKS, rule: str | None = "SPB",
              group: str = "all", blends=(), runners: dict[str, ExperimentRunner] | None = None,
              features: str = "all", oof: bool = True) -> Study:
    """Run every model on every held-out session of ``splits`` (and the robot's ``rule``
    on step 1), add each blend (a tuple of models: :func:`blend`), and gather a :class:`Study`.
    ``runners`` names models run on a runner of their own (e.g. with a grid of their own),
    on the same utterances and held-out sessions. ``features``: the models' feature set.
    ``oof``: also gather the training rows' out-of-fold scores, which thresholds and
    calibrations are fitted on (some 2,500 rows per held-out session, model and task);
    without it, the study's ``oof`` is empty."""
    runners = dict(runners or {})
    own = {name: r for name, r in runners.items() if name in models}
    for name, other in own.items():
        if [s.info for s in other.splits(group)] != [s.info for s in runner.splits(group)] \
                or not other.utterances.index.equals(runner.utterances.index):
            raise ValueError(f"the runner given for {name} does not hold out the same sessions of the same utterances")
    plan = [(runner, [m for m in models if m not in own])] + [(r, [m]) for m, r in own.items()]
    members, predictions, out_of_fold = [], [], []
    for i, (by, names) in enumerate(plan):
        cells = grid([group], names, splits, tasks=tuple(tasks), features=(features,)) if names else []
        if rule and i == 0:
            cells += grid([group], [rule], splits, tasks=("step1",))
        if cells:
            members.append(by.run(cells))
            predictions.append(prediction_table(by, cells))
            if oof:
                out_of_fold.append(prediction_table(by, cells, oof=True))
    members, predictions = (pd.concat(parts, ignore_index=True) for parts in (members, predictions))
    predictions = pd.concat([predictions] + [blend(predictions, b) for b in blends], ignore_index=True)
    if oof:
        out_of_fold = pd.concat(out_of_fold, ignore_index=True)
        out_of_fold = pd.concat([out_of_fold] + [blend(out_of_fold, b) for b in blends], ignore_index=True)
    else:
        out_of_fold = predictions.iloc[:0]
    chance = chance_table(runner, splits, [t for t in tasks if t != "step2"], group)
    scores = pd.concat([session_scores(predictions), chance], ignore_index=True)
    return Study(predictions, out_of_fold, scores, members)


def run_repeated(runners: list[ExperimentRunner], models, tasks=STUDY_TASKS, rule: str | None = "SPB",
                 blends=(), splits=None) -> pd.DataFrame:
    """The study on each runner of :func:`kfold_runners`: per repeat, task, model and fold,
    the metrics of :func:`topicutils.studies.sessionwise.row_metrics` on the fold's held-out
    sessions together (``holdout_session`` lists them). ``splits``: the fold indices to
    run (default: all)."""
    parts = []
    for r, runner in enumerate(runners):
        study = run_study(runner, models, runner.split_indices() if splits is None else splits, tasks, rule,
                          blends=blends, oof=False)  # its scores are all it gives
        parts.append(study.scores[~study.scores["model"].isin(CHANCE)].assign(repeat=r))
    return pd.concat(parts, ignore_index=True)


def repeated_summary(scores: pd.DataFrame, metric: str = "f1_macro") -> pd.DataFrame:
    """Per task and model of :func:`run_repeated`: the mean ``metric`` over folds and
    repeats, the std over repeats of each repeat's mean (how much the draw of the folds
    moves it), and the number of folds."""
    per_repeat = scores.groupby(["task", "model", "repeat"], sort=False)[metric].mean()
    out = per_repeat.groupby(["task", "model"], sort=False).agg(["mean", "std"])
    out["folds"] = scores.groupby(["task", "model"], sort=False)[metric].size()
    return out.rename(columns={"std": "std over repeats"}).reset_index()


def chance_table(runner: ExperimentRunner, splits, tasks, group: str = "all") -> pd.DataFrame:
    """The chance baselines' expected macro F1 on each held-out session, per task, in the
    shape of :func:`topicutils.studies.sessionwise.session_scores` (models ``majority``, ``stratified``)."""
    rows = runner.rows(group)
    parts = []
    for task_name in tasks:
        spec = task(task_name)
        for i in splits:
            positions = runner.splits(group)[i].for_task(rows["label"], spec).evaluate["holdout"]
            labels = rows["label"].astype(str).iloc[positions].map(spec.mapping)
            chance = chance_scores(rows["session"].iloc[positions], labels, spec.classes)
            melted = chance.melt(id_vars="holdout_session", value_vars=list(CHANCE), var_name="model",
                                 value_name="f1_macro")
            # the chained decision is judged on the three classes: the same chance
            parts += [melted.assign(task=name) for name in ((task_name, TWO_STEP) if task_name == "three_class"
                                                             else (task_name,))]
    return pd.concat(parts, ignore_index=True)[["task", "model", "holdout_session", "f1_macro"]]


def by_group_size(scores: pd.DataFrame, sessions: pd.DataFrame, metric: str = "f1_macro") -> pd.DataFrame:
    """Mean ``metric`` per task, model and group size over held-out sessions, and the
    Spearman correlation over sessions of ``metric`` with the session's share of *not
    appropriate* (``sessions``: :func:`topicutils.report.describe.session_summary`)."""
    info = sessions.reindex(scores["holdout_session"].to_numpy())
    table = scores.assign(group_size=info["group_size"].to_numpy(), share=info["share not appropriate"].to_numpy())
    sizes = table.pivot_table(index=["task", "model"], columns="group_size", values=metric, aggfunc="mean")
    sizes.columns = [f"{c}-person" for c in sizes.columns]
    rho = table.groupby(["task", "model"])[[metric, "share"]].apply(
        lambda part: spearmanr(part[metric], part["share"]).statistic if len(part) > 2 else np.nan)
    return sizes.assign(**{RHO: rho}).reset_index()


#: Column of :func:`by_group_size` with the correlation over sessions.
RHO = "Spearman ρ with share not appropriate"


def resampled_before_folds_cv(runner: ExperimentRunner, cell: Cell, task_name: str, n_splits: int = 5,
                              params: dict | None = None) -> float:
    """The CV macro F1 of a cell's chosen setting (``params``, as its results' ``best_params``
    hold them; default: the runner fits the cell) when the training rows are scaled and
    resampled *before* they are cut into folds, as the paper did (Sec. V-B): copies of an
    oversampled utterance then sit in training and validation folds alike. The runner's own
    CV score (``cv_f1``) resamples inside each fold's training part instead."""
    spec = model_spec(cell.model)
    if spec.kind != "learned" or spec.stacked or not spec.balance or spec.inputs != "aggregated":
        raise ValueError(f"{cell.model}: resampling before the folds is the paper's CV of its resampled models "
                         "on the aggregated features")
    columns = runner.cell_columns(cell, task_name, spec.inputs)
    view, X, y = runner.task_data(cell.group, cell.split, task_name, columns)
    pipe = runner.pipeline(spec, columns, runner.balance_feature(cell, task_name), view.seed,
                           runner.scaling(cell.group, cell.split, task_name, X))
    pipe.set_params(**(runner.fitted(cell, task_name).params if params is None else params))
    X_balanced, y_balanced = Pipeline(pipe.steps[:-1]).fit_resample(X.iloc[view.train], y.iloc[view.train].astype(str))
    folds = StratifiedKFold(n_splits, shuffle=True, random_state=view.seed)
    return float(cross_val_score(clone(pipe.steps[-1][1]), X_balanced, y_balanced, cv=folds, scoring="f1_macro").mean())


def protocol_comparison(study: Study, models, *, quick: bool = False, seed: int = 0, n_jobs: int | None = None,
                        variant: str = "paper", tasks=("three_class", "step1")) -> pd.DataFrame:
    """The same models under the paper's protocol (its test and balanced holdout sets and
    its CV score, over its seeds: :func:`topicutils.experiments.runner.paper_runner`; the CV
    score also as the paper computed it, resampled before the folds:
    :func:`resampled_before_folds_cv`) and on unseen sessions (the study's mean over
    sessions, and its grouped CV score): one row per model, task and protocol, with the
    mean, its std and how many seeds or sessions."""
    runner = paper_runner(variant, quick=quick, seed=seed, n_jobs=n_jobs)
    paper = runner.run(grid(["all"], list(models), runner.split_indices(), tasks=tuple(tasks)), progress=False)
    rows = []

    def add(model, task_name, protocol, values):
        values = pd.Series(values, dtype=float)
        rows.append(dict(model=model, task=task_name, protocol=protocol, mean=values.mean(), std=values.std(ddof=0),
                         n=len(values)))

    for (model, task_name), part in paper[paper["task"].isin(tasks)].groupby(["model", "task"], sort=False):
        for set_name in ("test", "holdout"):
            add(model, task_name, f"paper {set_name}", part[part["set"] == set_name].groupby("seed")["f1_macro"].mean())
        add(model, task_name, "paper CV", part.groupby("seed")["cv_f1"].first())
        cells = {c.split: c for c in grid(["all"], [model], runner.split_indices(), tasks=tuple(tasks))}
        chosen = part.groupby("split")["best_params"].first()  # read from the cached cells, not refitted
        add(model, task_name, "paper CV, resampled before folds",
            [resampled_before_folds_cv(runner, cells[s], task_name, params=json.loads(p)) for s, p in chosen.items()])
        scores = study.scores[(study.scores["model"] == model) & (study.scores["task"] == task_name)]
        add(model, task_name, "unseen sessions", scores["f1_macro"])
        members = study.members[(study.members["model"] == model) & (study.members["task"] == task_name)]
        add(model, task_name, "unseen sessions CV", members.groupby("split")["cv_f1"].first())
    return pd.DataFrame(rows)
