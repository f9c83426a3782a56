"""Helpers for the reproduction book of *Let's move on: Topic Change in Robot-Facilitated
Group Discussions* (Hadjiantonis, Gillet, Vázquez, Leite and Dogan, 2024).

Modules, one concept each:

- :mod:`topicutils.paths` – where the data, the cache and the results live;
- :mod:`topicutils.fetch` – download of the public dataset at a pinned commit;
- :mod:`topicutils.dataset` – loading and checking the aggregated features;
- :mod:`topicutils.sequences` – loading the 4 Hz sequential features, aligned to them;
- :mod:`topicutils.features` – the names and groups of the feature columns;
- :mod:`topicutils.tasks` – the three-class task, the two binary steps, the groups of sessions;
- :mod:`topicutils.preprocessing` – per-participant z-score and min–max scaling;
- :mod:`topicutils.sampling` – the paper's selective oversampling;
- :mod:`topicutils.splits` – the paper's split and any grouped CV over sessions;
- :mod:`topicutils.selection` – forward greedy feature selection;
- :mod:`topicutils.models`, :mod:`topicutils.baselines`, :mod:`topicutils.recurrent` – the models;
- :mod:`topicutils.search` – the grid search that trains all recurrent fits at once;
- :mod:`topicutils.stacked`, :mod:`topicutils.mlp` – many small torch networks trained as one; the MLP;
- :mod:`topicutils.experiments` – the experiment runner and its cached, tidy results;
- :mod:`topicutils.tables`, :mod:`topicutils.reference` – our scores beside the paper's;
- :mod:`topicutils.importance` – selection curves and SHAP values;
- :mod:`topicutils.describe` – the summary tables of the data chapter;
- :mod:`topicutils.plots` – the figures of the book;
- :mod:`topicutils.results` – the numbers each notebook records;
- :mod:`topicutils.execute` – running the notebooks headless with papermill;
- :mod:`topicutils.cache`, :mod:`topicutils.evaluate` – atomic writes and the code fingerprint; scoring;
- :mod:`topicutils.reproduction` – every published cell beside ours, from a full run's record;
- :mod:`topicutils.sessionwise` – statistics over held-out sessions (bootstrap, paired tests, chance);
- :mod:`topicutils.moderator`, :mod:`topicutils.replay`, :mod:`topicutils.cli` – the decision model a
  robot runs, a session replayed through it, and ``python -m topicutils``.
"""

__version__ = "0.1.0"
