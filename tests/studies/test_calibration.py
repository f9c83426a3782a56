"""Calibration of step 1's scores on unseen sessions: fitted on the training sessions'
out-of-fold scores only, it recovers a planted miscalibration, and its measures are right
on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE
from topicutils.studies.calibration import (
    CHANGE,
    STAY,
    calibrate,
    calibration_scores,
    fit_calibration,
    reliability_table,
)


def _table(sessions, n=400, seed=0, oof_of=None):
    """Step-1 rows whose true probability of change is ``score ** 2``: a model that
    over-states every change."""
    rng = np.random.default_rng(seed)
    parts = []
    for k, session in enumerate(sessions):
        score = rng.uniform(0, 1, n)
        y = np.where(rng.uniform(0, 1, n) < score ** 2, APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE)
        held = oof_of[k] if oof_of else session
        parts.append(pd.DataFrame({"task": "step1", "model": "M", "holdout_session": held, "session": session,
                                   "y": y, CHANGE: score, STAY: 1 - score,
                                   "pred": np.where(score >= 0.5, APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE)}))
    return pd.concat(parts, ignore_index=True)


@pytest.mark.parametrize("method", ["sigmoid", "isotonic"])
def test_a_calibration_fitted_on_training_sessions_corrects_a_planted_bias(method):
    holdout = _table(["a", "b"], seed=1)
    oof = _table(["b1", "b2", "a1", "a2"], seed=2, oof_of=["a", "a", "b", "b"])
    calibrated = calibrate(holdout, oof, method)
    assert set(calibrated["model"]) == {f"M ({method})"} and len(calibrated) == len(holdout)
    before, after = calibration_scores(pd.concat([holdout, calibrated])).set_index("model").loc[["M", f"M ({method})"],
                                                                                                "ece"]
    assert before > 0.1 and after < 0.05
    assert np.allclose(calibrated[CHANGE] + calibrated[STAY], 1)
    mapped = fit_calibration(oof["y"] == APPROPRIATE_OR_NEEDED, oof[CHANGE], method)(np.array([0.5, 0.9]))
    assert mapped[0] == pytest.approx(0.25, abs=0.08) and mapped[1] == pytest.approx(0.81, abs=0.1)


def test_a_calibration_refuses_training_rows_of_the_held_out_session():
    holdout = _table(["a"])
    with pytest.raises(ValueError, match="include the held-out session a"):
        calibrate(holdout, _table(["a"], seed=3), "sigmoid")
    with pytest.raises(ValueError, match="unknown calibration"):
        fit_calibration([True, False], [0.2, 0.4], "beta")
    with pytest.raises(ValueError, match="both outcomes"):
        fit_calibration([True, True], [0.2, 0.4])


def test_calibration_measures_on_a_hand_computed_case():
    holdout = pd.DataFrame({"task": "step1", "model": "M", "y": [APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE] * 2,
                            CHANGE: [0.9, 0.9, 0.1, 0.1]})
    row = calibration_scores(holdout, n_bins=10).iloc[0]
    assert row["brier"] == pytest.approx((0.1 ** 2 + 0.9 ** 2) / 2)
    assert row["ece"] == pytest.approx(0.4)  # each bin predicts 0.9 or 0.1 where half are changes
    curve = reliability_table(holdout.assign(**{CHANGE: [0.9, 0.8, 0.1, 0.2]}), n_bins=2)
    assert curve["observed"].tolist() == [0.5, 0.5]
