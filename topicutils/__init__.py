"""Helpers for the book that reproduces *Let's move on: Topic Change in Robot-Facilitated
Group Discussions* (Hadjiantonis, Gillet, Vázquez, Leite and Dogan, 2024), and goes past it.

One subpackage per stage, in the order the data flows; each imports only from those below
it (the layers contract in ``pyproject.toml``, checked by import-linter in the tests):

==================  ===============================================================
:mod:`.cli`         ``python -m topicutils train / replay / decide / extract``
:mod:`.report`      the book: notebooks run headless, their records, tables, figures
:mod:`.robot`       the moderator a robot runs, and sessions replayed through it
:mod:`.studies`     unseen groups, calibration, operating points, feature importance
:mod:`.experiments` the runner: any split × any model → a cached table of scores
:mod:`.tuning`      grid searches and the forward selection
:mod:`.models`      the paper's classifiers, the baselines, the torch networks
:mod:`.protocol`    tasks, splits, preprocessing, balancing, scoring
:mod:`.extraction`  from recordings to the dataset's schema (beside the learning stack)
:mod:`.data`        the public dataset: download, schema, the two tables
:mod:`.utils`       paths, caches and fingerprints, timing
==================  ===============================================================
"""

__version__ = "0.1.0"
