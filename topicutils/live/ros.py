"""ROS, through rosbridge: a robot's microphones and its Azure Kinect's body tracking in,
the moderator's events out.

rosbridge (``rosbridge_suite``, for ROS 1 and ROS 2) gives a ROS graph's topics as JSON over
a WebSocket, so a process with no ROS installed (this one: ``rclpy`` is not on PyPI) can
read and publish them. :func:`ros_stream` subscribes to the topics below through a
rosbridge server, feeds a :class:`topicutils.live.stream.LiveModerator` and publishes its
events; :func:`play_folder` publishes a recording folder (as ``extract`` reads it) on the
same topics, as the drivers of a robot would: to try a set-up, and for the tests.

The topics, by their ROS message types:

- **audio**, one topic per participant, in ROS4HRI's layout (REP-155):
  ``/humans/voices/<voice>/audio`` (``audio_common_msgs/AudioData``: the bytes of 16-bit
  little-endian mono PCM at the rate given). Participant ``k`` is the ``k``-th voice;
- **body**, the Azure Kinect ROS driver's ``/body_tracking_data``
  (``visualization_msgs/MarkerArray``, one array per capture): a marker per joint, its
  ``id`` the body's id times 100 plus the joint's index in the Body Tracking SDK's order
  (:data:`topicutils.extraction.body.JOINTS`), its position in metres in the depth
  camera's axes, stamped with the capture's time. Which body is which participant is
  given by the caller (the driver does not say);
- **events**: ``/topic_change/events`` (``std_msgs/String``), one JSON object per event
  (:meth:`topicutils.live.stream.Event.as_dict`).

Times: ``AudioData`` carries no stamp. The discussion's clock starts at the audio's first
sample, counted from there on sample by sample, voice by voice, as a microphone's driver
delivers them in order. That first sample is put on the ROS clock as the local clock when
the first audio message came, less its length: the body stamps are then on the audio's
clock to within the transport's delay (milliseconds on one host or a local network) and
the two hosts' clock sync. A body array also says that every frame captured before its
stamp has come (the driver publishes one per capture, in order, an empty one when nobody
is in view).

Not tested here: a real rosbridge server and ROS graph. The tests run this module against
a stand-in that speaks rosbridge's protocol (v2: ``subscribe``, ``advertise``,
``publish``) over a local WebSocket. ROS4HRI's bodies (a kinematic model in TF frames,
without the nose that where a head looks is computed from) are not read.

Why not roslibpy: it runs on Twisted, whose reactor cannot start again in a process once
stopped, and its ROS 2 support is incomplete; the three operations used here are a few
JSON messages over the WebSocket client this project has already.
"""

from __future__ import annotations

import base64
import json
import time
from collections import deque
from contextlib import ExitStack

import numpy as np
import pandas as pd

from topicutils.extraction import body
from topicutils.extraction.voice import RecordingError
from topicutils.live.lsl import BODY_CHANNELS
from topicutils.live.serve import json_line

AUDIO_TOPIC = "/humans/voices/{voice}/audio"
AUDIO_TYPE = "audio_common_msgs/AudioData"
BODY_TOPIC = "/body_tracking_data"
BODY_TYPE = "visualization_msgs/MarkerArray"
EVENTS_TOPIC = "/topic_change/events"
EVENTS_TYPE = "std_msgs/String"
#: A 16-bit sample's full scale.
FULL_SCALE = 32768.0
#: The body arrays kept from before the audio's first sample (the last 10 s at 30 Hz).
EARLY_FRAMES = 300
_JOINT = {name: i for i, name in enumerate(body.JOINTS)}
_USED = {_JOINT[name]: name for name in body.USED}  # joint index → name, of the joints the features use


class Rosbridge:
    """A client of a rosbridge server (its protocol's ``subscribe``, ``advertise`` and
    ``publish``), at ``url`` (e.g. ``ws://robot:9090``)."""

    def __init__(self, url: str, timeout: float = 10.0):
        from websockets.sync.client import connect

        self._open = ExitStack()
        try:
            # max_queue=None: the messages are read off the socket as they come, however far the
            # moderator is behind them; with a bounded queue, reading stops when it is full, the
            # server's keepalive pings go unanswered and the server drops a connection that is
            # only slow (a stream ended a third of the way into a recording that way)
            self._socket = self._open.enter_context(connect(url, open_timeout=timeout, max_size=None, max_queue=None))
        except (OSError, TimeoutError) as error:
            raise RecordingError(f"no rosbridge server at {url} ({error}): is rosbridge_server running there?") from None
        self.url = url

    def _send(self, **message) -> None:
        self._socket.send(json.dumps(message))

    def subscribe(self, topic: str, kind: str) -> None:
        """Receive the messages of ``topic`` (of ROS type ``kind``)."""
        self._send(op="subscribe", id=f"subscribe:{topic}", topic=topic, type=kind)

    def advertise(self, topic: str, kind: str) -> None:
        """Announce that this client publishes ``topic``."""
        self._send(op="advertise", id=f"advertise:{topic}", topic=topic, type=kind)

    def publish(self, topic: str, message: dict) -> None:
        """Publish one message (a ROS message as JSON) on an advertised topic."""
        self._send(op="publish", topic=topic, msg=message)

    def receive(self, timeout: float) -> tuple[str, dict] | None:
        """The next message of a subscribed topic, as ``(topic, message)``; None if none
        came within ``timeout`` seconds. A status message of the server about a request of
        this client's (a topic of the wrong type, say) is raised as an error. The server's
        closing the connection is :class:`EOFError`; a connection that broke (a keepalive that
        timed out, an internal error of the server's) is a :class:`RecordingError` that says why."""
        from websockets.exceptions import ConnectionClosedError, ConnectionClosedOK

        while True:  # past the server's other messages (a status that is not an error)
            try:
                message = json.loads(self._socket.recv(timeout=timeout))
            except TimeoutError:
                return None
            except ConnectionClosedOK:
                raise EOFError(f"the rosbridge server at {self.url} closed the connection") from None
            except ConnectionClosedError as error:
                raise RecordingError(f"the connection to the rosbridge server at {self.url} broke ({error}); "
                                     f"the stream stops here: start it again once the server is back") from None
            if message.get("op") == "status" and message.get("level") == "error":
                raise RecordingError(f"rosbridge at {self.url}: {message.get('msg')}")
            if message.get("op") == "publish":
                return message["topic"], message["msg"]

    def close(self) -> None:
        self._open.close()

    def __enter__(self) -> Rosbridge:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def seconds_of(stamp: dict) -> float:
    """A ROS time (``{sec, nanosec}`` in ROS 2, ``{secs, nsecs}`` in ROS 1) in seconds."""
    return stamp.get("sec", stamp.get("secs", 0)) + stamp.get("nanosec", stamp.get("nsecs", 0)) * 1e-9


def stamp_of(seconds: float) -> dict:
    """Seconds as a ROS 2 time."""
    sec = int(np.floor(seconds))
    return {"sec": sec, "nanosec": int(round((seconds - sec) * 1e9))}


def audio_samples(message: dict, topic: str = "the audio topic") -> np.ndarray:
    """An ``AudioData`` message's samples as floats in [−1, 1] (its ``data``: 16-bit
    little-endian PCM, base64 as rosbridge sends a byte array, or a list of bytes)."""
    data = message.get("data")
    raw = base64.b64decode(data) if isinstance(data, str) else bytes(data or [])
    if len(raw) % 2:
        raise RecordingError(f"{topic}: a message of {len(raw)} bytes is not 16-bit PCM (an odd count)")
    return np.frombuffer(raw, dtype="<i2").astype(float) / FULL_SCALE


def audio_message(samples: np.ndarray) -> dict:
    """Samples in [−1, 1] as an ``AudioData`` message (16-bit PCM, base64)."""
    pcm = np.clip(np.round(np.asarray(samples) * FULL_SCALE), -FULL_SCALE, FULL_SCALE - 1).astype("<i2")
    return {"data": base64.b64encode(pcm.tobytes()).decode("ascii")}


def body_frames(message: dict, origin: float) -> tuple[pd.DataFrame, float | None]:
    """A body array's frames as :func:`topicutils.extraction.body.joints_from_export` rows
    (``time`` from ``origin``, the discussion's start on the ROS clock), and its capture's
    time (None for an array with no marker). A body that lacks a joint the features use
    gets it as NaN, as a joint the tracker lost."""
    markers = message.get("markers") or []
    if not markers:
        return pd.DataFrame(columns=["time", *BODY_CHANNELS]), None
    rows: dict[tuple[float, int], dict] = {}
    for marker in markers:
        body_id, joint = divmod(int(marker["id"]), 100)
        at = round(seconds_of(marker["header"]["stamp"]) - origin, 6)  # to the microsecond, as the SDK's export
        row = rows.setdefault((at, body_id), {"time": at, "body_id": body_id})
        if joint in _USED:
            position = marker["pose"]["position"]
            row.update({f"{_USED[joint]}_{axis}": float(position[axis]) for axis in "xyz"})
    frames = pd.DataFrame(list(rows.values())).reindex(columns=["time", *BODY_CHANNELS])
    return frames, float(frames["time"].max())


def body_message(frames: pd.DataFrame, origin: float, frame_id: str = "depth_camera_link") -> dict:
    """A frame's bodies (rows of one ``time``) as the driver's ``MarkerArray``: the joints
    the features use, a marker each."""
    markers = []
    for row in frames.itertuples(index=False):
        stamp = stamp_of(origin + row.time)
        for name in body.USED:
            position = {axis: float(getattr(row, f"{name}_{axis}")) for axis in "xyz"}
            markers.append({"header": {"stamp": stamp, "frame_id": frame_id}, "id": int(row.body_id) * 100 + _JOINT[name],
                            "type": 2, "action": 0, "pose": {"position": position,
                                                             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}})
    return {"markers": markers}


def ros_stream(moderator, url: str, voices, body_ids: dict[int, int], *, rate: int = 16000,
               body_topic: str = BODY_TOPIC, events_topic: str | None = EVENTS_TOPIC, participants=None,
               origin: float | None = None, idle: float = 5.0, timeout: float = 10.0, robot=(0.0, 0.0, 0.3)):
    """Read a discussion from a rosbridge server at ``url`` (see the module's docstring):
    the audio of each of ``voices`` (participant ``k`` is the ``k``-th, at ``rate`` Hz) and the
    body tracking on ``body_topic`` (``body_ids``: body id → participant), into a
    :class:`topicutils.live.stream.LiveModerator` of ``moderator``; yield its events and
    publish them on ``events_topic`` (None: not published). ``origin``: the ROS time of the
    audio's first sample, where the robot knows it (default: the local clock when the first
    audio message came, less its length). The stream ends when no audio has come for
    ``idle`` seconds (``timeout`` before the first), or the server closes the connection; a
    connection that breaks raises :class:`RecordingError`."""
    from topicutils.live.stream import LiveModerator

    voices = list(voices)
    if not voices or not body_ids:
        raise RecordingError("a ROS stream needs the participants' voices and which body is which participant")
    channel = {AUDIO_TOPIC.format(voice=v): k for k, v in enumerate(voices)}
    live = LiveModerator(moderator, participants or list(voices), rate, body_ids, robot=robot)
    counted = np.zeros(len(voices), dtype=np.int64)  # samples so far, per voice
    with Rosbridge(url, timeout) as bridge:
        for topic in channel:
            bridge.subscribe(topic, AUDIO_TYPE)
        bridge.subscribe(body_topic, BODY_TYPE)
        if events_topic:
            bridge.advertise(events_topic, EVENTS_TYPE)

        def sent(events):
            for event in events:
                if events_topic:
                    bridge.publish(events_topic, {"data": json_line(event.as_dict())})
                yield event

        early, heard = deque(maxlen=EARLY_FRAMES), time.monotonic()
        while True:
            try:
                got = bridge.receive(timeout=min(idle, 0.5))
            except EOFError:
                break
            if got is None or got[0] not in channel:  # no audio came: has the stream ended?
                if time.monotonic() - heard > (idle if counted.any() else timeout):
                    break
            if got is None:
                continue
            topic, message = got
            if topic == body_topic:
                if not counted.any():  # before the audio: kept until the discussion's clock has begun
                    early.append(message)
                    continue
                frames, until = body_frames(message, origin)
                yield from sent(live.body(frames, until=until))
                continue
            k = channel.get(topic)
            if k is None:
                continue
            samples = audio_samples(message, topic)
            heard = time.monotonic()
            if origin is None:
                origin = time.time() - len(samples) / rate  # the first sample, on the ROS clock of this host
            while early:
                frames, until = body_frames(early.popleft(), origin)
                yield from sent(live.body(frames, until=until))
            yield from sent(live.audio(k, samples, counted[k] / rate))
            counted[k] += len(samples)
        yield from sent(live.close())


def play_folder(folder, url: str, voices=None, *, chunk: float = 0.1, realtime: bool = True,
                body_topic: str = BODY_TOPIC, origin: float | None = None) -> list[str]:
    """Publish a recording folder (its WAVs and ``body.json``, as ``extract`` reads it)
    through the rosbridge server at ``url``, on the topics :func:`ros_stream` reads: each
    participant's audio in chunks of ``chunk`` seconds on its voice's topic (``voices``;
    default ``p0``, ``p1``, …) and every body frame as the Kinect driver's array, at the
    recording's pace or (``realtime=False``) as fast as it goes. ``origin``: the ROS time
    of the recording's start (default: one chunk before now, so that the first chunk is sent
    as it ends, as a microphone's driver sends it). Returns the voices."""
    from topicutils.extraction.extract import read_recording
    from topicutils.live.body import frames_with

    recording = read_recording(folder)
    channels, rate, joints = recording.channels, recording.rate, recording.joints
    voices = list(voices or [f"p{k}" for k in range(len(channels))])
    if len(voices) != len(channels):
        raise RecordingError(f"{recording.folder}: {len(channels)} recordings, but {len(voices)} voices given")
    start = time.time() - chunk if origin is None else origin
    began = time.monotonic()
    size = max(int(chunk * rate), 1)
    with Rosbridge(url) as bridge:
        for voice in voices:
            bridge.advertise(AUDIO_TOPIC.format(voice=voice), AUDIO_TYPE)
        bridge.advertise(body_topic, BODY_TYPE)
        for at in range(0, channels.shape[1], size):
            if realtime:
                time.sleep(max(0.0, began + at / rate - time.monotonic()))
            for _, frame in frames_with(joints, at, size, rate).groupby("time", sort=True):
                bridge.publish(body_topic, body_message(frame, start))
            for voice, signal in zip(voices, channels):
                bridge.publish(AUDIO_TOPIC.format(voice=voice), audio_message(signal[at:at + size]))
    return voices
