"""What the robot hears live: the offline extraction's utterances and features, from streams in chunks."""

import numpy as np
import pandas as pd
import pytest

from topicutils.extraction.voice import FRAME
from topicutils.live.voice import StreamingVoiceActivity


def _streamed(channels, rate, chunk: float) -> pd.DataFrame:
    stream = StreamingVoiceActivity(len(channels), rate)
    size = max(int(chunk * rate), 1)
    found = []
    for at in range(0, channels.shape[1], size):
        for k, signal in enumerate(channels):
            found += stream.feed(k, signal[at:at + size], at / rate)
    found += stream.close()
    return pd.DataFrame([dict(active=u.speaker, start_0=u.start, end_0=u.end, known=u.known) for u in found])


@pytest.mark.parametrize("chunk", [0.01, 0.037, 0.25, 1.0])
def test_every_chunk_size_finds_the_offline_utterances_within_a_frame(recording, chunk):
    channels, rate, offline, _ = recording
    live = _streamed(channels, rate, chunk).sort_values(["end_0", "active"], ignore_index=True)
    assert len(live) == len(offline) == 12 and (live["active"].to_numpy() == offline["active"].to_numpy()).all()
    for column in ("start_0", "end_0"):
        assert np.abs(live[column].to_numpy() - offline[column].to_numpy()).max() <= FRAME + 1e-9
    waited = live["known"] - live["end_0"]  # an end is known once 750 ms of silence follow it
    assert ((waited >= 0.75 - 1e-9) & (waited <= 0.75 + FRAME + 1e-9)).all()


def test_chunks_of_one_channel_can_run_ahead_of_the_others(recording):
    channels, rate, offline, _ = recording
    stream = StreamingVoiceActivity(len(channels), rate)
    half = channels.shape[1] // 2
    found = stream.feed(0, channels[0], 0.0)  # channel 0 all at once: nothing is decided before the others
    assert found == []
    for k in range(1, len(channels)):
        found += stream.feed(k, channels[k][:half], 0.0) + stream.feed(k, channels[k][half:], half / rate)
    found += stream.close()
    assert len(found) == len(offline)


def test_a_bad_channel_or_rate_is_refused():
    with pytest.raises(ValueError, match="channel 3"):
        StreamingVoiceActivity(2, 16000).feed(3, np.zeros(160))
    with pytest.raises(ValueError, match="sample rate"):
        StreamingVoiceActivity(2, 0)


@pytest.mark.parametrize("delay", [2.0, 0.5])
def test_the_acoustic_features_at_the_decision_are_the_offline_extractions(recording, delay):
    """openSMILE on the buffered audio from 2.5 s before the end to 0.5 s past it, once the
    end is known (in the worker's thread, as the stream runs it, while the buffer fills
    on), then the energy of the audio to the decision, give the features of the whole
    channel's descriptors, the after window cut at the decision time."""
    from topicutils.extraction import acoustics
    from topicutils.extraction.voice import MIN_SILENCE
    from topicutils.live.acoustics import LOOKAHEAD, AudioBuffer, VoiceWorker, features_at

    channels, rate, offline, _ = recording
    whole = [acoustics.descriptors(signal, rate) for signal in channels]
    buffer = AudioBuffer(len(channels), rate, seconds=10.0)  # far less than the session: a ring
    step = int(0.25 * rate)
    ending, deciding, compared, worker = list(offline.itertuples()), [], 0, VoiceWorker()
    for at in range(0, channels.shape[1], step):
        for k, signal in enumerate(channels):
            buffer.write(k, signal[at:at + step])
        heard = (at + step) / rate
        while ending and ending[0].end_0 + MIN_SILENCE <= heard:  # its end is known
            u = ending.pop(0)
            deciding.append((u, worker.submit(buffer, int(u.active), u.end_0)))
        while deciding and deciding[0][0].end_0 + delay + LOOKAHEAD <= heard:  # due, and its audio in
            u, voice = deciding.pop(0)
            live = features_at(buffer, int(u.active), u.end_0, delay, voice=voice.result())
            frames = whole[int(u.active)]
            expected = acoustics.utterance_features(frames[frames.index <= u.end_0 + delay + 1e-9], u.end_0)
            assert list(live) == list(expected)
            np.testing.assert_allclose(list(live.values()), list(expected.values()), atol=1e-9, equal_nan=True)
            now = features_at(buffer, int(u.active), u.end_0, delay)  # as if openSMILE ran at the decision
            np.testing.assert_array_equal(list(now.values()), list(live.values()))
            compared += 1
    worker.close()
    assert compared == len(offline)  # every decision, the last one too (the recording runs 3 s past it)
    with pytest.raises(ValueError, match="not in the buffer"):
        features_at(buffer, 0, 1.0)  # long gone from a 10 s buffer


@pytest.mark.parametrize("size", [1, 7, 50])
def test_the_noise_floor_is_numpys_percentile_of_the_last_frames_heard(size):
    """The running percentile equals ``np.nanpercentile`` of the last ``size`` values to
    the bit, ties, gaps (NaN) and a history with no number in it included."""
    from topicutils.live.voice import RunningPercentile

    values = np.round(np.random.default_rng(0).normal(-9, 2, size=400), 1)  # rounded: many ties
    values[::3] = np.nan
    values[100:180] = np.nan  # a long gap: longer than the history
    floor, got, expected = RunningPercentile(size), [], []
    for k, value in enumerate(values):
        floor.push(value)
        got.append(floor.value())
        window = values[max(0, k + 1 - size):k + 1]
        expected.append(np.percentile(window[~np.isnan(window)], 10) if (~np.isnan(window)).any() else np.nan)
    np.testing.assert_array_equal(got, expected)
    assert np.isnan(got[179]) and not np.isnan(got[-2])  # in the gap; after it (399 is a NaN)


def test_the_body_features_at_the_decision_are_the_offline_extractions(recording):
    from topicutils.extraction import body
    from topicutils.extraction.extract import _speaker_at
    from topicutils.live.body import BodyBuffer, features_at, speaker_at

    channels, _, offline, folder = recording
    joints = body.read_body_tracking(folder / "body.json")
    ids = body.match_bodies(joints, len(channels))
    whole = body.participant_signals(joints, ids, _speaker_at(offline))
    buffer = BodyBuffer(seconds=10.0)
    pending, compared = list(offline.itertuples()), 0
    for start in np.arange(0, joints["time"].max() + 0.5, 0.5):  # frames in half-second packets
        packet = joints[(joints["time"] >= start) & (joints["time"] < start + 0.5)]
        buffer.write(packet.iloc[::-1])  # out of order within a packet: the buffer keeps them by time
        now = start + 0.5
        while pending and pending[0].end_0 + 2.0 <= now - 1 / 30:
            u = pending.pop(0)
            known = [(r.active, r.start_0, r.end_0) for r in offline.itertuples() if r.start_0 <= u.end_0 + 2.0]
            live = features_at(buffer, ids, speaker_at(known, u.end_0 + 2.0), int(u.active), u.end_0)
            expected = body.utterance_features(whole, int(u.active), u.end_0)
            np.testing.assert_allclose(list(live.values()), list(expected.values()), atol=1e-9, equal_nan=True)
            compared += 1
    assert compared >= len(offline) - 1
    with pytest.raises(ValueError, match="no longer in the buffer"):
        buffer.read(0.0, 1.0)  # long gone from a 10 s buffer


def test_body_frames_without_the_joints_the_features_read_are_refused_by_name():
    from topicutils.live.body import COLUMNS, BodyBuffer

    buffer = BodyBuffer()
    with pytest.raises(ValueError, match=r"lack the columns \['body_id', 'HAND_LEFT_x'"):
        buffer.write(pd.DataFrame({"time": [0.0], "PELVIS_x": [0.1]}))
    frames = pd.DataFrame({c: [0.0] for c in COLUMNS}).assign(tracker=["azure"])
    with pytest.raises(ValueError, match=r"columns \['tracker'\] that are not numbers"):
        buffer.write(frames)
    assert buffer.latest == -np.inf  # nothing was kept


@pytest.mark.parametrize("chunk", [0.01, 0.037, 0.1, 0.3])
def test_every_body_frame_comes_with_one_chunk_of_audio(recording, chunk):
    from topicutils.extraction import body
    from topicutils.live.body import frames_with

    channels, rate, _, folder = recording
    joints = body.read_body_tracking(folder / "body.json")
    size = int(chunk * rate)
    parts = [frames_with(joints, at, size, rate) for at in range(0, channels.shape[1], size)]
    together = pd.concat(parts)
    assert len(together) == len(joints) and not together.index.duplicated().any()  # 1/30 s frames on 0.1 s edges too


def test_the_event_table_times_each_event_by_its_chunk_and_meets_the_offline_replay():
    from topicutils.live.events import against_offline, event_table, timing
    from topicutils.live.stream import Event

    decision = {"speaker": 0, "start": 1.0, "end": 3.27, "decision": "not appropriate", "rule": "not appropriate",
                "probabilities": {"not appropriate": 0.75, "appropriate/needed": 0.25}}
    chunks = [([Event("utterance_ended", 3.27, 4.1, {"speaker": 0, "start": 1.0, "end": 3.27})], 0.070),
              ([], 0.002), ([Event("decision", 5.27, 5.3, decision)], 0.025)]
    events = event_table(chunks)
    assert events["kind"].tolist() == ["utterance_ended", "decision"]
    assert events["call_ms"].round(6).tolist() == [70.0, 25.0] and events["ended_in_call"].tolist() == [True, False]
    assert events.loc[1, "p_change"] == pytest.approx(0.25)
    session = pd.DataFrame({"end": [1e9 + 3.27], "end_0": [3.27]})
    timeline = pd.DataFrame({"end": [1e9 + 3.27], "decision": ["appropriate/needed"], "p_change": [0.6]})
    compared = against_offline(events, session, timeline)
    assert compared[["end_live", "end_offline", "same"]].values.tolist() == [[3.27, 3.27, False]]
    with pytest.raises(ValueError, match="decided 1 utterances, the offline replay 2"):
        against_offline(events, pd.concat([session] * 2), pd.concat([timeline] * 2))
    timed = timing(events, seconds_streamed=10.0, seconds_spent=0.097)
    assert timed["real_time_factor"] == pytest.approx(10 / 0.097) and timed["decision_ms_p99"] == pytest.approx(25.0)
    assert timed["ended_ms_p50"] == pytest.approx(70.0) and timed["lag_ms_max"] == pytest.approx(30.0)
