"""Helpers for the reproduction book of *Let's move on: Topic Change in Robot-Facilitated
Group Discussions* (Hadjiantonis, Gillet, Vázquez, Leite and Dogan, 2024).

Modules, one concept each:

- :mod:`topicutils.paths` – where the data, the cache and the results live;
- :mod:`topicutils.fetch` – download of the public dataset at a pinned commit;
- :mod:`topicutils.dataset` – loading and checking the aggregated features;
- :mod:`topicutils.sequences` – loading the 4 Hz sequential features, aligned to them;
- :mod:`topicutils.features` – the names and groups of the feature columns;
- :mod:`topicutils.describe` – the summary tables of the data chapter;
- :mod:`topicutils.plots` – the figures of the book;
- :mod:`topicutils.results` – the numbers each notebook records;
- :mod:`topicutils.execute` – running the notebooks headless with papermill.
"""

__version__ = "0.1.0"
