"""Lab Streaming Layer: a recording published as LSL streams, read back by ``live --lsl``,
gives the decisions of the same recording played from its folder; the events go out on
an LSL stream of their own. Every stream's name is this run's own, so that runs on one
network do not meet."""

import json
import socket
import subprocess
import sys
import threading
import time
import uuid

import numpy as np
import pytest

pylsl = pytest.importorskip("pylsl")  # a pinned requirement: this skips only where it was left out by hand
connect = pytest.importorskip("websockets.sync.client").connect

from topicutils.cli import main
from topicutils.extraction.voice import RecordingError
from topicutils.live import lsl
from topicutils.live.stream import stream_folder
from topicutils.robot.moderator import Moderator


@pytest.fixture(scope="module")
def saved(quick_moderator, tmp_path_factory):
    return quick_moderator.save(tmp_path_factory.mktemp("lsl") / "m.skops")


def _names():
    run = uuid.uuid4().hex[:8]
    return f"audio-{run}", f"body-{run}", f"events-{run}"


def test_the_live_command_reads_lsl_into_the_folders_decisions_and_sends_them_every_way(
        recording, saved, tmp_path, capsys):
    """The command in a process of its own, as a lab runs it: the recording published over
    LSL (here, by this process), the events printed, served over TCP and WebSocket, and
    published over LSL."""
    _, _, offline, folder = recording
    audio, body, events = _names()
    published, failures, finished = [], [], threading.Event()

    def read_events():  # connect to the events' outlet, then publish the recording's streams
        try:
            reader = pylsl.StreamInlet(lsl.resolve(events, lsl.EVENTS_TYPE, timeout=60))  # its queue outlives the outlet
            reader.open_stream(timeout=10)
            threading.Thread(target=lsl.play_folder, args=(folder, audio, body), kwargs=dict(realtime=False),
                             daemon=True).start()
            began = time.monotonic()
            while time.monotonic() - began < 300:  # until the command has ended and its events are all in
                sample, stamp = reader.pull_sample(timeout=0.5)
                if sample is not None:
                    published.append((json.loads(sample[0]), stamp))
                elif finished.is_set():
                    break
        except Exception as error:  # noqa: BLE001 - reported by the test's thread
            failures.append(error)

    ports = []
    for _ in range(2):  # free ports
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            ports.append(probe.getsockname()[1])
    out = tmp_path / "printed.jsonl"
    process = subprocess.Popen([sys.executable, "-m", "topicutils", "live", "--model", str(saved), "--lsl", audio, body,
                                "--lsl-out", events, "--serve", f"127.0.0.1:{ports[0]}", "--websocket",
                                f"127.0.0.1:{ports[1]}", "--features", "--chunk", "0.5", "--idle", "1.5"],
                               stdout=out.open("w"), text=True)  # a file: no pipe to fill
    reader = threading.Thread(target=read_events, daemon=True)
    try:
        while not out.read_text() and process.poll() is None:
            time.sleep(0.1)
        serving = json.loads(out.read_text().splitlines()[0])
        assert serving == {"event": "serving", "address": ["127.0.0.1", ports[0]], "websocket": ["127.0.0.1", ports[1]]}
        with socket.create_connection(("127.0.0.1", ports[0]), timeout=120) as client, client.makefile() as lines, \
                connect(f"ws://127.0.0.1:{ports[1]}", open_timeout=30) as websocket:
            sent = []  # read as they come, as a dashboard would
            listener = threading.Thread(target=lambda: sent.extend(json.loads(m) for m in websocket), daemon=True)
            listener.start()
            reader.start()  # the streams begin once both clients are in: they have every event
            served = [json.loads(line) for line in lines]  # until the stream ends and the server closes
            listener.join(timeout=60)
    finally:
        process.wait(timeout=300)
        finished.set()
    printed = [json.loads(line) for line in out.read_text().splitlines()[1:]]
    reader.join(timeout=60)
    assert process.returncode == 0 and not failures
    assert sent == printed  # over WebSocket too
    expected = [e.as_dict() for e in stream_folder(folder, Moderator.load(saved), chunk=0.5)]
    assert [e["event"] for e in printed] == [e["event"] for e in expected]
    decisions = [e for e in printed if e["event"] == "decision"]
    assert len(decisions) == len(offline) and all(e["made"] >= e["due"] for e in decisions)
    for got, want in zip(decisions, (e for e in expected if e["event"] == "decision")):
        assert (got["decision"], got["end"], got["due"]) == (want["decision"], want["end"], want["due"])
        names = sorted(n for n in want["features"] if n != "participant")
        np.testing.assert_allclose([got["features"][n] if got["features"][n] is not None else np.nan for n in names],
                                   [want["features"][n] for n in names], atol=1e-9, equal_nan=True)
    assert served == printed and [message for message, _ in published] == printed  # every event, every way
    due = np.array([message["due"] for message, _ in published])
    stamps = np.array([stamp for _, stamp in published])
    # stamped with the LSL time it was due, to within the time correction's updates as the stream goes (µs here)
    np.testing.assert_allclose(stamps - stamps[0], due - due[0], atol=1e-4)
    assert main(["live", "--model", str(saved), "--source", str(tmp_path)]) == 2  # in this process: no second start
    assert "no .wav file" in capsys.readouterr().err


def test_a_stream_not_there_or_not_laid_out_as_stated_is_named(saved, capsys):
    audio, body, _ = _names()
    with pytest.raises(RecordingError, match=f"no LSL stream named '{audio}' of type 'Audio'"):
        lsl.resolve(audio, lsl.AUDIO_TYPE, timeout=0.5)
    audio_out = pylsl.StreamOutlet(pylsl.StreamInfo(audio, lsl.AUDIO_TYPE, 3, 16000, pylsl.cf_float32, audio))
    info = pylsl.StreamInfo(body, lsl.BODY_TYPE, 4, 30, pylsl.cf_double64, body)
    info.set_channel_labels(["body_id", "x", "y", "z"])
    body_out = pylsl.StreamOutlet(info)
    with pytest.raises(RecordingError, match="its channels are .'body_id', 'x', 'y', 'z'., expected"):
        next(lsl.lsl_stream(Moderator.load(saved), audio, body, timeout=2))
    assert main(["live", "--model", str(saved), "--lsl", audio, body, "--body-ids", "1:0"]) == 2
    assert main(["live", "--model", str(saved), "--lsl", audio, body, "--realtime"]) == 2  # an option of another source
    said = capsys.readouterr().err
    assert "--body-ids takes ID=CHANNEL" in said and "--realtime goes with --source, not --lsl" in said
    del audio_out, body_out
