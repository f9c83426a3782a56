"""The robot, live: audio and body streams in, events out, as a discussion goes.

- :mod:`~topicutils.live.voice` – voice activity and utterances from audio chunks as they
  arrive, with the rules of the offline extraction (:mod:`topicutils.extraction.voice`).

May import: :mod:`topicutils.robot`, :mod:`topicutils.extraction` and below.
"""
