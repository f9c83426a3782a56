"""Are step 1's probabilities what they say? Calibration on unseen sessions.

A moderator that acts on a probability (a threshold, a cost, a blend of two models) needs
it to mean what it says: of the utterances scored 0.3, about three in ten should be
*appropriate/needed*. The paper's models are fitted on resampled classes, so on a
group's natural mix (about a quarter *appropriate/needed*) their probabilities of change
need not match how often a change is due. :func:`calibrate` refits each held-out session's
scores by a map fitted on that split's training sessions only, their out-of-fold scores
(each training row scored by the fold model that did not see it): Platt's sigmoid (a
logistic regression on the score's log-odds) or an isotonic (monotone step) map, both
scikit-learn's. :func:`calibration_scores` and :func:`reliability_table` measure the
result on the held-out rows.

:class:`sklearn.calibration.CalibratedClassifierCV` calibrates an estimator while fitting
it; here the fold models are fitted and cached already, and what is calibrated is their
ensemble's score, so the two maps are fitted on the kept scores directly.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from sklearn.calibration import calibration_curve
from sklearn.isotonic import IsotonicRegression
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import brier_score_loss, log_loss

from topicutils.protocol.tasks import APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE
from topicutils.studies.sessionwise import CHANGE, STAY, heldout_with_training, says_yes_or_no

#: The calibration maps :func:`calibrate` knows.
METHODS = ("sigmoid", "isotonic")
_EPS = 1e-6


def _log_odds(score) -> np.ndarray:
    score = np.clip(np.asarray(score, dtype=float), _EPS, 1 - _EPS)
    return np.log(score / (1 - score)).reshape(-1, 1)


def fit_calibration(is_change, change_score, method: str = "sigmoid"):
    """A map from a change score to a calibrated probability of change, fitted on rows
    with known outcomes; it is called on new scores."""
    is_change = np.asarray(is_change, dtype=bool)
    if method not in METHODS:
        raise ValueError(f"unknown calibration {method!r}; choose one of {list(METHODS)}")
    if is_change.all() or not is_change.any():
        raise ValueError("a calibration needs rows of both outcomes (change and not)")
    if method == "sigmoid":
        platt = LogisticRegression(C=1e6).fit(_log_odds(change_score), is_change)
        return lambda score: platt.predict_proba(_log_odds(score))[:, 1]
    iso = IsotonicRegression(y_min=0.0, y_max=1.0, out_of_bounds="clip").fit(change_score, is_change)
    return lambda score: iso.predict(np.asarray(score, dtype=float))


def calibrate(holdout: pd.DataFrame, oof: pd.DataFrame, method: str = "sigmoid") -> pd.DataFrame:
    """Step 1's rows of ``holdout`` with each model's score of change calibrated per
    held-out session by :func:`fit_calibration` on that split's training rows out of fold
    (``oof``), the decision at one half of the calibrated score, and the model named
    ``<model> (<method>)``. A model that only says yes or no (the rule) is left out."""
    parts = []
    for model, _, part, train in heldout_with_training(holdout, oof, "step1"):
        if says_yes_or_no(train[CHANGE]):
            continue
        mapped = fit_calibration(train["y"] == APPROPRIATE_OR_NEEDED, train[CHANGE], method)(part[CHANGE])
        parts.append(part.assign(**{"model": f"{model} ({method})", CHANGE: mapped, STAY: 1 - mapped,
                                    "pred": np.where(mapped >= 0.5, APPROPRIATE_OR_NEEDED, NOT_APPROPRIATE)}))
    return pd.concat(parts, ignore_index=True) if parts else holdout.iloc[:0]


def calibration_scores(holdout: pd.DataFrame, n_bins: int = 10) -> pd.DataFrame:
    """Per model, over step 1's held-out rows: the Brier score, the log loss, the expected
    calibration error (the mean gap between predicted and observed share of change over
    ``n_bins`` equal-width bins, weighed by their rows), the mean predicted probability of
    change and the observed share."""
    rows = []
    for model, part in holdout[holdout["task"] == "step1"].groupby("model", sort=False):
        is_change = (part["y"] == APPROPRIATE_OR_NEEDED).to_numpy()
        score = np.clip(part[CHANGE].to_numpy(dtype=float), 0, 1)
        bins = np.minimum((score * n_bins).astype(int), n_bins - 1)
        gaps = pd.DataFrame({"bin": bins, "p": score, "y": is_change}).groupby("bin").agg(
            p=("p", "mean"), y=("y", "mean"), n=("p", "size"))
        rows.append(dict(model=model, brier=brier_score_loss(is_change, score),
                         log_loss=log_loss(is_change, np.clip(score, _EPS, 1 - _EPS), labels=[False, True]),
                         ece=float((gaps["n"] * (gaps["p"] - gaps["y"]).abs()).sum() / len(score)),
                         mean_predicted=float(score.mean()), observed=float(is_change.mean()), n=len(score)))
    return pd.DataFrame(rows)


def reliability_table(holdout: pd.DataFrame, n_bins: int = 10) -> pd.DataFrame:
    """Per model, step 1's reliability curve over the held-out rows: for each of
    ``n_bins`` equal-width bins of the score, the mean predicted and the observed share
    of change (bins without rows are left out)."""
    parts = []
    for model, part in holdout[holdout["task"] == "step1"].groupby("model", sort=False):
        if says_yes_or_no(part[CHANGE]):
            continue
        observed, predicted = calibration_curve(part["y"] == APPROPRIATE_OR_NEEDED, np.clip(part[CHANGE], 0, 1),
                                                n_bins=n_bins)
        parts.append(pd.DataFrame(dict(model=model, predicted=predicted, observed=observed)))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["model", "predicted", "observed"])
