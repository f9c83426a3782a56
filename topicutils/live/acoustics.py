"""The acoustic features of an utterance as the robot has them at its decision: openSMILE
on the speaker's audio around the end, taken from a bounded buffer of the recent audio.

Offline (:mod:`topicutils.extraction.acoustics`), the descriptors are computed over a
whole channel and the features read from the frames of the 2 s before and after an
utterance's end. Live, :class:`AudioBuffer` keeps each channel's last ``seconds`` of audio,
and :func:`features_at` runs the same descriptors on the speaker's audio from
``lead`` seconds before the window to the decision time, on the same 10 ms frame grid, and
reads the same features from it. The descriptors' first frames are coloured by the cut
(openSMILE's smoothing and its pitch tracker look a few frames back), so the window starts
``lead`` seconds (default 0.5) before the 2 s the features read; and the last frames of the
after window need audio past the decision time (:data:`LOOKAHEAD`), which the decision
waits for.
"""

from __future__ import annotations

import numpy as np

from topicutils.extraction import acoustics
from topicutils.extraction.voice import FRAME

#: How far before the features' window the descriptors begin, so that it is not coloured by the cut.
LEAD = 0.5
#: How much audio past the decision time the descriptors need: openSMILE's longest window
#: (60 ms) is centred on its frame, so the last frames of the after window reach past it.
LOOKAHEAD = 0.05


class AudioBuffer:
    """The last ``seconds`` of each channel's audio, by sample, from the stream's start."""

    def __init__(self, n_channels: int, rate: int, seconds: float = 30.0):
        self.rate, self.capacity = rate, int(seconds * rate)
        self._data = np.zeros((n_channels, self.capacity))
        self._written = np.zeros(n_channels, dtype=np.int64)  # samples written per channel, all told

    def write(self, channel: int, samples: np.ndarray) -> None:
        """Append one channel's next samples."""
        samples = np.asarray(samples, dtype=float).ravel()[-self.capacity:]
        start = self._written[channel] % self.capacity
        first = min(len(samples), self.capacity - start)
        self._data[channel, start:start + first] = samples[:first]
        self._data[channel, : len(samples) - first] = samples[first:]
        self._written[channel] += len(samples)

    def read(self, channel: int, start: float, stop: float) -> np.ndarray:
        """One channel's samples from ``start`` to ``stop`` (seconds from the stream's
        start); an error if they are not all in the buffer."""
        first, last = round(start * self.rate), round(stop * self.rate)
        written = int(self._written[channel])
        if first < 0 or last > written or first < written - self.capacity:
            raise ValueError(f"channel {channel}'s samples {first}…{last} are not in the buffer (it holds "
                             f"{max(written - self.capacity, 0)}…{written}): the decision comes too late or too soon")
        index = np.arange(first, last) % self.capacity
        return self._data[channel, index]


def features_at(buffer: AudioBuffer, speaker: int, end: float, delay: float = 2.0,
                window: float = acoustics.WINDOW, lead: float = LEAD, lookahead: float = LOOKAHEAD) -> dict[str, float]:
    """The dataset's acoustic columns (but ``acoustic_duration``) of an utterance of
    ``speaker`` ending at ``end``, at its decision ``delay`` seconds later: the before
    window whole, the after window as far as ``delay``. The audio must reach ``lookahead``
    past the decision time (:data:`LOOKAHEAD`): the decision waits that long for it."""
    start = max(0.0, np.floor((end - window - lead) / FRAME) * FRAME)  # on the offline frames' grid
    signal = buffer.read(speaker, start, end + delay + lookahead)
    return acoustics.utterance_features(acoustics.descriptors(signal, buffer.rate, start), end, window)
