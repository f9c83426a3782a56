"""A discussion streamed into a moderator: the decisions of the offline replay, as events."""

import numpy as np
import pandas as pd
import pytest

from topicutils.data.dataset import load_utterances
from topicutils.extraction import body
from topicutils.extraction.extract import extract_folder
from topicutils.live.body import frames_with
from topicutils.live.acoustics import LOOKAHEAD
from topicutils.live.stream import LiveModerator, play
from topicutils.robot.replay import replay


@pytest.fixture(scope="module")
def moderator(quick_moderator):
    return quick_moderator


def _stream(live: LiveModerator, channels, rate, joints, chunk: float = 0.25, *, body_lag: int = 0,
            body_clock: float = 0.0, heard=lambda k, t: True, again=()) -> list:
    """Stream the channels in chunks, each stamped with its time, and the body frames of
    each chunk ``body_lag`` chunks late, shuffled, stamped ``body_clock`` seconds ahead;
    ``heard(k, t)``: whether channel ``k``'s chunk at ``t`` arrives; ``again``: the
    ``(channel, time)`` of chunks that arrive once more after it."""
    size, events, late = int(chunk * rate), [], []
    for at in range(0, channels.shape[1], size):
        t = at / rate
        frames = frames_with(joints, at, size, rate)
        late.append(frames.sample(frac=1, random_state=at).assign(time=lambda f: f["time"] + body_clock))
        if len(late) > body_lag:
            events += live.body(late.pop(0))
        for k, signal in enumerate(channels):
            if heard(k, t):
                events += live.audio(k, signal[at:at + size], t)
            if (k, t) in again:
                events += live.audio(k, signal[at:at + size], t)
    for frames in late:
        events += live.body(frames)
    return events + live.close()


def _live(recording, moderator, joints=None) -> tuple[LiveModerator, pd.DataFrame]:
    channels, rate, _, folder = recording
    joints = body.read_body_tracking(folder / "body.json") if joints is None else joints
    return LiveModerator(moderator, [f"p{k}" for k in range(len(channels))], rate,
                         body.match_bodies(joints, len(channels))), joints


def _said(events) -> pd.DataFrame:
    return pd.DataFrame([dict(end=round(e.data["end"], 2), decision=e.data["decision"], unheard=e.data["unheard"])
                         for e in events if e.kind == "decision"])


def _errors(events, text: str) -> list:
    return [e for e in events if e.kind == "error" and text in e.data["error"]]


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
    assert errors and all("no body frames" in e.data["error"] for e in errors if e.due < 16.0)
    assert all("the stream ended before the decision was due" in e.data["error"] for e in errors if e.due >= 16.0)
    assert all(e.due < 10.0 + 1 for e in events if e.kind == "decision")


@pytest.fixture(scope="module")
def piece(recording, moderator):
    """The first 30.5 s of the recording (its channels, rate and body frames: seven
    utterances, the last decided at 30.09 s), and the decisions of its plain stream."""
    channels, rate, _, folder = recording
    joints = body.read_body_tracking(folder / "body.json")
    channels, joints = channels[:, : int(30.5 * rate)], joints[joints["time"] < 30.5]
    return channels, rate, joints, _said(_stream(_live(recording, moderator, joints)[0], channels, rate, joints))


def test_body_frames_late_and_out_of_order_change_no_decision(recording, moderator, piece):
    channels, rate, joints, on_time = piece
    late = _stream(_live(recording, moderator, joints)[0], channels, rate, joints, body_lag=1)  # 0.25 s late
    pd.testing.assert_frame_equal(_said(late), on_time)  # within the patience
    assert not [e for e in late if e.kind == "error"]


@pytest.mark.parametrize("chunk", [0.01, 0.037, 1.0])
def test_every_chunk_size_gives_the_same_decisions(recording, moderator, piece, chunk):
    channels, rate, joints, said = piece
    events = _stream(_live(recording, moderator, joints)[0], channels, rate, joints, chunk)
    pd.testing.assert_frame_equal(_said(events), said)  # the decisions of 0.25 s chunks
    decisions = [e for e in events if e.kind == "decision"]
    # made in the first chunk with the audio a frame (10 ms) past its due time and a body frame (30 Hz) after it
    assert all(0 <= e.made - e.due <= max(chunk, 1 / 30) + 0.01 + 1e-9 for e in decisions)
    if chunk < 1 / 30:  # untold that the frames are in, some decisions wait for a frame past the audio's chunk
        assert any(e.made - e.due > chunk + 0.01 + 1e-9 for e in decisions)


def test_told_that_every_frame_is_in_a_decision_waits_for_the_audio_alone(recording, moderator, piece):
    channels, rate, joints, said = piece
    live = _live(recording, moderator, joints)[0]
    events = [e for chunk, _ in play(live, channels, rate, joints, chunk=0.01) for e in chunk] + live.close()
    pd.testing.assert_frame_equal(_said(events), said)  # each chunk's frames said to be all up to its end
    decisions = [e for e in events if e.kind == "decision"]
    # in the very chunk that brings the audio to LOOKAHEAD past the due time (ends and chunks on one 10 ms grid),
    # the audio's chunk, no frame's: untold, some of these wait longer (test_every_chunk_size_gives_the_same_decisions)
    assert all(abs(e.made - e.due - LOOKAHEAD) < 1e-9 for e in decisions)


def test_body_frames_missing_for_a_while_give_errors_not_decisions(recording, moderator, piece):
    channels, rate, joints, _ = piece
    hole = (joints["time"] >= 4.0) & (joints["time"] < 12.0)
    events = _stream(_live(recording, moderator, joints)[0], channels, rate, joints[~hole])
    errors = [e for e in events if e.kind == "error"]
    assert len(errors) >= 2 and all(e.data["error"].endswith("not decided") for e in errors)
    assert all(e.due > 4.0 and e.data["end"] - 2.0 < 12.0 for e in errors)  # each one's window reaches into it
    ended = [e for e in events if e.kind == "utterance_ended"]
    assert len(ended) == len(errors) + len(_said(events))  # every utterance decided or said not to be
    assert [e for e in events if e.kind == "decision" and e.due > 14.0]  # and it goes on after it


def test_a_gap_in_a_channel_is_unheard_and_decides_nothing_across_it(recording, moderator, piece):
    channels, rate, joints, _ = piece
    _, _, offline, _ = recording
    speaker, gap = int(offline["active"].iloc[1]), (6.0, 6.75)  # shorter than the patience for a stopped channel
    events = _stream(_live(recording, moderator, joints)[0], channels, rate, joints,
                     heard=lambda k, t: k != speaker or not gap[0] <= t < gap[1])
    assert len(_errors(events, f"channel {speaker}'s audio skips from {gap[0]:.3f} s to {gap[1]:.3f} s")) == 1
    def window(e):
        return e.data["end"] - 2.5, e.due
    across = [e for e in events if e.kind in ("decision", "error") and "end" in e.data
              and window(e)[0] < gap[1] and window(e)[1] > gap[0]]
    assert across and all(e.kind == "error" for e in across if e.data["speaker"] == speaker)
    assert all(speaker in e.data["unheard"] for e in across if e.kind == "decision" and e.data["end"] - 2.0 < gap[1])
    said = _said(events)
    later = said[said["end"] > gap[1] + 3.0]
    assert len(later) and all(u == [] for u in later["unheard"])


def test_a_channel_that_stops_leaves_the_others_deciding_until_it_comes_back(recording, moderator, piece):
    channels, rate, joints, _ = piece
    stopped = (5.0, 11.0)  # channel 0 sends nothing then, and comes back stamped on time
    events = _stream(_live(recording, moderator, joints)[0], channels, rate, joints,
                     heard=lambda k, t: k != 0 or not stopped[0] <= t < stopped[1])
    stop = _errors(events, "channel 0 has sent no audio since 5.00 s")
    back = _errors(events, "channel 0 is heard again")
    assert len(stop) == 1 and len(back) == 1 and back[0].due == pytest.approx(stopped[1])
    during = [e for e in events if e.kind == "decision" and stopped[0] + 1.0 < e.made < stopped[1]]
    assert during and all(0 in e.data["unheard"] for e in during)  # the others' decisions went on, naming it
    assert all(e.made - e.due < 0.3 for e in during)  # and were not held up by it


def test_audio_stamped_twice_is_dropped_and_decides_as_once(recording, moderator, piece):
    channels, rate, joints, once = piece
    events = _stream(_live(recording, moderator, joints)[0], channels, rate, joints, again={(1, 5.0)})
    assert len(_errors(events, "chunk at 5.000 s repeats audio it has had to 5.250 s: its first 4000 samples")) == 1
    pd.testing.assert_frame_equal(_said(events), once)


def test_body_frames_on_a_clock_ahead_are_reported_once(recording, moderator, piece):
    channels, rate, joints, _ = piece
    events = _stream(_live(recording, moderator, joints)[0], channels, rate, joints, body_clock=2.0)
    drift = _errors(events, "the body frames run")
    assert len(drift) == 1 and "ahead of the audio" in drift[0].data["error"]


def test_with_onnx_runtime_the_stream_decides_as_with_scikit_learn(recording, moderator, piece, tmp_path, capsys,
                                                                   monkeypatch):
    from topicutils.cli import main
    from topicutils.robot.moderator import Moderator

    channels, rate, joints, plain = piece
    fast = Moderator.load(moderator.save(tmp_path / "m.skops")).use_onnx()
    decided = {backend: [e for e in _stream(_live(recording, m, joints)[0], channels, rate, joints)
                         if e.kind == "decision"] for backend, m in (("onnx", fast), ("sklearn", moderator))}
    assert fast.backend == "onnx" and len(decided["onnx"]) == len(plain) == 7
    pd.testing.assert_frame_equal(_said(decided["onnx"]), plain)  # the same classes, the same times
    np.testing.assert_allclose([list(e.data["probabilities"].values()) for e in decided["onnx"]],
                               [list(e.data["probabilities"].values()) for e in decided["sklearn"]], atol=1e-5)
    used = []
    monkeypatch.setattr(Moderator, "use_onnx", lambda self: used.append(self.backend))
    assert main(["live", "--model", str(tmp_path / "m.skops"), "--source", str(tmp_path), "--onnx"]) == 2
    assert used == ["sklearn"] and "no .wav file" in capsys.readouterr().err  # --onnx reaches the moderator
