"""The models: the paper's classifiers and their grids, the baselines, the torch networks.

- :mod:`~topicutils.models.registry` – ``MODELS``: every model by name, with its grids;
- :mod:`~topicutils.models.baselines` – the robot's speech-and-pause rule, the threshold heuristics;
- :mod:`topicutils.models.nn` – the MLP, LSTM and GRU in torch, trained many at once.

May import: :mod:`topicutils.protocol`, :mod:`topicutils.data`, :mod:`topicutils.utils`.
"""
