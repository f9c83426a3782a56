"""scikit-learn's own estimator checks, on the estimators of ours that take plain arrays.

Left out, by reason: :class:`~topicutils.models.nn.recurrent.RecurrentClassifier` reads sequences
(3-D arrays or ``signal@step`` tables) and every check hands it 2-D rows; the scalers
(:class:`~topicutils.protocol.preprocessing.ParticipantScaler`, ``SequenceScaler``) and the robot's
rule (:class:`~topicutils.models.baselines.SpeechPauseHeuristic`) read named columns (the
participant, the speech time and pause) that the checks' arrays do not have. Their own
tests cover the same ground on the data they are made for.
"""

from __future__ import annotations

import warnings

from sklearn.utils.estimator_checks import parametrize_with_checks

from topicutils.models.baselines import ThresholdHeuristic
from topicutils.models.nn.mlp import StackableMLPClassifier

ONE_FEATURE = "one feature and two thresholds cannot fit the check's data to 83 % accuracy"
EXPECTED_FAILURES = {
    "ThresholdHeuristic": {
        "check_classifiers_train": ONE_FEATURE,
        "check_dtype_object": "three intervals: 2 or 3 classes only, and the check has 4",
    },
}


def _expected(estimator) -> dict:
    return EXPECTED_FAILURES.get(type(estimator).__name__, {})


@parametrize_with_checks([ThresholdHeuristic(), StackableMLPClassifier(hidden_layer_sizes=(16,), learning_rate=1e-2, max_epochs=30)],
                         expected_failed_checks=_expected)
def test_scikit_learn_estimator_checks(estimator, check):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)  # e.g. an early stop on a tiny validation set
        check(estimator)
