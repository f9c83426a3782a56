"""From a lab's recordings to the dataset's schema.

- :mod:`~topicutils.extraction.voice` – utterances from voice activity (the 750 ms rule);
- :mod:`~topicutils.extraction.acoustics` – openSMILE's descriptors on the published scale;
- :mod:`~topicutils.extraction.body` – lean, hands and head from Azure Kinect joints;
- :mod:`~topicutils.extraction.extract` – one session's two files from a recording folder;
- :mod:`~topicutils.extraction.synthetic` – recordings made here with known answers.

May import: :mod:`topicutils.data`, :mod:`topicutils.utils`. Nothing that learns imports it.
"""
