"""A discussion heard as it goes: audio chunks and body frames in, events out.

:class:`LiveModerator` joins the live pieces to a trained moderator
(:class:`topicutils.robot.moderator.Moderator`): voice activity finds each utterance as the
audio arrives (:mod:`topicutils.live.voice`), and when its decision is due, ``delay``
seconds after its end, the acoustic and body features are computed from the buffered
audio and frames (:mod:`topicutils.live.acoustics`, :mod:`topicutils.live.body`), with
what the rule reads (the speech on the topic, the silence so far), and the moderator
decides. Each step returns the :class:`Event` s it brought about:

- ``utterance_started``, ``utterance_ended`` (with the speaker and the times);
- ``decision`` (the features, the moderator's class and probabilities, the rule's
  decision, the time it was due and the stream's time when it was made);
- ``error``, where a stream falters or a decision cannot be made from what was heard:
  nothing is decided from invented data, and the stream goes on.

Times are seconds on the audio's clock, from the stream's start. A decision waits for
the audio to reach :data:`topicutils.live.acoustics.LOOKAHEAD` past its due time (the
after window's last frame) and for the body frames up to the due time: for a frame later
than it (frames come in order of time, so every one up to it is in: a frame's bodies may
come in two pieces), or, sooner, for the body source to say that every frame before a
later time has come (:meth:`LiveModerator.body`'s ``until``, as :func:`play` does). openSMILE runs
on an utterance's audio when its end is known, in a thread of its own
(:class:`topicutils.live.acoustics.VoiceWorker`): neither the call that hears the end nor
the decision's waits for it, unless it is still running when the decision is due.

What it does when a stream falters, each with an ``error`` event that says so:

- **A gap in a channel's audio** (a chunk stamped later than where the channel's audio
  has come to, by more than :data:`CLOCK_TOLERANCE`): the gap is filled with samples
  marked unheard (NaN), so that the channels stay in step: voice activity hears nobody
  there, and its noise floor leaves them out. A decision whose speaker's audio window
  overlaps a gap is not made; one whose window another channel's gap overlaps names that
  channel (``unheard``). A chunk stamped earlier (it repeats audio already heard) loses
  its repeated samples.
- **A channel that stops** (it falls :data:`CHANNEL_PATIENCE` behind the furthest): it is
  unheard from where its audio stopped, a gap kept in step with the slowest channel still
  heard, so that the others' decisions go on. Its audio stamped within that gap comes too
  late and is dropped; once a chunk runs past the gap, the channel is heard again (an
  event says so).
- **Body frames late, out of order or missing**: a decision waits up to
  :data:`BODY_PATIENCE` past its due time for the frames to pass it, then is given up;
  frames are kept by their times, whatever order they come in; a decision whose window
  has no frame at all, or too few for a feature (a body not seen), is not made.
- **Clocks that drift**: body frames stamped more than :data:`DRIFT_TOLERANCE` ahead of
  the audio are reported (once, until the clocks agree again) and used at their own
  times. The streams must share one clock (Lab Streaming Layer's time correction gives
  one); the moderator cannot tell which of two drifting clocks is right.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from topicutils.data.state import DECISION_DELAY
from topicutils.extraction.acoustics import WINDOW, extractor
from topicutils.live import acoustics as live_acoustics
from topicutils.live import body as live_body
from topicutils.live.voice import StreamingVoiceActivity, Utterance
from topicutils.robot.moderator import Moderator, ModeratorError

#: How long past its due time a decision waits for body frames before it is given up.
BODY_PATIENCE = 0.5
#: How far (seconds) a chunk's time may be from where its channel's audio has come to
#: before the difference counts as a gap or a repeat: half an analysis frame.
CLOCK_TOLERANCE = 0.005
#: How far (seconds) a channel may fall behind the furthest one before it counts as stopped.
CHANNEL_PATIENCE = 1.0
#: How far (seconds) the body frames' times may run ahead of the audio before it is reported:
#: more than a chunk of audio (at most 1 s), which frames given first may lead by.
DRIFT_TOLERANCE = 1.5


@dataclass(frozen=True)
class Event:
    """Something the stream brought about: its ``kind``, the stream's time it was ``due``
    and the time it was ``made`` (seconds), and what it carries."""

    kind: str
    due: float
    made: float
    data: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"event": self.kind, "due": self.due, "made": self.made, **self.data}


class LiveModerator:
    """A moderator fed a discussion's streams (see the module's docstring): ``participants``
    are the ids, channel ``k`` is participant ``k``'s microphone, ``body_ids`` maps the
    body tracker's ids to channels (empty for a moderator that reads no body feature: it
    decides from the audio alone, without waiting for frames)."""

    def __init__(self, moderator: Moderator, participants, rate: int, body_ids: dict[int, int], *,
                 delay: float | None = None, robot=(0.0, 0.0, 0.3), audio_seconds: float = 30.0,
                 body_seconds: float = 30.0, **detector):
        self.moderator, self.participants = moderator, [str(p) for p in participants]
        if delay is None:  # the moderator's own, where it reads the state; else the paper's
            delay = moderator.delay if moderator.delay is not None else DECISION_DELAY
        self.delay = float(delay)
        self.body_ids, self.robot = {int(k): int(v) for k, v in body_ids.items()}, robot
        #: Whether the moderator reads body features: one that reads only the audio (and the
        #: state) decides without body frames, and does not wait for them.
        self.needs_body = any(name.startswith("kinect_") for name in moderator.features)
        n = len(self.participants)
        self.voice = StreamingVoiceActivity(n, rate, **detector)
        self.audio_buffer = live_acoustics.AudioBuffer(n, rate, audio_seconds)
        self.body_buffer = live_body.BodyBuffer(body_seconds)
        self._samples = np.zeros(n, dtype=np.int64)  # samples of audio per channel
        self._written = np.zeros(n)  # the same in seconds (counted in samples: no sum of rounded chunks)
        self._recent: deque[Utterance] = deque(maxlen=64)  # the ended utterances the windows may need
        self._pending: deque[tuple[Utterance, float, object]] = deque()  # to decide: utterance, speech on topic, voice
        self._started: set[tuple[int, float]] = set()
        self._speech = 0.0  # on the current topic
        self._gaps: deque[tuple[int, float, float]] = deque()  # (channel, start, stop) filled with silence
        self._stopped: dict[int, float] = {}  # channel: where its audio stopped
        self._drifting = False
        self._voices = live_acoustics.VoiceWorker()
        moderator.start(self.participants)
        extractor()  # built now, not when the first utterance ends

    # -- the streams ---------------------------------------------------------------
    def audio(self, channel: int, samples, at: float | None = None) -> list[Event]:
        """Take one channel's next samples (``at``: the time of the first, seconds since the
        stream's start; None: they follow on from the last); return the events they
        brought about."""
        if not 0 <= channel < len(self.participants):
            raise ValueError(f"channel {channel} is not one of the stream's {len(self.participants)}")
        samples, events = np.asarray(samples, dtype=float).ravel(), []
        heard = self._written[channel]
        if at is not None and at > heard + CLOCK_TOLERANCE:
            events += self._fill(channel, at, f"channel {channel}'s audio skips from {heard:.3f} s to {at:.3f} s")
        elif at is not None and at < heard - CLOCK_TOLERANCE:
            repeated = min(round((heard - at) * self.voice.rate), len(samples))
            samples = samples[repeated:]
            events.append(self._error(at, {"channel": channel}, f"channel {channel}'s chunk at {at:.3f} s repeats "
                                      f"audio it has had to {heard:.3f} s: its first {repeated} samples dropped"))
            at = heard
        if channel in self._stopped and len(samples):
            del self._stopped[channel]
            events.append(self._error(self._written[channel], {"channel": channel}, f"channel {channel} is heard again"))
        events += self._write(channel, samples)
        events += self._fill_stopped()
        events += self._started_now()
        return events + self._decide()

    def body(self, frames, until: float | None = None) -> list[Event]:
        """Take body-tracking frames (rows as :func:`topicutils.extraction.body.joints_from_export`
        gives them); return the events they brought about. ``until``: every frame stamped
        before this time has now come (the tracker's own frame count says so, even of frames
        with no body): a decision due before it need not wait for a later frame."""
        self.body_buffer.write(frames, until)
        events = []
        ahead = self.body_buffer.latest - self._written.max()
        if ahead > DRIFT_TOLERANCE and not self._drifting:
            events.append(self._error(self.body_buffer.latest, {},
                                      f"the body frames run {ahead:.2f} s ahead of the audio: the streams' clocks "
                                      "differ (give both one clock); their frames are used at their own times"))
        self._drifting = ahead > DRIFT_TOLERANCE
        return events + self._decide()

    def new_topic(self) -> None:
        """The robot has changed the topic: the speech on it starts from 0."""
        self._speech = 0.0
        self.moderator.new_topic()

    def follow_up(self) -> None:
        """The robot has asked a follow-up question."""
        self.moderator.follow_up()

    def close(self) -> list[Event]:
        """The streams have ended: the utterances still going on end, the decisions whose
        audio has come are made, and the others are said not to be."""
        events = []
        for utterance in self.voice.close():
            events += self._ended(utterance)
        events += self._decide()
        while self._pending:
            utterance, _, _ = self._pending.popleft()
            events.append(self._error(utterance.end + self.delay, {"speaker": utterance.speaker, "end": utterance.end},
                                      "the stream ended before the decision was due: not decided"))
        self._voices.close()
        return events

    # -- inside --------------------------------------------------------------------
    @property
    def now(self) -> float:
        """The stream's time: how far every channel's audio has come."""
        return float(self._written.min())

    def _error(self, due: float, data: dict, error: str) -> Event:
        return Event("error", float(due), self.now, data | {"error": error})

    def _write(self, channel: int, samples: np.ndarray) -> list[Event]:
        self.audio_buffer.write(channel, samples)
        self._samples[channel] += len(samples)
        self._written[channel] = self._samples[channel] / self.voice.rate
        events = []
        for utterance in self.voice.feed(channel, samples):
            events += self._ended(utterance)
        return events

    def _fill(self, channel: int, until: float, why: str) -> list[Event]:
        """Fill ``channel`` with unheard samples (NaN) from where its audio has come to ``until``."""
        start = float(self._written[channel])
        missing = round((until - start) * self.voice.rate)
        if missing <= 0:
            return []
        if self._gaps and self._gaps[-1][0] == channel and abs(self._gaps[-1][2] - start) < 1e-9:
            self._gaps[-1] = (channel, self._gaps[-1][1], start + missing / self.voice.rate)  # it goes on
        else:
            self._gaps.append((channel, start, start + missing / self.voice.rate))
        while self._gaps and self._gaps[0][2] < self.now - self.audio_buffer.capacity / self.voice.rate:
            self._gaps.popleft()
        events = [self._error(start, {"channel": channel}, f"{why}: the gap is unheard")] if why else []
        return events + self._write(channel, np.full(missing, np.nan))

    def _fill_stopped(self) -> list[Event]:
        """Take a channel that has fallen :data:`CHANNEL_PATIENCE` behind the furthest as
        stopped, and keep every stopped channel unheard up to the slowest one still heard."""
        furthest, events = float(self._written.max()), []
        for channel in range(len(self.participants)):
            if channel not in self._stopped and furthest - self._written[channel] > CHANNEL_PATIENCE:
                self._stopped[channel] = float(self._written[channel])
                events.append(self._error(self._written[channel], {"channel": channel},
                                          f"channel {channel} has sent no audio since {self._written[channel]:.2f} s, "
                                          f"the others have reached {furthest:.2f} s: unheard until it comes back"))
        heard = [self._written[c] for c in range(len(self.participants)) if c not in self._stopped]
        for channel in self._stopped:
            events += self._fill(channel, min(heard, default=furthest), "")
        return events

    def _unheard(self, start: float, stop: float) -> list[int]:
        """The channels with a gap between ``start`` and ``stop`` (seconds)."""
        return sorted({c for c, a, b in self._gaps if a < stop and b > start})

    def _started_now(self) -> list[Event]:
        events = []
        for speaker, start in self.voice.in_progress():
            if (speaker, start) not in self._started:
                self._started.add((speaker, start))
                events.append(Event("utterance_started", start, self.now, {"speaker": speaker}))
        return events

    def _ended(self, utterance: Utterance) -> list[Event]:
        self._started.discard((utterance.speaker, utterance.start))
        self._speech += utterance.end - utterance.start
        self._recent.append(utterance)
        self._pending.append((utterance, self._speech, self._voice(utterance)))
        return [Event("utterance_ended", utterance.end, self.now,
                      {"speaker": utterance.speaker, "start": utterance.start, "end": utterance.end})]

    def _decide(self) -> list[Event]:
        events = []
        while self._pending:
            utterance, speech, voice = self._pending[0]
            due = utterance.end + self.delay
            if self._samples.min() < round((due + live_acoustics.LOOKAHEAD) * self.voice.rate):
                break  # its audio is not all in (counted in samples, as the buffer reads it: no float's last bit waits a chunk)
            if self.needs_body and not self.body_buffer.reaches(due):
                if self.now < due + BODY_PATIENCE:
                    break
                self._pending.popleft()
                events.append(Event("error", due, self.now, {"speaker": utterance.speaker, "end": utterance.end,
                                                             "error": "no body frames reached the decision time: "
                                                                      "not decided"}))
                continue
            self._pending.popleft()
            where = {"speaker": utterance.speaker, "end": utterance.end}
            window = utterance.end - WINDOW - live_acoustics.LEAD
            if utterance.speaker in self._unheard(window, due + live_acoustics.LOOKAHEAD):
                events.append(self._error(due, where, f"channel {utterance.speaker}'s audio has a gap in the "
                                                      "utterance's window: not decided"))
            elif self.needs_body and not len(self.body_buffer.read(utterance.end - WINDOW, due)["time"]):
                events.append(self._error(due, where, "no body frames in the utterance's window: not decided"))
            else:
                try:
                    events.append(self._decision(utterance, speech, voice, due))
                except ModeratorError as error:  # a feature missing: frames of only some bodies came
                    events.append(self._error(due, where, f"{error}: not decided"))
        return events

    def _silence(self, utterance: Utterance) -> float:
        """The silence after ``utterance`` so far, as the dataset counts a pause (to the
        start of the utterance that ends next), capped at the delay."""
        later = [u.start for u in self._recent if u.end > utterance.end]
        later += [start for _, start in self.voice.in_progress()]
        starts = [s for s in later if s < utterance.end + self.delay]
        return min(min(starts) - utterance.end, self.delay) if starts else self.delay

    def _voice(self, utterance: Utterance):
        """openSMILE's descriptors of the utterance (:func:`topicutils.live.acoustics.voice_at`),
        started now that its end is known, so that its decision need not wait for them (a
        future); None if its speaker's audio has a gap there (its decision will say so) or
        does not reach so far yet (the stream has ended: it is computed at the decision, if
        one is made)."""
        start, reach = utterance.end - WINDOW - live_acoustics.LEAD, utterance.end + live_acoustics.VOICE_REACH
        if self._written[utterance.speaker] < reach or utterance.speaker in self._unheard(start, reach):
            return None
        return self._voices.submit(self.audio_buffer, utterance.speaker, utterance.end)

    def _decision(self, utterance: Utterance, speech: float, voice, due: float) -> Event:
        known = [(u.speaker, u.start, u.end) for u in self._recent]
        known += [(speaker, start, np.inf) for speaker, start in self.voice.in_progress()]
        speaker_of = live_body.speaker_at(known, due)
        features = live_acoustics.features_at(self.audio_buffer, utterance.speaker, utterance.end, self.delay,
                                              voice=None if voice is None else voice.result())
        if self.needs_body:
            features |= live_body.features_at(self.body_buffer, self.body_ids, speaker_of, utterance.speaker,
                                              utterance.end, self.delay, robot=self.robot)
        row = features | {"acoustic_duration": utterance.end - utterance.start,
                          "participant": self.participants[utterance.speaker], "amount_speech": speech,
                          "duration_pause": self._silence(utterance), "start_0": utterance.start,
                          "end_0": utterance.end}
        decision = self.moderator.decide(row)
        unheard = self._unheard(utterance.end - WINDOW, due)
        return Event("decision", due, self.now, {"speaker": utterance.speaker, "start": utterance.start,
                                                 "end": utterance.end, **decision.as_dict(), "unheard": unheard,
                                                 "features": row})


def open_folder(folder, moderator: Moderator) -> tuple[LiveModerator, np.ndarray, int, pd.DataFrame]:
    """A recording folder (:func:`topicutils.extraction.extract.read_recording`) made ready
    to play as a live stream: a :class:`LiveModerator` of ``moderator`` for its
    participants, and its channels, sample rate and body frames."""
    from topicutils.extraction.extract import read_recording

    recording = read_recording(folder)
    name = recording.folder.name
    live = LiveModerator(moderator, [f"{name}/{k}" for k in range(len(recording.channels))], recording.rate,
                         recording.body_ids(), robot=recording.robot)
    return live, recording.channels, recording.rate, recording.joints


def play(live: LiveModerator, channels: np.ndarray, rate: int, joints: pd.DataFrame, chunk: float = 0.1,
         realtime: bool = False):
    """Feed a recording to ``live`` in chunks of ``chunk`` seconds (each chunk's body
    frames, said to be every one up to the chunk's end, then its audio, channel by
    channel), as fast as it goes or at the recording's pace (``realtime``: each chunk once
    its last sample is due); yield, per chunk, the events it brought about and the wall
    seconds the calls that took it lasted. The stream is left open (:meth:`LiveModerator.close`)."""
    import time

    from topicutils.extraction.voice import RecordingError

    if not 0.01 <= chunk <= 1.0:
        raise RecordingError(f"a chunk of {chunk} s: give one from 0.01 to 1 s")
    size, began = max(int(chunk * rate), 1), time.monotonic()
    for at in range(0, channels.shape[1], size):
        if realtime:
            time.sleep(max(0.0, began + (at + size) / rate - time.monotonic()))
        started = time.perf_counter()
        events = live.body(live_body.frames_with(joints, at, size, rate), until=(at + size) / rate)
        for k, signal in enumerate(channels):
            events += live.audio(k, signal[at:at + size], at / rate)
        yield events, time.perf_counter() - started


def stream_folder(folder, moderator: Moderator, chunk: float = 0.1, realtime: bool = False):
    """A recording folder (:func:`open_folder`) played to a :class:`LiveModerator` as a
    live stream (:func:`play`); yields the events, those of its end too."""
    live, channels, rate, joints = open_folder(folder, moderator)
    for events, _ in play(live, channels, rate, joints, chunk, realtime):
        yield from events
    yield from live.close()
