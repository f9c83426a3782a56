"""A discussion streamed into a moderator: the decisions of the offline replay, as events."""

import numpy as np
import pandas as pd
import pytest

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.extraction import body
from topicutils.extraction.extract import extract_folder
from topicutils.live.stream import LiveModerator
from topicutils.robot.moderator import train_moderator
from topicutils.robot.replay import replay


@pytest.fixture(scope="module")
def moderator(real_data):
    return train_moderator(load_utterances(real_data, **PAPER_VARIANT), model="LR", quick=True, n_jobs=1)


def _stream(live: LiveModerator, channels, rate, joints, chunk: float = 0.25) -> list:
    size, events = int(chunk * rate), []
    for at in range(0, channels.shape[1], size):
        t = at / rate
        events += live.body(joints[(joints["time"] >= t) & (joints["time"] < t + chunk)])
        for k, signal in enumerate(channels):
            events += live.audio(k, signal[at:at + size], t)
    return events + live.close()


def test_a_streamed_session_gets_the_offline_replays_decisions(recording, moderator, tmp_path):
    channels, rate, _, folder = recording
    extract_folder(folder, tmp_path / "data", "synthetic")
    session = load_utterances(tmp_path / "data", include_unlabelled=True)
    offline = replay(moderator, session)
    joints = body.read_body_tracking(folder / "body.json")
    participants = [f"synthetic/{k}" for k in range(len(channels))]
    live = LiveModerator(moderator, participants, rate, body.match_bodies(joints, len(channels)))
    events = _stream(live, channels, rate, joints)
    decisions = [e for e in events if e.kind == "decision"]
    kinds = pd.Series([e.kind for e in events]).value_counts()
    assert kinds["utterance_ended"] == kinds["utterance_started"] == len(session)
    assert len(decisions) == len(offline)  # the recording runs 3 s past its last utterance
    said = pd.DataFrame([dict(decision=e.data["decision"], rule=e.data["rule"],
                              p_change=1 - e.data["probabilities"]["not appropriate"]) for e in decisions])
    pd.testing.assert_series_equal(said["decision"], offline["decision"].iloc[:len(said)], check_names=False)
    np.testing.assert_allclose(said["p_change"], offline["p_change"].iloc[:len(said)], atol=1e-9)
    assert said["rule"].tolist() == offline["rule"].tolist()  # the silence so far, capped, decides the rule alike
    assert all(e.made >= e.due for e in decisions)  # never before its time


def test_without_body_frames_no_decision_is_invented(recording, moderator):
    channels, rate, _, folder = recording
    joints = body.read_body_tracking(folder / "body.json")
    live = LiveModerator(moderator, [f"p{k}" for k in range(len(channels))], rate,
                         body.match_bodies(joints, len(channels)))
    heard = channels[:, : int(16 * rate)]  # 16 s of the session, the camera stopping after 10 s
    events = _stream(live, heard, rate, joints[joints["time"] < 10.0])
    errors = [e for e in events if e.kind == "error"]
    assert errors and all("no body frames" in e.data["error"] for e in errors)
    assert all(e.due < 10.0 + 1 for e in events if e.kind == "decision")


def test_the_live_command_prints_its_events_and_serves_them_over_tcp(recording, moderator, tmp_path):
    import json
    import socket
    import subprocess
    import sys

    _, _, offline, folder = recording
    saved = moderator.save(tmp_path / "m.skops")
    with socket.socket() as probe:  # a free port
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    process = subprocess.Popen([sys.executable, "-m", "topicutils", "live", "--model", str(saved), "--source",
                                str(folder), "--chunk", "0.5", "--serve", f"127.0.0.1:{port}"],
                               stdout=subprocess.PIPE, text=True)
    try:
        assert json.loads(process.stdout.readline())["event"] == "serving"
        with socket.create_connection(("127.0.0.1", port), timeout=60) as client, client.makefile() as lines:
            served = [json.loads(line) for line in lines]  # until the stream ends and the server closes
        printed = [json.loads(line) for line in process.stdout]
    finally:
        process.wait(timeout=120)
    assert process.returncode == 0
    decisions = [e for e in printed if e["event"] == "decision"]
    assert len(decisions) == len(offline) and all("features" not in e and e["made"] >= e["due"] for e in decisions)
    assert served == printed[-len(served):] and sum(e["event"] == "decision" for e in served) >= len(offline) - 2
    bad = subprocess.run([sys.executable, "-m", "topicutils", "live", "--model", str(saved), "--source",
                          str(tmp_path)], capture_output=True, text=True, timeout=120, check=False)
    assert bad.returncode == 2 and "needs its .wav files" in bad.stderr
