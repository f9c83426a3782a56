"""The acoustic features of an utterance as the robot has them at its decision: openSMILE
on the speaker's audio around the end, taken from a bounded buffer of the recent audio.

Offline (:mod:`topicutils.extraction.acoustics`), the descriptors are computed over a
whole channel and the features read from the frames of the 2 s before and after an
utterance's end. Live, :class:`AudioBuffer` keeps each channel's last ``seconds`` of audio,
and the features come in two steps, on the same 10 ms frame grid:

- once the utterance's end is known (750 ms of silence after it), :func:`voice_at` runs
  openSMILE on the speaker's audio from ``lead`` seconds (default 0.5) before the before
  window to :data:`VOICE_REACH` past the end. Pitch and voice quality are read from the
  before window only. The descriptors' first frames are coloured by the cut (openSMILE's
  smoothing and its pitch tracker look a few frames back), hence the lead; the last
  frames before the end need a few tenths of a second after it, hence the reach.
- when the decision is due, :func:`features_at` adds the energy of the audio heard since
  (a frame's log energy, no openSMILE), over the after window as far as the delay. The
  after window's last frame needs :data:`LOOKAHEAD` of audio past the decision time,
  which the decision waits for.

So the decision's call does not run openSMILE; a thread of its own does, started by the
call that hears the utterance end (:class:`VoiceWorker`), which returns at once.
The features equal the offline extraction's (the tests compare them).
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from topicutils.extraction import acoustics
from topicutils.extraction.voice import FRAME

#: How far before the features' window the descriptors begin, so that it is not coloured by the cut.
LEAD = 0.5
#: How much audio past the utterance's end openSMILE needs for the frames before it to be
#: the whole channel's: its pitch smoother (Viterbi) decides a frame 40 frames (0.4 s) on.
#: Less than the 750 ms of silence that end an utterance, so the audio is there when the
#: end is known.
VOICE_REACH = 0.5
#: How much audio past the decision time the features need: the after window's last
#: energy frame, the 10 ms from the decision time on (as offline).
LOOKAHEAD = FRAME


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


def _start(end: float, window: float, lead: float) -> float:
    """Where an utterance's descriptors begin: ``lead`` before its before window, on the
    offline frames' grid."""
    return max(0.0, np.floor((end - window - lead) / FRAME) * FRAME)


def voice_at(buffer: AudioBuffer, speaker: int, end: float, window: float = acoustics.WINDOW,
             lead: float = LEAD, reach: float = VOICE_REACH):
    """openSMILE's descriptors (:func:`topicutils.extraction.acoustics.voice_descriptors`)
    of an utterance of ``speaker`` ending at ``end``, from ``lead`` before its window to
    ``reach`` past its end: what the acoustic features read but the energy, computed once
    the end is known, before the decision is due."""
    start = _start(end, window, lead)
    return acoustics.voice_descriptors(buffer.read(speaker, start, end + reach), buffer.rate, start)


class VoiceWorker:
    """:func:`voice_at` in a thread of its own: the audio is read from the buffer in the
    caller's thread, openSMILE runs in the worker's (it releases the interpreter while it
    runs), so the call that hears an utterance end returns without waiting for it. On a
    robot the stream's thread is idle between chunks, and openSMILE runs then."""

    def __init__(self):
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="opensmile")

    def submit(self, buffer: AudioBuffer, speaker: int, end: float, window: float = acoustics.WINDOW,
               lead: float = LEAD, reach: float = VOICE_REACH) -> Future:
        """Start :func:`voice_at` of an utterance of ``speaker`` ending at ``end``; its
        descriptors are the future's result."""
        start = _start(end, window, lead)
        return self._pool.submit(acoustics.voice_descriptors, buffer.read(speaker, start, end + reach), buffer.rate,
                                 start)

    def close(self) -> None:
        """Wait for the descriptors being computed, and end the thread."""
        self._pool.shutdown(wait=True)


def features_at(buffer: AudioBuffer, speaker: int, end: float, delay: float = 2.0,
                window: float = acoustics.WINDOW, lead: float = LEAD, voice=None) -> dict[str, float]:
    """The dataset's acoustic columns (but ``acoustic_duration``) of an utterance of
    ``speaker`` ending at ``end``, at its decision ``delay`` seconds later: the before
    window whole, the after window as far as ``delay``. ``voice``: its :func:`voice_at`,
    if computed already. The audio must reach :data:`LOOKAHEAD` past the decision time."""
    start = _start(end, window, lead)
    if voice is None:
        voice = voice_at(buffer, speaker, end, window, lead)
    signal = buffer.read(speaker, start, end + delay + LOOKAHEAD)
    frames = acoustics.descriptor_arrays(voice, signal, buffer.rate, start, frames=round((end + delay - start) / FRAME))
    return acoustics.utterance_features(frames, end, window)
