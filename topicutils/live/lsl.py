"""Lab Streaming Layer: a discussion's audio and body streams in, the moderator's events out.

LSL is how HRI and psychophysiology labs put their devices on one clock and record them
together (LabRecorder, XDF). :func:`lsl_stream` reads two LSL streams into a
:class:`topicutils.live.stream.LiveModerator` and yields its events; :class:`EventOutlet`
publishes them as an LSL stream of their own, beside the others, so they are recorded on
the same clock. :func:`play_folder` publishes a recording folder (as ``extract`` reads it)
as the two input streams: to try a set-up without a microphone or a camera, and for the tests.

The streams, by their LSL type:

- **audio** (type ``Audio``): one stream, a channel per participant (channel ``k`` is
  participant ``k``'s microphone), samples as float32 in [−1, 1], its nominal rate the
  sample rate;
- **body** (type ``Mocap``): one sample per body and frame, its channels
  :data:`BODY_CHANNELS` (``body_id``, then each joint the features use, in metres, in the
  camera's axes, as the Body Tracking SDK's export has them). Which body is which
  participant is in the stream's description (``<participants><participant>`` with
  ``<body_id>`` and ``<channel>``), or given by the caller;
- **events** (type ``Markers``): one string channel at an irregular rate; each event is
  a JSON object (:meth:`topicutils.live.stream.Event.as_dict`), stamped with the LSL
  time it was due.

Times: the discussion's clock starts at the audio's first sample. Audio and body must be
on one clock, which the moderator needs: streams sent from one host are stamped on its
clock already, and are taken as they are; from two hosts, the body's stamps are moved to
the audio host's clock by the difference of LSL's time corrections (each within a
fraction of a millisecond, so a body frame within that of a window's edge may fall either
side of it). The events' stamps are on this machine's clock. Played faster than real
time, the audio is fed no further than the body frames have come, waiting up to
``patience`` seconds for them; if none come in that time, the audio goes on without
waiting until they come again (the moderator reports the decisions they were missing for).
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from topicutils.extraction import body
from topicutils.extraction.voice import RecordingError
from topicutils.live.body import frames_with
from topicutils.live.serve import json_line

AUDIO_TYPE, BODY_TYPE, EVENTS_TYPE = "Audio", "Mocap", "Markers"
#: The body stream's channels: the tracker's body id, then the joints the features use.
BODY_CHANNELS = ("body_id",) + tuple(f"{joint}_{axis}" for joint in body.USED for axis in "xyz")


def _pylsl():
    try:
        import pylsl
    except ImportError as error:  # its wheel bundles liblsl; a build without it fails here too
        raise RecordingError(f"Lab Streaming Layer needs pylsl (pip install -r requirements.txt): {error}") from None
    return pylsl


def resolve(name: str, kind: str, timeout: float = 10.0):
    """The LSL stream called ``name`` of type ``kind`` (its info); an error naming the
    streams that are there if it is not found within ``timeout`` seconds."""
    pylsl = _pylsl()
    found = pylsl.resolve_bypred(f"name='{name}' and type='{kind}'", timeout=timeout)
    if not found:
        there = [f"{s.name()} ({s.type()})" for s in pylsl.resolve_streams(wait_time=1.0)]
        raise RecordingError(f"no LSL stream named {name!r} of type {kind!r} within {timeout:g} s; "
                             f"the network has {there or 'none'}")
    return found[0]


def body_ids_of(info) -> dict[int, int]:
    """The body id → participant map a body stream's description gives (empty if none)."""
    ids, node = {}, info.desc().child("participants").child("participant")
    while not node.empty():
        ids[int(node.child_value("body_id"))] = int(node.child_value("channel"))
        node = node.next_sibling("participant")
    return ids


def _checked_body_channels(info) -> None:
    labels = info.get_channel_labels()
    if labels is None or tuple(labels) != BODY_CHANNELS:
        raise RecordingError(f"LSL body stream {info.name()!r}: its channels are {labels}, expected "
                             f"{list(BODY_CHANNELS)} (see topicutils.live.lsl)")


def lsl_stream(moderator, audio: str, body_stream: str, *, outlet: EventOutlet | None = None,
               body_ids: dict[int, int] | None = None, participants=None, chunk: float = 0.1,
               patience: float = 0.5, idle: float = 5.0, timeout: float = 10.0, robot=(0.0, 0.0, 0.3)):
    """Read the LSL streams named ``audio`` and ``body_stream`` (see the module's
    docstring) into a :class:`topicutils.live.stream.LiveModerator` of ``moderator``, in
    chunks of up to ``chunk`` seconds; yield its events, and publish them on ``outlet``
    if one is given. The stream ends when the audio's source goes away or sends nothing
    for ``idle`` seconds. ``body_ids``: body id → participant, if the body stream's
    description does not say."""
    for origin, event in _events(moderator, audio, body_stream, body_ids, participants, chunk, patience, idle,
                                 timeout, robot):
        if outlet is not None:
            outlet.send(event.as_dict(), origin + event.due)
        yield event


def _events(moderator, audio, body_stream, body_ids, participants, chunk, patience, idle, timeout, robot):
    """:func:`lsl_stream`'s events, each with the LSL time of the discussion's start."""
    from topicutils.live.stream import LiveModerator

    pylsl = _pylsl()
    audio_info, body_info = resolve(audio, AUDIO_TYPE, timeout), resolve(body_stream, BODY_TYPE, timeout)
    audio_in = pylsl.StreamInlet(audio_info, max_chunklen=0, recover=False)
    body_in = pylsl.StreamInlet(body_info, recover=False)
    for inlet in (audio_in, body_in):
        inlet.open_stream(timeout=timeout)
    body_info = body_in.info(timeout=timeout)  # with its description (a resolved stream's info has none)
    _checked_body_channels(body_info)
    ids = body_ids or body_ids_of(body_info)
    if not ids:
        raise RecordingError(f"LSL body stream {body_stream!r} does not say which body is which participant: "
                             "give body_ids (the command's --body-ids)")
    one_clock = audio_info.hostname() == body_info.hostname()

    def body_to_audio() -> float:  # what to add to a body stamp to put it on the audio's clock
        return 0.0 if one_clock else body_in.time_correction(timeout) - audio_in.time_correction(timeout)

    n, rate = audio_info.channel_count(), round(audio_info.nominal_srate())
    participants = participants or [f"{audio}/{k}" for k in range(n)]
    live = LiveModerator(moderator, participants, rate, ids, robot=robot)
    origin, body_time, heard, stalled = None, -np.inf, time.monotonic(), False
    size = max(int(chunk * rate), 1)
    while True:
        try:
            samples, stamps = audio_in.pull_chunk(timeout=chunk, max_samples=size, as_numpy=True)
        except pylsl.util.LostError:
            break
        if not len(stamps):
            if time.monotonic() - heard > idle:
                break
            continue
        heard = time.monotonic()
        if origin is None:
            origin = float(stamps[0])
        here = origin + audio_in.time_correction(timeout)  # the discussion's start on this machine's clock
        at = round((float(stamps[0]) - origin) * rate) / rate
        end = at + len(stamps) / rate
        waited = time.monotonic()
        while True:  # the body frames up to this audio: waited for up to the patience, unless they have stalled
            frames, body_time = _pull_body(pylsl, body_in, origin - body_to_audio(), body_time)
            if len(frames):
                stalled = False
                # LSL keeps a stream's order: every frame stamped before the newest one's time is in
                yield from ((here, event) for event in live.body(frames, until=body_time))
                waited = time.monotonic()
            if body_time >= end or stalled:
                break
            if time.monotonic() - waited >= patience:
                stalled = True  # no more waiting until frames come again: the audio goes on, the moderator says what is missed
                break
        for k in range(n):
            yield from ((here, event) for event in live.audio(k, samples[:, k].astype(float), at))
    last = origin + audio_in.time_correction(timeout) if origin is not None else 0.0
    yield from ((last, event) for event in live.close())


def _pull_body(pylsl, inlet, origin: float, latest: float) -> tuple[pd.DataFrame, float]:
    """The next body frames the inlet has (waiting up to 10 ms for some; a few at a time,
    so that a stream played faster than real time is not read far ahead of its audio), as
    :func:`topicutils.extraction.body.joints_from_export` rows (``origin``: the discussion's
    start on the body stream's clock), and the newest frame's time."""
    try:
        values, stamps = inlet.pull_chunk(timeout=0.01, max_samples=32, as_numpy=True)
    except pylsl.util.LostError:
        return pd.DataFrame(columns=["time", *BODY_CHANNELS]), np.inf  # no more will come
    frames = pd.DataFrame(np.asarray(values, dtype=float).reshape(-1, len(BODY_CHANNELS)), columns=list(BODY_CHANNELS))
    frames.insert(0, "time", np.round(np.asarray(stamps) - origin, 6))  # to the microsecond, as the SDK's export
    frames["body_id"] = frames["body_id"].astype(int)
    return frames, max(latest, float(frames["time"].max())) if len(frames) else latest


class EventOutlet:
    """An LSL stream of the moderator's events (type ``Markers``, one JSON string per
    event, stamped with the LSL time it was due)."""

    def __init__(self, name: str = "topic-change", source_id: str = "topicutils-live"):
        pylsl = _pylsl()
        self.info = pylsl.StreamInfo(name, EVENTS_TYPE, 1, pylsl.IRREGULAR_RATE, pylsl.cf_string, source_id)
        self._outlet = pylsl.StreamOutlet(self.info)

    def send(self, message: dict, stamp: float) -> None:
        """Publish one event (JSON), stamped ``stamp`` (LSL time)."""
        self._outlet.push_sample([json_line(message)], stamp)

    def wait_for_consumers(self, timeout: float) -> bool:
        """Wait until a reader is connected (True), or ``timeout`` seconds (False)."""
        return self._outlet.wait_for_consumers(timeout)


def play_folder(folder, audio: str = "topicutils-audio", body_stream: str = "topicutils-body", *,
                chunk: float = 0.1, realtime: bool = True, wait: float = 10.0) -> None:
    """Publish a recording folder (its WAVs and ``body.json``, as ``extract`` reads it) as
    the audio and body LSL streams :func:`lsl_stream` reads, in chunks of ``chunk``
    seconds, at the recording's pace or (``realtime=False``) as fast as the readers take
    it, once both streams have a reader (waiting up to ``wait`` seconds). It returns when
    the audio's reader has gone."""
    from topicutils.extraction.extract import read_recording

    pylsl, recording = _pylsl(), read_recording(folder)
    folder, channels, rate, joints, ids = (recording.folder, recording.channels, recording.rate, recording.joints,
                                           recording.body_ids())
    audio_info = pylsl.StreamInfo(audio, AUDIO_TYPE, len(channels), rate, pylsl.cf_float32, f"{folder.name}-audio")
    body_info = pylsl.StreamInfo(body_stream, BODY_TYPE, len(BODY_CHANNELS), 30.0, pylsl.cf_double64,
                                 f"{folder.name}-body")
    body_info.set_channel_labels(list(BODY_CHANNELS))
    people = body_info.desc().append_child("participants")
    for body_id, channel in sorted(ids.items()):
        person = people.append_child("participant")
        person.append_child_value("body_id", str(body_id))
        person.append_child_value("channel", str(channel))
    audio_out, body_out = pylsl.StreamOutlet(audio_info), pylsl.StreamOutlet(body_info)
    for outlet in (audio_out, body_out):
        if not outlet.wait_for_consumers(wait):
            raise RecordingError(f"no reader of the LSL streams {audio!r} and {body_stream!r} within {wait:g} s")
    start = pylsl.local_clock()
    size = max(int(chunk * rate), 1)
    for at in range(0, channels.shape[1], size):
        if realtime:
            time.sleep(max(0.0, start + at / rate - pylsl.local_clock()))
        frames = frames_with(joints, at, size, rate)[["time", *BODY_CHANNELS]].to_numpy(dtype=float)
        if len(frames):
            body_out.push_chunk(frames[:, 1:], list(start + frames[:, 0]))
        piece = channels[:, at:at + size].T.astype(np.float32)
        audio_out.push_chunk(piece, list(start + (at + np.arange(len(piece))) / rate))
    while audio_out.have_consumers():  # until the reader has had all of it and gone
        time.sleep(0.1)
