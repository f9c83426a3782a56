"""The body features of an utterance as the robot has them at its decision, from a bounded
buffer of the recent body-tracking frames.

Offline (:mod:`topicutils.extraction.body`), the per-frame signals (the chest and hands
relative to the pelvis and chest, and where each head looks) are computed over the whole
export, then averaged over the 2 s before and after an utterance's end. Where a head looks
depends on who speaks at that frame, which the offline extraction reads from every
utterance of the recording. Live, :class:`BodyBuffer` keeps the last ``seconds`` of frames
and :func:`features_at` computes the same signals on the frames from ``lead`` before the
window to the decision time, with who spoke at each frame as the stream knows it then (the
utterances that have ended, and those still going on).
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pandas as pd

from topicutils.extraction import body

#: How far before the features' window the signals begin (a head's nearest frame of another's).
LEAD = 0.5
#: How many batches of frames :class:`BodyBuffer` keeps apart before it joins them into one.
JOIN_EVERY = 32
#: The columns :class:`BodyBuffer` keeps of the frames it is given: what the features read.
COLUMNS = ("time", "body_id", *body.COORDINATES)


class BodyBuffer:
    """The last ``seconds`` of body-tracking frames: rows of
    :func:`topicutils.extraction.body.joints_from_export` (``time``, ``body_id``, the joints),
    kept as arrays of the :data:`COLUMNS` the features read. They are kept as the batches
    they came in, every :data:`JOIN_EVERY` of them joined into one, and a joined batch is
    let go once all its frames are older than ``seconds`` before the newest: a write costs
    the same however full the buffer is, and a read joins a few arrays, not one per chunk
    of audio. ``complete``: the time before which every frame has come, as the tracker
    says (:meth:`write`'s ``until``), or −inf."""

    def __init__(self, seconds: float = 30.0):
        self.seconds = seconds
        self._parts: deque[tuple[float, float, np.ndarray]] = deque()  # (first, last time, rows × COLUMNS)
        self.latest = -np.inf  # the newest frame's time
        self.complete = -np.inf
        self._unjoined = 0  # batches at the end, as they came
        self._columns, self._where = None, None  # the last table's columns, and where COLUMNS are in them

    def _rows(self, frames: pd.DataFrame) -> np.ndarray:
        """The frames' :data:`COLUMNS` as one array (rows: frames)."""
        if not frames.columns.equals(self._columns):  # a source's frames share one set of columns, mostly
            where = frames.columns.get_indexer(list(COLUMNS))
            if (where < 0).any():
                missing = [c for c, w in zip(COLUMNS, where) if w < 0]
                raise ValueError(f"body frames lack the columns {missing}: give the rows of "
                                 "topicutils.extraction.body.joints_from_export")
            self._columns, self._where = frames.columns, where
        try:
            return frames.to_numpy(dtype=float)[:, self._where]
        except (TypeError, ValueError):
            wrong = [c for c in frames.columns if not pd.api.types.is_numeric_dtype(frames[c])]
            raise ValueError(f"body frames with columns {wrong} that are not numbers: give only the rows' "
                             "time, body_id and joints") from None

    def write(self, frames: pd.DataFrame, until: float | None = None) -> None:
        """Add frames (any order within them; the buffer keeps them by time). ``until``:
        every frame stamped before it has now come (the tracker's frames may hold no body,
        and give no row)."""
        if until is not None:
            self.complete = max(self.complete, float(until))
        if len(frames):
            rows = self._rows(frames)
            first, last = float(rows[:, 0].min()), float(rows[:, 0].max())
            self._parts.append((first, last, rows))
            self.latest = max(self.latest, last)
            while self._parts and self._parts[0][1] <= self.latest - self.seconds:
                self._parts.popleft()
            self._unjoined = min(self._unjoined + 1, len(self._parts))  # those let go were the oldest
            if self._unjoined == JOIN_EVERY:  # the latest batches, as one
                recent = [self._parts.pop() for _ in range(JOIN_EVERY)][::-1]
                joined = np.concatenate([part for _, _, part in recent])
                self._parts.append((min(first for first, _, _ in recent), max(last for _, last, _ in recent), joined))
                self._unjoined = 0

    def reaches(self, time: float) -> bool:
        """Whether every frame up to ``time`` is in: a later one has come (frames come in
        order of time), or the tracker has said so (:meth:`write`'s ``until``)."""
        return self.latest > time or self.complete > time

    def read(self, start: float, stop: float) -> dict[str, np.ndarray]:
        """The frames from ``start`` to ``stop`` (seconds), by time, as an array per
        column of :data:`COLUMNS`; an error if the buffer no longer reaches back to ``start``."""
        if self.latest - self.seconds > start:
            raise ValueError(f"the body frames from {start:.2f} s are no longer in the buffer (it keeps "
                             f"{self.seconds:g} s back from {self.latest:.2f} s): the decision comes too late")
        parts = [rows if start <= first and last <= stop else rows[(rows[:, 0] >= start) & (rows[:, 0] <= stop)]
                 for first, last, rows in self._parts if first <= stop and last >= start]
        rows = np.concatenate(parts) if parts else np.empty((0, len(COLUMNS)))
        rows = rows[np.argsort(rows[:, 0], kind="stable")]
        return dict(zip(COLUMNS, rows.T))


def frames_with(joints: pd.DataFrame, at: int, size: int, rate: int) -> pd.DataFrame:
    """The body frames that come with audio samples ``at`` to ``at + size`` of a recording
    played in chunks: those from the first sample's time to the next chunk's, so that each
    frame comes with one chunk only (a bound of ``at / rate + chunk`` may not be the next
    chunk's to the last bit, and a frame on it would come twice)."""
    times = joints["time"]
    return joints[(times >= at / rate) & (times < (at + size) / rate)]


def speaker_at(utterances, now: float):
    """``speaker_of(times)`` as the stream knows it at ``now``: the speaker of the
    utterance in progress at each time, from ``(speaker, start, end)`` triples (an
    utterance still going on ends at ``now``); −1 where nobody speaks."""
    spans = np.array([(s, a, min(b, now)) for s, a, b in utterances], dtype=float).reshape(-1, 3)

    def speaker_of(times):
        times = np.asarray(times, dtype=float)[:, None]
        inside = (times >= spans[None, :, 1]) & (times <= spans[None, :, 2])
        return np.where(inside.any(axis=1), spans[np.argmax(inside, axis=1), 0].astype(int), -1)

    return speaker_of


def features_at(buffer: BodyBuffer, body_ids: dict[int, int], speaker_of, speaker: int, end: float,
                delay: float = 2.0, window: float = 2.0, lead: float = LEAD, robot=(0.0, 0.0, 0.3)) -> dict[str, float]:
    """The dataset's 72 Kinect columns of an utterance of ``speaker`` ending at ``end``, at
    its decision ``delay`` seconds later (the after window as far as ``delay``)."""
    frames = buffer.read(end - window - lead, end + delay)
    signals = body.signal_arrays(frames, body_ids, speaker_of, robot)
    return body.utterance_features(signals, speaker, end, window)
