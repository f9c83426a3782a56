"""The paper's evaluation protocol: tasks, splits, preprocessing, balancing, scoring.

- :mod:`~topicutils.protocol.tasks` – the three-class task, the two steps, the groups;
- :mod:`~topicutils.protocol.splits` – the paper's split and any grouped CV over sessions;
- :mod:`~topicutils.protocol.preprocessing` – per-participant z-score, min–max scaling;
- :mod:`~topicutils.protocol.sampling` – the paper's selective oversampling (imbalanced-learn);
- :mod:`~topicutils.protocol.evaluate` – fitted models scored on evaluation sets.

May import: :mod:`topicutils.data`, :mod:`topicutils.utils`.
"""
