"""The torch networks, as scikit-learn estimators.

- :mod:`~topicutils.models.nn.stacked` – many small networks trained at once as one;
- :mod:`~topicutils.models.nn.mlp` – scikit-learn's MLP network, stopped on given validation rows;
- :mod:`~topicutils.models.nn.recurrent` – LSTM and GRU with input and recurrent dropout;
- :mod:`~topicutils.models.nn.fused_recurrent` – the recurrence and optimiser step compiled
  (``fused_recurrent.cpp``), the one place that calls ATen's operators directly.

Its modules import torch; nothing else in :mod:`topicutils.models` does at import time.
May import: what :mod:`topicutils.models` may.
"""
