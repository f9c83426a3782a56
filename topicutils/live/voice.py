"""Voice activity as the audio arrives: the offline extraction's rules, one frame at a time.

:mod:`topicutils.extraction.voice` finds utterances in a finished recording: a 10 ms frame
is voiced where its log energy exceeds the channel's noise floor by a margin, crosstalk
goes to the loudest channel, and voiced runs closer than 750 ms are one utterance. A robot
has the audio in chunks instead. :class:`StreamingVoiceActivity` takes each channel's
chunks (any size, each with the time of its first sample), cuts them into the same frames,
and decides a frame once every channel has it, with the same rules. What it cannot have
live is the whole recording's noise floor (its 10th percentile of the log energy): it uses
the 10th percentile of the channel's frames so far, over the last ``history`` seconds,
refreshed every ``refresh`` seconds. An utterance is known to have ended once the
silence after it reaches 750 ms; it is then emitted with its start and end times. Samples
that were not heard (NaN: a gap in the stream) make unvoiced frames that the floor leaves out.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from topicutils.extraction.voice import ENERGY_FLOOR, FRAME, MIN_SILENCE


class RunningPercentile:
    """A percentile of the last ``size`` values pushed (NaN values are not counted, as
    :func:`numpy.nanpercentile` leaves them out), kept sorted as they come and go: a push
    and a read cost a few microseconds, where ``np.percentile`` of a 5-minute history of
    frames partitions 30,000 of them at every read. The value is numpy's (its default, linear
    interpolation, Hyndman and Fan's type 7), to the last bit."""

    def __init__(self, size: int, q: float = 10.0):
        from sortedcontainers import SortedList

        self.size, self.q = int(size), float(q)
        self._ring = np.full(self.size, np.nan)
        self._sorted = SortedList()
        self._pushed = 0

    def push(self, value: float) -> None:
        """Add the newest value; the oldest leaves once ``size`` have come."""
        slot = self._pushed % self.size
        leaving = self._ring[slot]
        if leaving == leaving:  # not NaN
            self._sorted.remove(leaving)
        value = float(value)
        self._ring[slot] = value
        if value == value:
            self._sorted.add(value)
        self._pushed += 1

    def value(self) -> float:
        """The percentile of the values held (NaN if none is a number)."""
        n = len(self._sorted)
        if not n:
            return np.nan
        at = (n - 1) * (self.q / 100)  # numpy's virtual index and its weight, in the same float steps
        below = int(np.floor(at))
        above = min(below + 1, n - 1)
        weight = at - below
        a, b = self._sorted[below], self._sorted[above]
        return b - (b - a) * (1 - weight) if weight >= 0.5 else a + (b - a) * weight


@dataclass(frozen=True)
class Utterance:
    """An utterance found in the stream: its speaker (the channel) and times (seconds on
    the audio's clock); ``known`` is when the stream knew it had ended."""

    speaker: int
    start: float
    end: float
    known: float


class StreamingVoiceActivity:
    """Utterances from audio chunks as they arrive (see the module's docstring):
    :meth:`feed` one channel's samples at a time; each call returns the utterances that
    the frames it completed have ended."""

    def __init__(self, n_channels: int, rate: int, *, margin: float = 2.3, overlap: float = 0.7,
                 min_silence: float = MIN_SILENCE, min_speech: float = 0.25, history: float = 300.0,
                 refresh: float = 0.1, frame: float = FRAME):
        if n_channels < 1 or rate <= 0:
            raise ValueError(f"a stream needs at least one channel and a sample rate > 0, not {n_channels} and {rate}")
        self.n_channels, self.rate, self.frame = n_channels, rate, frame
        self.size = max(round(frame * rate), 1)
        self.margin, self.overlap = margin, overlap
        self.min_silence, self.min_speech = min_silence, min_speech
        self._history = max(int(history / frame), 1)
        self._refresh = max(round(refresh / frame), 1)
        self._leftover = [np.zeros(0) for _ in range(n_channels)]
        self._energies = [deque() for _ in range(n_channels)]  # per channel, the frames not yet decided
        self._floors = [RunningPercentile(self._history) for _ in range(n_channels)]  # the frames so far
        self._floor = [np.nan] * n_channels
        self._decided = 0  # frames decided so far, per channel alike
        self._origin: float | None = None
        self._runs: list[list[int] | None] = [None] * n_channels  # per channel: [first, last] voiced frame

    def feed(self, channel: int, samples: np.ndarray, at: float | None = None) -> list[Utterance]:
        """Take the next samples of one channel (``at``: the time of their first sample,
        which must follow on from the previous chunk's); return the utterances now ended."""
        if not 0 <= channel < self.n_channels:
            raise ValueError(f"channel {channel} is not one of the stream's {self.n_channels}")
        if self._origin is None:
            self._origin = 0.0 if at is None else float(at)
        samples = np.concatenate([self._leftover[channel], np.asarray(samples, dtype=float).ravel()])
        whole = len(samples) // self.size
        frames = samples[: whole * self.size].reshape(whole, self.size)
        self._leftover[channel] = samples[whole * self.size:]
        energy = np.log(np.maximum(np.mean(frames ** 2, axis=1), np.exp(ENERGY_FLOOR)))
        self._energies[channel].extend(energy.tolist())
        return self._decide()

    @property
    def time(self) -> float:
        """How far the stream has been decided: the end of its last frame (seconds)."""
        return (self._origin or 0.0) + self._decided * self.frame

    def in_progress(self) -> list[tuple[int, float]]:
        """The utterances going on now, as ``(speaker, start)``: runs of voiced frames long
        enough to count as an utterance that have not ended."""
        return [(speaker, (self._origin or 0.0) + run[0] * self.frame) for speaker, run in enumerate(self._runs)
                if run is not None and (run[1] + 1 - run[0]) * self.frame >= self.min_speech]

    def close(self) -> list[Utterance]:
        """The stream has ended: the utterances still open end at their last voiced frame."""
        ended = []
        for speaker, run in enumerate(self._runs):
            if run is not None:
                ended += self._ended(speaker, run, known=self._decided - 1)
                self._runs[speaker] = None
        return sorted(ended, key=lambda u: (u.end, u.speaker))

    def _decide(self) -> list[Utterance]:
        """Decide every frame that all channels have, in order."""
        ready = min(len(e) for e in self._energies)
        ended = []
        for _ in range(ready):
            ended += self._frame([e.popleft() for e in self._energies])
        return ended

    def _frame(self, energy: list[float]) -> list[Utterance]:
        """Decide one frame, every channel's log energy in it given (Python floats: three
        channels' rules cost less so than as arrays, 100 times a second)."""
        k = self._decided
        for floor, value in zip(self._floors, energy):
            floor.push(value)
        if k % self._refresh == 0 or k < self._refresh:
            self._floor = [floor.value() for floor in self._floors]
        voiced = [e > f + self.margin for e, f in zip(energy, self._floor)]  # NaN, unheard or no floor yet: not
        loudest = max((e for e, v in zip(energy, voiced) if v), default=-np.inf)
        voiced = [v and e >= loudest - self.overlap for e, v in zip(energy, voiced)]
        self._decided += 1
        ended = []
        for speaker in range(self.n_channels):
            run = self._runs[speaker]
            if voiced[speaker]:
                if run is not None and (k - run[1] - 1) * self.frame < self.min_silence:
                    run[1] = k
                else:
                    if run is not None:
                        ended += self._ended(speaker, run, known=k)
                    self._runs[speaker] = [k, k]
            elif run is not None and (k - run[1]) * self.frame >= self.min_silence:
                ended += self._ended(speaker, run, known=k)
                self._runs[speaker] = None
        return ended

    def _ended(self, speaker: int, run: list[int], known: int) -> list[Utterance]:
        """The run as an utterance, if it is long enough to count as one (``known``: the
        frame that ended it)."""
        start, stop = run[0], run[1] + 1
        if (stop - start) * self.frame < self.min_speech:
            return []
        return [Utterance(speaker, self._origin + start * self.frame, self._origin + stop * self.frame,
                          self._origin + (known + 1) * self.frame)]  # known once frame ``known`` is whole
