"""ROS through rosbridge: a recording published on the robot's topics (the voices' audio,
the Azure Kinect driver's body tracking) gives the decisions of the same recording played
to the moderator, and the events come back on a ROS topic. The rosbridge server is a
stand-in here (:class:`StandInRosbridge`): it speaks the protocol's ``advertise``,
``subscribe`` and ``publish``, and says when a topic is asked for with two types, as
rosbridge does; no ROS graph is behind it."""

from __future__ import annotations

import json
import threading
import time
from collections import defaultdict

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("websockets.sync.server")

from topicutils.cli import main
from topicutils.extraction import body
from topicutils.extraction.voice import RecordingError
from topicutils.live import ros
from topicutils.live.stream import stream_folder
from topicutils.robot.moderator import Moderator

#: Seconds without audio that end a stream here: the player, the stand-in server and the
#: stream share this process, and on a loaded machine the player can stall between chunks.
IDLE = 3.0


class StandInRosbridge:
    """A local WebSocket server that relays published messages to the topic's subscribers,
    as a rosbridge server relays them through its ROS graph."""

    def __init__(self, **keepalive):
        from websockets.sync.server import serve

        self._subscribers, self._types = defaultdict(list), {}
        self._lock, self.subscribed = threading.Lock(), defaultdict(threading.Event)
        self._server = serve(self._handle, "127.0.0.1", 0, max_size=None, max_queue=None, **keepalive)
        self.url = f"ws://127.0.0.1:{self._server.socket.getsockname()[1]}"
        threading.Thread(target=self._server.serve_forever, daemon=True).start()

    def _handle(self, connection):
        for text in connection:
            message = json.loads(text)
            op, topic = message["op"], message["topic"]
            if op in ("advertise", "subscribe"):
                with self._lock:
                    known = self._types.setdefault(topic, message["type"])
                    if known != message["type"]:
                        connection.send(json.dumps({"op": "status", "level": "error", "id": message.get("id"),
                                                    "msg": f"{topic} is of type {known}, not {message['type']}"}))
                        continue
                    if op == "subscribe":
                        self._subscribers[topic].append(connection)
                        self.subscribed[topic].set()
            elif op == "publish":
                relayed = json.dumps({"op": "publish", "topic": topic, "msg": message["msg"]})
                with self._lock:
                    for subscriber in self._subscribers[topic]:
                        subscriber.send(relayed)
        with self._lock:
            for subscribers in self._subscribers.values():
                if connection in subscribers:
                    subscribers.remove(connection)

    def close(self):
        self._server.shutdown()


@pytest.fixture
def bridge():
    server = StandInRosbridge()
    yield server
    server.close()


@pytest.fixture(scope="module")
def moderator(quick_moderator, tmp_path_factory):
    return Moderator.load(quick_moderator.save(tmp_path_factory.mktemp("ros") / "m.skops"))


@pytest.fixture(scope="module")
def played(recording, moderator):
    """The decisions of the recording played to the moderator (as ``live --source`` plays it)."""
    return [e.as_dict() for e in stream_folder(recording[3], moderator) if e.kind == "decision"]


def test_the_messages_carry_the_audio_and_the_body_frames_as_they_are():
    samples = np.array([0.0, 0.5, -1.0, 32767 / 32768])
    assert np.array_equal(ros.audio_samples(ros.audio_message(samples)), samples)  # 16-bit PCM, to the bit
    assert np.array_equal(ros.audio_samples({"data": [0, 64, 0, 128]}), [0.5, -1.0])  # a byte list, as ROS 1 may send
    with pytest.raises(RecordingError, match="3 bytes is not 16-bit PCM"):
        ros.audio_samples({"data": [1, 2, 3]})
    frame = pd.DataFrame([{"time": 1.033333, "body_id": 7, **{c: 0.1 * i for i, c in enumerate(ros.BODY_CHANNELS[1:])}}])
    message = ros.body_message(frame, origin=1.7e9)
    assert {m["id"] for m in message["markers"]} == {700 + body.JOINTS.index(j) for j in body.USED}
    back, until = ros.body_frames(message, origin=1.7e9)
    pd.testing.assert_frame_equal(back, frame[["time", *ros.BODY_CHANNELS]], check_dtype=False)
    assert until == 1.033333
    assert ros.body_frames({"markers": []}, 0.0)[1] is None
    assert ros.seconds_of({"secs": 3, "nsecs": 500_000_000}) == ros.seconds_of({"sec": 3, "nanosec": 500_000_000})


def test_a_client_far_behind_the_messages_keeps_its_connection_and_gets_them_all():
    """A moderator slower than the messages for longer than the server's keepalive: the
    client still answers the pings (it reads the socket as the messages come), so the
    server keeps it, and it gets every message, in order."""
    server = StandInRosbridge(ping_interval=0.5, ping_timeout=0.5)
    try:
        with ros.Rosbridge(server.url) as late, ros.Rosbridge(server.url) as player:
            late.subscribe("/chatter", "std_msgs/String")
            assert server.subscribed["/chatter"].wait(30)
            player.advertise("/chatter", "std_msgs/String")
            for i in range(2000):
                player.publish("/chatter", {"data": f"{i:05d}" + "x" * 5000})
            time.sleep(3.0)  # six keepalive timeouts of the server's without reading a message
            got = []
            while (message := late.receive(timeout=2.0)) is not None:
                got.append(int(message[1]["data"][:5]))
        assert got == list(range(2000))
    finally:
        server.close()


@pytest.mark.parametrize("code, raised, said", [(1000, EOFError, "closed the connection"),
                                                (1011, RecordingError, r"broke \(received 1011 \(internal error\) overloaded")])
def test_a_closed_connection_ends_the_stream_and_a_broken_one_says_why(code, raised, said):
    from websockets.sync.server import serve

    with serve(lambda connection: connection.close(code, "overloaded" if code == 1011 else ""), "127.0.0.1", 0) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        with ros.Rosbridge(f"ws://127.0.0.1:{server.socket.getsockname()[1]}") as client, \
                pytest.raises(raised, match=said):
            client.receive(timeout=10.0)
        server.shutdown()


def _stream(bridge, moderator, ids, voices, **settings):
    """ros_stream in a thread of its own, once it has subscribed: its events, when done. It ends
    :data:`IDLE` seconds after the last audio."""
    events, failures = [], []

    def read():
        try:
            events.extend(ros.ros_stream(moderator, bridge.url, voices, ids, idle=IDLE, **settings))
        except Exception as error:  # noqa: BLE001 - reported by the test
            failures.append(error)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    for topic in [ros.AUDIO_TOPIC.format(voice=v) for v in voices] + [ros.BODY_TOPIC]:
        assert bridge.subscribed[topic].wait(30), f"the stream did not subscribe to {topic}"
    return reader, events, failures


def test_a_recording_on_the_robots_topics_gets_the_decisions_of_the_recording_played(recording, moderator, played,
                                                                                     bridge):
    _, _, offline, folder = recording
    ids = body.match_bodies(body.read_body_tracking(folder / "body.json"), 3)  # as the folder's stream matches them
    voices = ["anna", "ben", "cleo"]
    published = []
    with ros.Rosbridge(bridge.url) as listener:  # a robot's behaviour node, on the events' topic
        listener.subscribe(ros.EVENTS_TOPIC, ros.EVENTS_TYPE)
        assert bridge.subscribed[ros.EVENTS_TOPIC].wait(30)
        origin = time.time()
        reader, events, failures = _stream(bridge, moderator, ids, voices, origin=origin)
        ros.play_folder(folder, bridge.url, voices, realtime=False, origin=origin)
        reader.join(timeout=300)
        while (got := listener.receive(timeout=1.0)) is not None:
            published.append(json.loads(got[1]["data"]))
    assert not failures and not reader.is_alive()
    decisions = [e.as_dict() for e in events if e.kind == "decision"]
    assert len(decisions) == len(played) == len(offline)
    for got, wanted in zip(decisions, played):
        assert (got["decision"], got["end"], got["due"], got["probabilities"]) == \
               (wanted["decision"], wanted["end"], wanted["due"], wanted["probabilities"])
        names = sorted(n for n in wanted["features"] if n != "participant")
        np.testing.assert_allclose([got["features"][n] for n in names], [wanted["features"][n] for n in names],
                                   atol=1e-9, equal_nan=True)
    assert published == [e.as_dict() for e in events]  # every event, on the ROS topic, in order


def test_the_live_command_reads_the_robots_topics_and_says_what_it_lacks(recording, moderator, played, bridge,
                                                                          tmp_path, capsys):
    _, _, offline, folder = recording
    saved = moderator.save(tmp_path / "m.skops")
    ids = body.match_bodies(body.read_body_tracking(folder / "body.json"), 3)
    voices = ["p0", "p1", "p2"]
    player = threading.Thread(target=lambda: [bridge.subscribed[t].wait(30) for t in
                                              [ros.AUDIO_TOPIC.format(voice=v) for v in voices] + [ros.BODY_TOPIC]]
                              and main(["play", str(folder), "--rosbridge", bridge.url, "--voices", *voices, "--fast"]),
                              daemon=True)
    player.start()
    assert main(["live", "--model", str(saved), "--rosbridge", bridge.url, "--voices", *voices, "--body-ids",
                 ",".join(f"{b}={k}" for b, k in ids.items()), "--idle", str(IDLE)]) == 0
    player.join(timeout=60)
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    decisions = [e for e in printed if e["event"] == "decision"]
    # the start put on the ROS clock as the first audio came: the utterances are the audio's own, to the sample
    assert len(decisions) == len(offline) and [(e["start"], e["end"], e["due"]) for e in decisions] == \
        [(e["start"], e["end"], e["due"]) for e in played]
    assert main(["live", "--model", str(saved), "--rosbridge", bridge.url, "--voices", *voices]) == 2
    assert main(["live", "--model", str(saved), "--source", str(folder), "--voices", "a"]) == 2
    assert main(["play", str(folder), "--voices", "a"]) == 2  # LSL streams carry the participants as channels
    assert main(["live", "--model", str(saved), "--rosbridge", "ws://127.0.0.1:9", "--voices", "a",
                 "--body-ids", "1=0"]) == 2
    said = capsys.readouterr().err
    assert "--rosbridge needs --voices (one per participant) and --body-ids" in said
    assert "--voices goes with --rosbridge, not --source" in said and "no rosbridge server at ws://127.0.0.1:9" in said
    assert "--voices goes with --rosbridge (LSL streams" in said
