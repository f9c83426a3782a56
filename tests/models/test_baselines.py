import numpy as np
import pandas as pd
import pytest
from sklearn.base import clone

from topicutils.models.baselines import SpeechPauseHeuristic, ThresholdHeuristic


def test_speech_pause_rule_on_hand_made_rows():
    X = pd.DataFrame({"amount_speech": [59.9, 60, 80, 120, 10], "duration_pause": [5, 2, 1.99, np.nan, 3]})
    predicted = SpeechPauseHeuristic().fit(X).predict(X)
    assert list(predicted) == ["not appropriate", "appropriate/needed", "not appropriate", "not appropriate",
                               "not appropriate"]
    assert list(SpeechPauseHeuristic(speech=5, pause=0).fit(X).predict(X))[-1] == "appropriate/needed"


def test_threshold_heuristic_recovers_planted_intervals():
    rng = np.random.default_rng(0)
    y = rng.choice(["low", "mid", "high"], 900)
    centre = pd.Series(y).map({"low": -2, "mid": 0, "high": 2}).to_numpy()
    X = pd.DataFrame({"f": centre + rng.normal(scale=0.3, size=len(y)), "other": rng.normal(size=len(y))})
    h = ThresholdHeuristic(feature="f").fit(X, y)
    assert list(h.interval_classes_) == ["low", "mid", "high"]
    assert h.thresholds_[0] == pytest.approx(-1, abs=0.5) and h.thresholds_[1] == pytest.approx(1, abs=0.5)
    assert (h.predict(X) == y).mean() > 0.95 and h.train_score_ > 0.95


def test_threshold_heuristic_handles_two_classes_and_reversed_order():
    rng = np.random.default_rng(1)
    y = rng.choice(["yes", "no"], 500)
    X = np.where(y == "yes", -1.0, 1.0)[:, None] + rng.normal(scale=0.2, size=(500, 1))
    h = ThresholdHeuristic(feature=0).fit(X, y)
    assert (h.predict(X) == y).mean() > 0.95
    assert set(h.interval_classes_) == {"yes", "no"}


def test_threshold_heuristic_is_a_scikit_learn_estimator():
    h = ThresholdHeuristic(feature="f", n_thresholds=20)
    assert clone(h).get_params() == {"feature": "f", "n_thresholds": 20}


def test_the_threshold_heuristic_refuses_more_classes_than_intervals():
    import numpy as np
    import pytest

    from topicutils.models.baselines import ThresholdHeuristic

    X = np.arange(40, dtype=float).reshape(-1, 1)
    with pytest.raises(ValueError, match="needs 2 or 3 classes, got 4"):
        ThresholdHeuristic().fit(X, np.repeat(list("abcd"), 10))
