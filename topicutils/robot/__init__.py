"""A decision model a robot can run, and a session lived again through it.

- :mod:`~topicutils.robot.moderator` – ``Moderator``: train, save (skops), export (ONNX),
  decide utterance by utterance with online normalisation;
- :mod:`~topicutils.robot.sequence_moderator` – the same on the 4 Hz sequences (GRU, LSTM);
- :mod:`~topicutils.robot.replay` – a session replayed through a moderator, judged as a robot.

May import: :mod:`topicutils.studies` and below (not :mod:`topicutils.extraction`).
"""
