"""The paper's classifiers and their hyper-parameter grids (Hadjiantonis et al., 2024, Sec. IV-B).

Each entry of :data:`MODELS` makes a fresh scikit-learn estimator for a seed and gives the
grid searched for it (the paper names the tuned parameters, not their values: the values
here are ours). ``quick`` grids are the smallest real ones, for CI.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from sklearn.ensemble import RandomForestClassifier
from sklearn.svm import SVC
from sklearn.tree import DecisionTreeClassifier

from topicutils.baselines import SpeechPauseHeuristic, ThresholdHeuristic
from topicutils.mlp import StackableMLPClassifier
from topicutils.recurrent import RecurrentClassifier


@dataclass(frozen=True)
class ModelSpec:
    """How to make a model, what to tune, and how the paper scores it.

    ``kind``: ``"learned"`` (grid search with 5-fold CV; the best setting's five fold
    models are each scored), ``"heuristic"`` (one per top-ranked feature, each fitted on
    the whole training set) or ``"rule"`` (no fitting, no preprocessing: the robot's rule).
    """

    name: str
    make: Callable[[int], object]  # seed -> unfitted estimator
    grid: dict = field(default_factory=dict)
    quick_grid: dict = field(default_factory=dict)
    kind: str = "learned"
    tasks: tuple[str, ...] = ("three_class", "step1", "step2")
    inputs: str = "aggregated"  # or "sequence": the 4 Hz features, as a wide signal@step table
    stacked: bool = False  # a torch network: the fits of every split of a table cell are trained together

    def param_grid(self, quick: bool) -> dict:
        """The grid to search, with the pipeline's ``model__`` prefix."""
        return {f"model__{k}": v for k, v in (self.quick_grid if quick else self.grid).items()}


MODELS = {
    "DT": ModelSpec(
        "DT", lambda seed: DecisionTreeClassifier(criterion="gini", random_state=seed),
        grid={"max_depth": [3, 5, 10, 20, None], "min_samples_split": [2, 10, 50]},
        quick_grid={"max_depth": [5, None]}),
    "RF": ModelSpec(
        "RF", lambda seed: RandomForestClassifier(criterion="gini", random_state=seed, n_jobs=1),
        grid={"n_estimators": [50, 100, 200], "max_depth": [5, 10, 20, None]},
        quick_grid={"n_estimators": [50], "max_depth": [10, None]}),
    "SVM": ModelSpec(
        "SVM", lambda seed: SVC(kernel="rbf", random_state=seed),
        grid={"C": [0.1, 1, 10, 100], "gamma": ["scale", 0.01, 0.1, 1]},
        quick_grid={"C": [1, 10]}),
    "MLP": ModelSpec(
        # scikit-learn's MLP network (ReLU, softmax, cross-entropy, Adam, L2 1e-4) in torch,
        # stopped early on each CV fold's validation rows as the paper says (topicutils.mlp)
        "MLP", lambda seed: StackableMLPClassifier(random_state=seed),
        grid={"hidden_layer_sizes": [(16,), (64,), (128,), (64, 32)], "batch_size": [8, 16, 32]},
        quick_grid={"hidden_layer_sizes": [(32,)], "batch_size": [32]}, stacked=True),
    "LSTM": ModelSpec(
        "LSTM", lambda seed: RecurrentClassifier(cell="lstm", random_state=seed),
        grid={"hidden_size": [8, 16, 32], "batch_size": [8, 16, 32]},
        quick_grid={"hidden_size": [16], "batch_size": [32], "max_epochs": [30], "learning_rate": [3e-3]},
        inputs="sequence", stacked=True),
    "GRU": ModelSpec(
        "GRU", lambda seed: RecurrentClassifier(cell="gru", random_state=seed),
        grid={"hidden_size": [8, 16, 32], "batch_size": [8, 16, 32]},
        quick_grid={"hidden_size": [16], "batch_size": [32], "max_epochs": [30], "learning_rate": [3e-3]},
        inputs="sequence", stacked=True),
    "heuristic": ModelSpec("heuristic", lambda seed: ThresholdHeuristic(), kind="heuristic"),
    "SPB": ModelSpec("SPB", lambda seed: SpeechPauseHeuristic(), kind="rule", tasks=("step1",)),
}

#: The paper's fitted models of Tables 1 and 2 (the baselines are separate), by their inputs.
CLASSIC_MODELS = tuple(n for n, s in MODELS.items() if s.kind == "learned" and s.inputs == "aggregated")
SEQUENCE_MODELS = tuple(n for n, s in MODELS.items() if s.kind == "learned" and s.inputs == "sequence")


def model(name: str) -> ModelSpec:
    """Return a model's spec by name (see :data:`MODELS`)."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; choose one of {list(MODELS)}")
    return MODELS[name]
