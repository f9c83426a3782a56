"""The paper's classifiers and their hyper-parameter grids (Hadjiantonis et al., 2024, Sec. IV-B),
and the stronger models tried beyond the paper.

Each entry of :data:`MODELS` makes a fresh scikit-learn estimator for a seed and gives the
grid searched for it (the paper names the tuned parameters, not their values: the values
here are ours). ``quick`` grids are the smallest real ones, for CI.

Beyond the paper (``paper=False``, used by the session-wise chapter): gradient-boosted
trees (``HGB``, balanced as the paper's models), and an L2-regularised logistic regression
(``LR``) and the random forest (``RF-cw``) that weigh the classes by their inverse
frequency instead of resampling the training rows (``balance=False``), so that ``RF``
against ``RF-cw`` shows what the paper's selective balancing does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.svm import SVC
from sklearn.tree import DecisionTreeClassifier

from topicutils.models.baselines import SpeechPauseHeuristic, ThresholdHeuristic


# The torch networks are imported where one is made, not with this module: a process that
# runs the other models (a pool or Dask worker, the moderator's training) starts without
# torch, seconds sooner (benchmarks/startup.py).
def _mlp(seed: int):
    from topicutils.models.nn.mlp import StackableMLPClassifier

    return StackableMLPClassifier(random_state=seed)


def _recurrent(cell: str) -> Callable[[int], object]:
    def make(seed: int):
        from topicutils.models.nn.recurrent import RecurrentClassifier

        return RecurrentClassifier(cell=cell, random_state=seed)

    return make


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
    balance: bool = True  # the paper's selective balancing of the training rows (False: the model weighs classes)
    paper: bool = True  # one of the paper's models (False: tried beyond the paper)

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
        quick_grid={"n_estimators": [25], "max_depth": [10, None]}),
    "SVM": ModelSpec(
        "SVM", lambda seed: SVC(kernel="rbf", random_state=seed),
        grid={"C": [0.1, 1, 10, 100], "gamma": ["scale", 0.01, 0.1, 1]},
        quick_grid={"C": [1, 10]}),
    "MLP": ModelSpec(
        # scikit-learn's MLP network (ReLU, softmax, cross-entropy, Adam, L2 1e-4) in torch,
        # stopped early on each CV fold's validation rows as the paper says (topicutils.models.nn.mlp)
        "MLP", _mlp,
        grid={"hidden_layer_sizes": [(16,), (64,), (128,), (64, 32)], "batch_size": [8, 16, 32]},
        quick_grid={"hidden_layer_sizes": [(32,)], "batch_size": [32]}, stacked=True),
    "LSTM": ModelSpec(
        "LSTM", _recurrent("lstm"),
        grid={"hidden_size": [8, 16, 32], "batch_size": [8, 16, 32]},
        quick_grid={"hidden_size": [16], "batch_size": [32], "max_epochs": [30], "learning_rate": [3e-3]},
        inputs="sequence", stacked=True),
    "GRU": ModelSpec(
        "GRU", _recurrent("gru"),
        grid={"hidden_size": [8, 16, 32], "batch_size": [8, 16, 32]},
        quick_grid={"hidden_size": [16], "batch_size": [32], "max_epochs": [30], "learning_rate": [3e-3]},
        inputs="sequence", stacked=True),
    "RF-cw": ModelSpec(
        "RF-cw", lambda seed: RandomForestClassifier(criterion="gini", class_weight="balanced_subsample",
                                                     random_state=seed, n_jobs=1),
        grid={"n_estimators": [50, 100, 200], "max_depth": [5, 10, 20, None]},
        quick_grid={"n_estimators": [25], "max_depth": [10, None]}, balance=False, paper=False),
    "HGB": ModelSpec(
        # balanced as the paper's models are: scikit-learn 1.9's HGB bins weighted rows by weighted
        # percentiles, which makes any class or sample weight cost seconds per fit here
        "HGB", lambda seed: HistGradientBoostingClassifier(early_stopping=False, random_state=seed),
        grid={"learning_rate": [0.05, 0.1], "max_leaf_nodes": [7, 15], "max_iter": [100]},
        quick_grid={"max_iter": [50], "max_leaf_nodes": [7]}, paper=False),
    "LR": ModelSpec(
        "LR", lambda seed: LogisticRegression(class_weight="balanced", max_iter=5000, random_state=seed),
        grid={"C": [0.003, 0.01, 0.03, 0.1, 0.3, 1]},
        quick_grid={"C": [0.01, 0.1]}, balance=False, paper=False),
    "heuristic": ModelSpec("heuristic", lambda seed: ThresholdHeuristic(), kind="heuristic"),
    "SPB": ModelSpec("SPB", lambda seed: SpeechPauseHeuristic(), kind="rule", tasks=("step1",)),
}

#: The paper's fitted models of Tables 1 and 2 (the baselines are separate), by their inputs.
CLASSIC_MODELS = tuple(n for n, s in MODELS.items() if s.kind == "learned" and s.inputs == "aggregated" and s.paper)
SEQUENCE_MODELS = tuple(n for n, s in MODELS.items() if s.kind == "learned" and s.inputs == "sequence" and s.paper)
#: The models tried beyond the paper.
STRONGER_MODELS = tuple(n for n, s in MODELS.items() if not s.paper)


def model(name: str) -> ModelSpec:
    """Return a model's spec by name (see :data:`MODELS`)."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; choose one of {list(MODELS)}")
    return MODELS[name]
