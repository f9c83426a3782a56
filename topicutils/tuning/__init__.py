"""Choosing settings and features: the grid search and the forward selection, and
the two shortcuts that make them affordable.

- :mod:`~topicutils.tuning.search` – ``FoldGridSearchCV``: the paper's grid search, the
  preprocessing fitted once per fold, the fold models kept;
- :mod:`~topicutils.tuning.selection` – forward greedy feature selection with an RBF SVM;
- :mod:`~topicutils.tuning.kernels` – the RBF SVM's grid on kernels computed once per fold
  (the one module that calls scikit-learn's private libsvm wrapper);
- :mod:`~topicutils.tuning.forests` – every forest of a grid cut from its largest (the one
  module that rewrites scikit-learn's tree state).

May import: :mod:`topicutils.models` and below.
"""
