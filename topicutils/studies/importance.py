"""Feature importance: the forward selection's curve and stability, and SHAP values.

Two views of which features matter (Hadjiantonis et al., 2024, Sec. IV-D and V-A, Q3):
the order in which the forward greedy selection adds features, with its cross-validated
score after each step and how often a feature makes the top across seeds; and SHAP
values of fitted models on evaluation rows — ``TreeExplainer`` for the random forest,
``GradientExplainer`` for the recurrent models (``DeepExplainer`` does not support
recurrent modules), which also says *when* in the 4 s window the signal lies.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import shap
import torch

from topicutils.data.features import SEQUENCE_OFFSETS
from topicutils.models.nn.recurrent import to_tensor
from topicutils.models.nn.stacked import use_threads


def selection_curves(runner, group: str, tasks, n: int) -> pd.DataFrame:
    """The forward selection of every split and task: ``task, seed, step, feature, score``."""
    parts = []
    for task_name in tasks:
        for split in runner.split_indices(group):
            table = runner.selection_table(group, split, task_name, "all", n=n)
            parts.append(table.assign(task=task_name, seed=runner.splits(group)[split].seed))
    return pd.concat(parts, ignore_index=True)[["task", "seed", "step", "feature", "score"]]


def selection_stability(curves: pd.DataFrame, k: int) -> pd.DataFrame:
    """Share of seeds in which each feature is among the first ``k`` selected, per task,
    with its mean step when selected; sorted by share."""
    top = curves[curves["step"] <= k]
    seeds = curves.groupby("task")["seed"].nunique()
    table = top.groupby(["task", "feature"]).agg(seeds=("seed", "nunique"), mean_step=("step", "mean")).reset_index()
    table["share"] = table["seeds"] / table["task"].map(seeds)
    return table.sort_values(["task", "share", "mean_step"], ascending=[True, False, True]).reset_index(drop=True)


def _classes_last(values, n_outputs: int) -> np.ndarray:
    """SHAP returns a list per class in some versions and one array in others: make it one
    array with the classes on the last axis."""
    if isinstance(values, list):
        return np.stack(values, axis=-1)
    values = np.asarray(values)
    return values if values.shape[-1] == n_outputs else values[..., None]


def tree_shap(pipeline, X: pd.DataFrame) -> tuple[np.ndarray, pd.DataFrame, float | np.ndarray]:
    """SHAP values of a fitted tree-model pipeline (preprocessing, balancing, model) on rows
    ``X``: returns the values (rows × features × classes), the preprocessed rows and the
    explainer's expected values."""
    prepared = pipeline[:-2 if "balance" in pipeline.named_steps else -1].transform(X)  # the sampler only fits
    model = pipeline[-1]
    explainer = shap.TreeExplainer(model)
    values = _classes_last(explainer.shap_values(prepared.to_numpy()), len(model.classes_))
    return values, prepared, explainer.expected_value


def additivity_error(pipeline, values: np.ndarray, prepared: pd.DataFrame, expected) -> float:
    """The largest gap between the model's probabilities and the SHAP values summed with
    the expected value (SHAP's local accuracy: about 0 for exact tree SHAP)."""
    return float(np.abs(values.sum(axis=1) + expected - pipeline[-1].predict_proba(prepared.to_numpy())).max())


def recurrent_shap(pipeline, background: pd.DataFrame, X: pd.DataFrame, random_state: int = 0) -> tuple[np.ndarray, list[str]]:
    """SHAP values (expected gradients) of a fitted recurrent pipeline on rows ``X``, with
    ``background`` rows as the reference: rows × steps × signals × classes, and the signals."""
    scaler, model = pipeline[0], pipeline[-1]
    reference = to_tensor(scaler.transform(background), model.n_steps)
    data = to_tensor(scaler.transform(X), model.n_steps)

    class _Probabilities(torch.nn.Module):  # explain probabilities, as predict_proba gives them
        def __init__(self, module):
            super().__init__()
            self.module = module

        def forward(self, x):
            return torch.softmax(self.module(x), dim=1)

    torch.manual_seed(random_state)
    explainer = shap.GradientExplainer(_Probabilities(model.module_).eval(), reference)
    use_threads(model.threads)
    values = explainer.shap_values(data, rseed=random_state)
    return _classes_last(values, len(model.classes_)), scaler.signals_


def mean_abs(values: np.ndarray, names, classes) -> pd.DataFrame:
    """Mean |SHAP| per feature (rows) and class (columns), features by overall importance."""
    table = pd.DataFrame(np.abs(values).mean(axis=0), index=pd.Index(names, name="feature"), columns=list(classes))
    return table.loc[table.mean(axis=1).sort_values(ascending=False).index]


def time_profile(values: np.ndarray, classes) -> pd.DataFrame:
    """Mean |SHAP| summed over signals, per time step (seconds from the utterance's end) and class."""
    profile = np.abs(values).mean(axis=0).sum(axis=1)  # steps × classes
    return pd.DataFrame(profile, index=pd.Index(SEQUENCE_OFFSETS[: profile.shape[0]], name="seconds from the end"),
                        columns=list(classes))


def before_after_share(profile: pd.DataFrame) -> pd.Series:
    """Share of the SHAP mass that lies before the utterance's end (offset < 0), per class."""
    return profile[profile.index < 0].sum() / profile.sum()


def ranking_agreement(shap_importance: pd.DataFrame, selected: list[str]) -> pd.DataFrame:
    """Where each feature the selection chose stands in the SHAP ranking (1 = most important)."""
    rank = pd.Series(np.arange(1, len(shap_importance) + 1), index=shap_importance.index)
    return pd.DataFrame({"selection step": np.arange(1, len(selected) + 1), "feature": selected,
                         "SHAP rank": [int(rank.get(f, -1)) for f in selected]})
