"""What the robot knows when it decides: the discussion's state beside the 88 features, on
unseen groups.

The study is chapter 09's (:func:`topicutils.studies.generalization.run_study`: every
session held out once, tuning grouped by session, the natural mix) run once per feature
set: the paper's 88 features, the 88 with the discussion's state
(:mod:`topicutils.data.state`) and the state alone. A model is then named with its set,
``RF-cw · all+state``. :func:`ablation_sets` takes one state feature or one group away at a
time; :func:`without_the_rule` scores only the utterances where the robot's rule did not
fire, where the robot's own turn (which the annotator saw) cannot have shaped the label;
:func:`explain_state` gives the SHAP values of a tree model's state features. How early it
can decide: :func:`delay_runner` gives the utterances as the robot has them at a shorter
delay, and :func:`delay_curve` scores each delay's study, with the topic ends caught within a
budget of untimely changes (:func:`caught_within`). The ablations and the delays are many
studies each; :func:`light_grids` gives them lighter searches than the comparison's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from topicutils.data.delays import at_delay, heard_sequences
from topicutils.data.features import feature_set
from topicutils.data.sequences import load_sequences, wide_sequences
from topicutils.data.state import DECISION_DELAY, STATE_COLUMNS
from topicutils.experiments.runner import Cell, ExperimentRunner
from topicutils.models.baselines import SpeechPauseHeuristic
from topicutils.models.registry import MODELS
from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE
from topicutils.studies.generalization import CHANCE, STUDY_TASKS, Study, run_study, session_runner
from topicutils.studies.importance import mean_abs, tree_shap
from topicutils.studies.sessionwise import bootstrap_ci, session_scores, summarise, topic_ends

#: The feature sets compared, by what they are.
FEATURE_SETS = {"the 88 features": "all", "88 + state": "all+state", "state alone": "state"}
#: Names that are not models of a feature set: the robot's rule and the chance baselines.
NOT_MODELS = ("SPB",) + CHANCE


def labelled(model: str, features: str) -> str:
    """The name of a model on a feature set in the study's tables."""
    return model if model in NOT_MODELS else f"{model} · {features}"


def _relabel(table: pd.DataFrame, features: str) -> pd.DataFrame:
    if table.empty or "model" not in table:
        return table
    names = {m: labelled(m, features) for m in table["model"].unique()}  # one string per name, not per row
    return table.assign(model=table["model"].map(names))


def run_state_study(runner: ExperimentRunner, models, splits, tasks=STUDY_TASKS,
                    feature_sets=tuple(FEATURE_SETS.values()), blends=(), rule: str | None = "SPB",
                    oof: bool = False) -> Study:  # noqa: B008
    """Chapter 09's study once per feature set, on a runner whose utterances carry the
    state (``session_runner(delay=…)``); the rule and the chance baselines once.
    ``oof``: also gather the training rows' out-of-fold scores (:func:`run_study`); this
    chapter fits no threshold or calibration on them, and over its feature sets, ablations
    and delays they would be millions of rows held for nothing."""
    missing = [c for c in STATE_COLUMNS if c not in runner.utterances]
    if missing:
        raise ValueError(f"the runner's utterances lack the state's columns {missing}: "
                         "make it with session_runner(..., delay=2.0)")
    parts = []
    for i, features in enumerate(feature_sets):
        study = run_study(runner, models, splits, tasks, rule=rule if i == 0 else None, blends=blends,
                          features=features, oof=oof)
        scores = study.scores if i == 0 else study.scores[~study.scores["model"].isin(CHANCE)]
        parts.append(Study(*(_relabel(t, features) for t in (study.predictions, study.oof, scores, study.members))))
    return Study(*(pd.concat([getattr(p, name) for p in parts], ignore_index=True)
                   for name in ("predictions", "oof", "scores", "members")))


def light_grids(grids: dict, forest: str, trees: int = 100) -> dict:
    """``grids`` with lighter searches for the many studies of the ablations and the delays:
    the ``forest`` model (an ``n_estimators`` grid) at ``trees`` trees over its full grid's
    depths, and the GRU at the first of its hidden sizes."""
    light = dict(grids)
    grid = MODELS[forest].grid
    if "n_estimators" in grid:
        light[forest] = {"n_estimators": [trees], "max_depth": list(grid["max_depth"])}
    if "GRU" in grids:
        light["GRU"] = grids["GRU"] | {"hidden_size": grids["GRU"]["hidden_size"][:1]}
    return light


def grid_text(grid: dict | None) -> str:
    """A searched grid in words, for the text: ``n_estimators 100, max_depth 5/10/None``."""
    if not grid:
        return "the model's own grid"
    return ", ".join(f"{name} {'/'.join(str(v) for v in values)}" for name, values in grid.items())


def ablation_sets(base: str = "all+state") -> dict[str, str]:
    """Feature sets that take one thing from ``base`` at a time, by what they take: each
    state feature, the whole state, the acoustic and the Kinect features (a set of
    :data:`FEATURE_SETS` by its name there: ``all`` without the state)."""
    sets = {f"without {c.removeprefix('state_')}": f"{base}-{c}" for c in STATE_COLUMNS if c in feature_set(base)}
    sets |= {"without the state": f"{base}-state", "without acoustic": f"{base}-acoustic",
             "without Kinect": f"{base}-kinect"}
    named = {tuple(feature_set(f)): f for f in FEATURE_SETS.values()}  # a set the study runs keeps its name
    return {name: named.get(tuple(feature_set(features)), features) for name, features in sets.items()
            if feature_set(features)}


def rule_fired(utterances: pd.DataFrame) -> pd.Series:
    """Whether the robot's speech-and-pause rule fired after each utterance (it then spoke,
    and the annotator saw it)."""
    rule = SpeechPauseHeuristic().fit(None)
    return pd.Series(rule.predict(utterances) != "not appropriate", index=utterances.index)


def without_the_rule(runner: ExperimentRunner, predictions: pd.DataFrame) -> pd.DataFrame:
    """Per task, model and held-out session, the scores on the utterances where the rule
    did not fire (a :func:`~topicutils.studies.generalization.prediction_table` of the runner)."""
    fired = rule_fired(runner.utterances).to_numpy()
    return session_scores(predictions[~fired[predictions["utterance_row"].to_numpy()]])


def ablation_effects(scores: pd.DataFrame, full: str, ablated: dict[str, str], metric: str = "f1_macro",
                     **bootstrap) -> pd.DataFrame:
    """Per task and ablation (``ablated``: what was taken away → the model's name in
    ``scores``), the mean change of ``metric`` from the ``full`` model over the sessions both
    were scored on, with its bootstrap interval over sessions (negative: the part helped)."""
    rows = []
    compared = scores[scores["model"].isin([full, *ablated.values()])]
    for task_name, part in compared.groupby("task", sort=False):
        wide = part.pivot(index="holdout_session", columns="model", values=metric)
        if full not in wide:
            continue
        for what, name in ablated.items():
            if name not in wide:
                continue
            change = (wide[name] - wide[full]).dropna()
            low, high = bootstrap_ci(change, **bootstrap)
            rows.append(dict(task=task_name, without=what, change=float(change.mean()), ci_low=low, ci_high=high,
                             sessions=len(change)))
    return pd.DataFrame(rows)


def explain_state(runner: ExperimentRunner, model: str, splits, task_name: str = "three_class",
                  features: str = "all+state") -> tuple[pd.DataFrame, pd.DataFrame]:
    """SHAP values of a tree model's first fold model of each held-out session in
    ``splits``, on that session's rows: the mean |SHAP| per feature and class (features
    by importance), and per row the state's raw values beside their SHAP values per class
    (``shap[<class>]/<feature>``)."""
    values, raw, prepared_names = [], [], None
    for split in splits:
        cell = Cell("all", split, model, (task_name,), features)
        pipeline = runner.fitted(cell, task_name).members[0]
        columns = runner.cell_columns(cell, task_name)
        view, X, _ = runner.task_data("all", split, task_name, columns)
        held = X.iloc[view.evaluate["holdout"]]
        shap_values, prepared, _ = tree_shap(pipeline, held)
        values.append(shap_values)
        raw.append(held[[c for c in STATE_COLUMNS if c in columns]])
        prepared_names, classes = list(prepared.columns), list(pipeline[-1].classes_)
    stacked = np.concatenate(values)
    importance = mean_abs(stacked, prepared_names, classes)
    state = [c for c in STATE_COLUMNS if c in prepared_names]
    shap_columns = {f"shap[{k}]/{c}": stacked[:, prepared_names.index(c), j]
                    for j, k in enumerate(classes) for c in state}
    rows = pd.concat(raw, ignore_index=True).assign(**shap_columns)
    return importance, rows


def best_of(summary: pd.DataFrame, task_name: str, features: str) -> pd.Series:
    """The row of a :func:`~topicutils.studies.sessionwise.summarise` table for the model of
    a feature set with the highest mean on a task."""
    suffix = f" · {features}"
    part = summary[(summary["task"] == task_name) & summary["model"].str.endswith(suffix)]
    if part.empty:
        raise ValueError(f"no model on feature set {features!r} was scored on {task_name!r}")
    return part.sort_values("mean").iloc[-1]


def _verdict(pair: pd.Series, level: float = 0.05) -> str:
    """A paired comparison in words: better or worse where the Wilcoxon test says so."""
    if pair["wilcoxon_p"] >= level:
        return "not distinguishable from"
    return "better than" if pair["mean_difference"] > 0 else "worse than"


def _aim(mean: float, aim: float) -> str:
    return "reached" if mean >= aim else f"not reached, {aim - mean:.2f} short"


def findings(summary: pd.DataFrame, unfired: pd.DataFrame, against_88: pd.DataFrame, importance: pd.DataFrame,
             aims: dict[str, float]) -> dict:
    """The numbers a recap states: per task (``step1``, ``three``) the best model with the
    state and without it and their means, the state alone, the state's gain over all
    utterances and where the rule did not fire (``unfired``: a summary of
    :func:`without_the_rule`), the best's wins and losses against the best 88-feature model
    on step 1, the most important state feature and its rank, and whether each aim was met."""
    out = {}
    unfired_means = unfired.set_index(["task", "model"])["mean"]
    for task_name, key in (("step1", "step1"), ("three_class", "three")):
        with_state, without = best_of(summary, task_name, "all+state"), best_of(summary, task_name, "all")
        out |= {f"best_{key}_state": with_state["model"], f"best_{key}_state_f1": with_state["mean"],
                f"best_{key}_state_low": with_state["ci_low"], f"best_{key}_state_high": with_state["ci_high"],
                f"best_{key}_all": without["model"], f"best_{key}_all_f1": without["mean"],
                f"state_alone_{key}": best_of(summary, task_name, "state")["mean"],
                f"gain_{key}": with_state["mean"] - without["mean"],
                f"gain_unfired_{key}": unfired_means[(task_name, with_state["model"])]
                - unfired_means[(task_name, without["model"])],
                f"{key}_aim": _aim(with_state["mean"], aims[task_name])}
        pair = against_88.set_index(["task", "model"]).loc[(task_name, with_state["model"])]
        out |= {f"p_{key}": float(pair["wilcoxon_p"]), f"verdict_{key}": _verdict(pair)}
        if task_name == "step1":
            out |= {"state_wins": int(pair["wins"]), "state_losses": int(pair["losses"])}
    state = [f for f in importance.index if f in STATE_COLUMNS]
    return out | {"top_state": state[0], "top_state_rank": list(importance.index).index(state[0]) + 1}


def delay_runner(variant: str = "public", delay: float = DECISION_DELAY, **settings) -> ExperimentRunner:
    """The session-wise runner on the utterances as the robot has them ``delay`` seconds
    after each end: the after features rebuilt from the 4 Hz samples heard by then
    (:func:`topicutils.data.delays.at_delay`, at 2 s too), the state at that delay, and for
    the sequence models the samples after it missing (:func:`~topicutils.data.delays.heard_sequences`)."""
    runner = session_runner(variant, delay=delay, **settings)
    sequences = load_sequences(runner.utterances, settings.get("data_dir"))
    heard = heard_sequences(sequences, delay)
    return ExperimentRunner(at_delay(runner.utterances, sequences, delay), runner.splitter, quick=runner.quick,
                            n_select=runner.n_select, cv=runner.cv, inner="session", keep_predictions=True, n_jobs=runner.n_jobs,
                            data_dir=settings.get("data_dir"), client=runner.client, grids=runner.grids,
                            sequences=wide_sequences(heard.values, heard.signals, index=runner.utterances.index))


def timelines(predictions: pd.DataFrame, utterances: pd.DataFrame, task_name: str = "step1") -> pd.DataFrame:
    """A :func:`~topicutils.studies.generalization.prediction_table`'s rows of a binary task
    in time order within each held-out session and model, with the utterance's end and
    P(change) (``p_change``)."""
    rows = predictions[predictions["task"] == task_name].copy()
    rows["end_0"] = utterances["end_0"].to_numpy()[rows["utterance_row"].to_numpy()]
    rows["p_change"] = rows[f"p[{APPROPRIATE_OR_NEEDED}]"]
    return rows.sort_values(["model", "holdout_session", "end_0"], kind="mergesort").reset_index(drop=True)


def caught_and_untimely(timeline: pd.DataFrame, change) -> dict:
    """Over one or more sessions' timelines (:func:`timelines`) and a decision per row
    (``change``: True where the robot changes topic): the share of *not appropriate* rows it
    changes at (untimely), and the share of topic ends (runs of *appropriate/needed*
    rows, per session) where it changes at least once (caught)."""
    change = np.asarray(change, dtype=bool)
    live = timeline["y"].to_numpy(dtype=str) == NOT_APPROPRIATE
    caught = ends = 0
    for positions in timeline.groupby("holdout_session", sort=False).indices.values():
        for first, last in topic_ends(timeline["y"].to_numpy(dtype=str)[positions]):
            ends += 1
            caught += bool(change[positions[first:last + 1]].any())
    return {"untimely_share": float((change & live).sum() / max(live.sum(), 1)),
            "caught_share": caught / max(ends, 1), "topic_ends": ends}


def delay_curve(studies: dict[float, Study], utterances: pd.DataFrame, budget: float = 0.05, **bootstrap) -> pd.DataFrame:
    """Per decision delay and model: step 1's and the three classes' mean macro F1 over the
    held-out sessions (with the bootstrap interval), the untimely changes and topic ends
    caught at the most probable class, and the topic ends caught at the lowest threshold on
    P(change) whose untimely changes stay within ``budget`` on the pooled sessions (a point
    of the curve, read off the held-out rows, not a threshold chosen in advance)."""
    rows = []
    for delay, study in studies.items():
        summary = summarise(study.scores, **bootstrap).set_index(["task", "model"])
        for model, timeline in timelines(study.predictions, utterances).groupby("model", sort=False):
            at_half = caught_and_untimely(timeline, timeline["pred"] != NOT_APPROPRIATE)
            row = dict(delay=delay, model=model, f1_step1=summary.at[("step1", model), "mean"],
                       low_step1=summary.at[("step1", model), "ci_low"], high_step1=summary.at[("step1", model), "ci_high"],
                       untimely_share=at_half["untimely_share"], caught_share=at_half["caught_share"])
            if ("three_class", model) in summary.index:
                row["f1_three"] = summary.at[("three_class", model), "mean"]
            row[f"caught_at_{budget:.0%}"] = caught_within(timeline, budget)
            rows.append(row)
    return pd.DataFrame(rows)


def caught_within(timeline: pd.DataFrame, budget: float) -> float:
    """The share of topic ends caught at the lowest threshold on P(change) whose untimely
    changes stay within ``budget`` (a share of the *not appropriate* rows) over the
    timeline's rows: a change is said where P(change) reaches the threshold."""
    score = timeline["p_change"].to_numpy(float)
    live = np.sort(score[timeline["y"].to_numpy(dtype=str) == NOT_APPROPRIATE])[::-1]
    allowed = int(np.floor(budget * len(live)))  # untimely changes within the budget
    if allowed >= len(live):
        threshold = -np.inf
    else:  # just above the first live score past the budget: a change there would be one too many
        above = score[score > live[allowed]]
        threshold = above.min() if len(above) else np.inf
    return caught_and_untimely(timeline, score >= threshold)["caught_share"]


def delay_findings(curve: pd.DataFrame, budget: float, model: str) -> dict:
    """The numbers a recap states of :func:`delay_curve` for one model at its shortest and
    longest delay: step 1's macro F1 (``f1_at_<d>s``), the topic ends caught at the most
    probable class (``caught_at_<d>s``) and within the budget (``budget_caught_at_<d>s``)."""
    rows = curve[curve["model"] == model].set_index("delay")
    if rows.empty:
        raise ValueError(f"{model!r} is not a model of the delay curve ({sorted(set(curve['model']))})")
    return {f"{key}_at_{d:g}s": float(rows.loc[d, column]) for d in (rows.index.min(), rows.index.max())
            for key, column in (("f1", "f1_step1"), ("caught", "caught_share"),
                                ("budget_caught", f"caught_at_{budget:.0%}"))}


def replay_findings(moderators: pd.DataFrame) -> dict:
    """The untimely changes, topic ends caught and macro F1 of replayed moderators (rows
    ``88 features``, ``88 + state``, ``rule``; columns as chapter 10 scores them) by name."""
    ways = {"88 features": "all", "88 + state": "state", "rule": "rule"}
    return {f"{key}_{way}": float(moderators.loc[name, column]) for name, way in ways.items()
            for key, column in (("untimely", "untimely_share"), ("caught", "caught_share"), ("replay_f1", "f1_macro"))}
