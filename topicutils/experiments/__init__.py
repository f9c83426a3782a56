"""The experiment runner: any splitter × any model → a tidy, cached table.

- :mod:`~topicutils.experiments.runner` – ``ExperimentRunner`` and the paper's grid;
- :mod:`~topicutils.experiments.backends` – where cells are computed: here, in local
  processes, or on a Dask cluster.

May import: :mod:`topicutils.tuning` and below.
"""
