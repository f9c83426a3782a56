import pytest
from sklearn.base import clone
from sklearn.model_selection import ParameterGrid

from topicutils.data.features import FEATURE_COLUMNS
from topicutils.experiments.runner import ExperimentRunner
from topicutils.models.registry import MODELS, model

from conftest import synthetic_utterances


@pytest.mark.parametrize("name", [n for n, s in MODELS.items() if s.kind == "learned"])
@pytest.mark.parametrize("quick", [True, False])
def test_every_grid_point_is_a_valid_pipeline_setting(name, quick):
    spec = model(name)
    runner = ExperimentRunner(synthetic_utterances())
    pipe = runner.pipeline(spec, list(FEATURE_COLUMNS), "acoustic_energy_max_before", seed=0)
    for point in ParameterGrid(spec.param_grid(quick)):
        clone(pipe).set_params(**point)
    assert clone(spec.make(3)).get_params()["random_state"] == 3


def test_unknown_model_is_refused():
    with pytest.raises(ValueError, match="unknown model"):
        model("XGB")
