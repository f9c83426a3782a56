"""The book: running its notebooks, the numbers they record, their tables and figures.

- :mod:`~topicutils.report.execute` – the notebooks run headless with papermill, in two lanes;
- :mod:`~topicutils.report.results` – the numbers each notebook records, glued into its prose;
- :mod:`~topicutils.report.reference` – the paper's published scores (reference columns only);
- :mod:`~topicutils.report.tables`, :mod:`~topicutils.report.reproduction` – ours beside them,
  from a run or from the committed record of a full run;
- :mod:`~topicutils.report.describe`, :mod:`~topicutils.report.plots` – the chapters' tables and figures.

May import: every layer below it. Only :mod:`topicutils.cli` imports it.
"""
