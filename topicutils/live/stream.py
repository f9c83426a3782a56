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
- ``error``, where a decision cannot be made from what was heard (the body frames did not
  come): nothing is decided from invented data, and the stream goes on.

Times are seconds on the audio's clock, from the stream's start. A decision waits for
the audio to reach :data:`topicutils.live.acoustics.LOOKAHEAD` past its due time (the
descriptors' last frames) and for the body frames to reach the due time.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from topicutils.data.state import DECISION_DELAY
from topicutils.extraction import body
from topicutils.live import acoustics as live_acoustics
from topicutils.live import body as live_body
from topicutils.live.voice import StreamingVoiceActivity, Utterance
from topicutils.robot.moderator import Moderator

#: How long past its due time a decision waits for body frames before it is given up.
BODY_PATIENCE = 0.5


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
    body tracker's ids to channels."""

    def __init__(self, moderator: Moderator, participants, rate: int, body_ids: dict[int, int], *,
                 delay: float | None = None, robot=(0.0, 0.0, 0.3), audio_seconds: float = 30.0,
                 body_seconds: float = 30.0, **detector):
        self.moderator, self.participants = moderator, [str(p) for p in participants]
        if delay is None:  # the moderator's own, where it reads the state; else the paper's
            delay = moderator.delay if moderator.delay is not None else DECISION_DELAY
        self.delay = float(delay)
        self.body_ids, self.robot = {int(k): int(v) for k, v in body_ids.items()}, robot
        n = len(self.participants)
        self.voice = StreamingVoiceActivity(n, rate, **detector)
        self.audio_buffer = live_acoustics.AudioBuffer(n, rate, audio_seconds)
        self.body_buffer = live_body.BodyBuffer(body_seconds)
        self._written = np.zeros(n)  # seconds of audio per channel
        self._recent: deque[Utterance] = deque(maxlen=64)  # the ended utterances the windows may need
        self._pending: deque[tuple[Utterance, float]] = deque()  # decisions to make: utterance, speech on topic
        self._started: set[tuple[int, float]] = set()
        self._speech = 0.0  # on the current topic
        moderator.start(self.participants)

    # -- the streams ---------------------------------------------------------------
    def audio(self, channel: int, samples, at: float | None = None) -> list[Event]:
        """Take one channel's next samples; return the events they brought about."""
        samples = np.asarray(samples, dtype=float).ravel()
        self.audio_buffer.write(channel, samples)
        self._written[channel] += len(samples) / self.voice.rate
        events = []
        for utterance in self.voice.feed(channel, samples, at):
            events += self._ended(utterance)
        events += self._started_now()
        return events + self._decide()

    def body(self, frames) -> list[Event]:
        """Take body-tracking frames (rows as :func:`topicutils.extraction.body.joints_from_export`
        gives them); return the decisions they let be made."""
        self.body_buffer.write(frames)
        return self._decide()

    def new_topic(self) -> None:
        """The robot has changed the topic: the speech on it starts from 0."""
        self._speech = 0.0
        self.moderator.new_topic()

    def follow_up(self) -> None:
        """The robot has asked a follow-up question."""
        self.moderator.follow_up()

    def close(self) -> list[Event]:
        """The streams have ended: the utterances still going on end, and the decisions
        whose audio has come are made."""
        events = []
        for utterance in self.voice.close():
            events += self._ended(utterance)
        return events + self._decide()

    # -- inside --------------------------------------------------------------------
    @property
    def now(self) -> float:
        """The stream's time: how far every channel's audio has come."""
        return float(self._written.min())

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
        self._pending.append((utterance, self._speech))
        return [Event("utterance_ended", utterance.end, self.now,
                      {"speaker": utterance.speaker, "start": utterance.start, "end": utterance.end})]

    def _decide(self) -> list[Event]:
        events = []
        while self._pending:
            utterance, speech = self._pending[0]
            due = utterance.end + self.delay
            if self.now < due + live_acoustics.LOOKAHEAD:
                break
            if self.body_buffer.latest < due - 1 / 30:
                if self.now < due + BODY_PATIENCE:
                    break
                self._pending.popleft()
                events.append(Event("error", due, self.now, {"speaker": utterance.speaker, "end": utterance.end,
                                                             "error": "no body frames reached the decision time: "
                                                                      "not decided"}))
                continue
            self._pending.popleft()
            events.append(self._decision(utterance, speech, due))
        return events

    def _silence(self, utterance: Utterance) -> float:
        """The silence after ``utterance`` so far, as the dataset counts a pause (to the
        start of the utterance that ends next), capped at the delay."""
        later = [u.start for u in self._recent if u.end > utterance.end]
        later += [start for _, start in self.voice.in_progress()]
        starts = [s for s in later if s < utterance.end + self.delay]
        return min(min(starts) - utterance.end, self.delay) if starts else self.delay

    def _decision(self, utterance: Utterance, speech: float, due: float) -> Event:
        known = [(u.speaker, u.start, u.end) for u in self._recent]
        known += [(speaker, start, np.inf) for speaker, start in self.voice.in_progress()]
        speaker_of = live_body.speaker_at(known, due)
        features = live_acoustics.features_at(self.audio_buffer, utterance.speaker, utterance.end, self.delay)
        features |= live_body.features_at(self.body_buffer, self.body_ids, speaker_of, utterance.speaker,
                                          utterance.end, self.delay, robot=self.robot)
        row = features | {"acoustic_duration": utterance.end - utterance.start,
                          "participant": self.participants[utterance.speaker], "amount_speech": speech,
                          "duration_pause": self._silence(utterance), "start_0": utterance.start,
                          "end_0": utterance.end}
        decision = self.moderator.decide(row)
        return Event("decision", due, self.now, {"speaker": utterance.speaker, "start": utterance.start,
                                                 "end": utterance.end, **decision.as_dict(), "features": row})


def stream_folder(folder, moderator: Moderator, chunk: float = 0.1, realtime: bool = False):
    """A recording folder (as :func:`topicutils.extraction.extract.extract_folder` reads it)
    played to a :class:`LiveModerator` as a live stream, in chunks of ``chunk`` seconds: as
    fast as it goes, or at the recording's pace (``realtime``). Yields the events."""
    import json
    import time
    from pathlib import Path

    from topicutils.extraction.voice import RecordingError, read_channels

    folder = Path(folder)
    waves = [folder / "audio.wav"] if (folder / "audio.wav").is_file() else sorted(folder.glob("*.wav"))
    if not waves or not (folder / "body.json").is_file():
        raise RecordingError(f"{folder}: a live source needs its .wav files and body.json (see `extract`)")
    if not 0.01 <= chunk <= 1.0:
        raise RecordingError(f"a chunk of {chunk} s: give one from 0.01 to 1 s")
    meta = json.loads((folder / "session.json").read_text()) if (folder / "session.json").is_file() else {}
    channels, rate = read_channels(waves)
    joints = body.read_body_tracking(folder / "body.json")
    ids = meta.get("body_ids") or body.match_bodies(joints, len(channels))
    live = LiveModerator(moderator, [f"{folder.name}/{k}" for k in range(len(channels))], rate, ids,
                         robot=tuple(meta.get("robot", (0.0, 0.0, 0.3))))
    size, began = max(int(chunk * rate), 1), time.monotonic()
    for at in range(0, channels.shape[1], size):
        t = at / rate
        if realtime:
            time.sleep(max(0.0, began + t - time.monotonic()))
        yield from live.body(joints[(joints["time"] >= t) & (joints["time"] < t + chunk)])
        for k, signal in enumerate(channels):
            yield from live.audio(k, signal[at:at + size], t)
    yield from live.close()
