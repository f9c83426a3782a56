"""The public dataset: download, schema, and the two tables the book reads.

- :mod:`~topicutils.data.fetch` – the dataset at a pinned commit, every file's hash checked;
- :mod:`~topicutils.data.features` – the names and groups of the 97 columns and 88 features;
- :mod:`~topicutils.data.dataset` – ``load_utterances()``: every session's aggregated
  features in one checked table (:class:`~topicutils.data.dataset.DatasetError` otherwise);
- :mod:`~topicutils.data.sequences` – ``load_sequences()``: the 4 Hz sequences, aligned;
- :mod:`~topicutils.data.state` – the discussion's state at the decision: silence, topic, time;
- :mod:`~topicutils.data.delays` – the after features as heard by a shorter decision delay.

May import: :mod:`topicutils.utils`.
"""
