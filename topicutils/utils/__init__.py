"""The project's plumbing: where files live, caches and their fingerprints, timing spans.

- :mod:`~topicutils.utils.paths` – where the data, the cache, the notebooks' results and
  the committed records live (each movable by an environment variable);
- :mod:`~topicutils.utils.cache` – atomic writes, per-file locks, and the fingerprint of the
  code and environment that keys every cached result;
- :mod:`~topicutils.utils.profiling` – named spans of work, logged for ``benchmarks/``.

May import: the standard library and third-party packages only (the bottom layer).
"""
