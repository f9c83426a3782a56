"""Studies built on the runner's results, beyond one table of scores.

- :mod:`~topicutils.studies.sessionwise` – statistics over held-out sessions (bootstrap
  intervals, paired tests, chance levels);
- :mod:`~topicutils.studies.generalization` – the session-wise study: every session held out;
- :mod:`~topicutils.studies.calibration` – step 1's probabilities on unseen sessions;
- :mod:`~topicutils.studies.operating` – step 1's threshold for a stated cost;
- :mod:`~topicutils.studies.importance` – the selection's curve and stability, SHAP values;
- :mod:`~topicutils.studies.knowledge` – what the robot knows: the discussion's state beside the 88.

May import: :mod:`topicutils.experiments` and below.
"""
