"""The sequence moderator (GRU): decisions on a session it never saw, its file, ONNX, bad input."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
import torch

from topicutils.data.features import SEQUENCE_SIGNALS
from topicutils.data.sequences import sequence_column
from topicutils.robot.moderator import ModeratorError
from topicutils.robot.sequence_moderator import SequenceModerator, sequence_utterance, train_sequence_moderator

from conftest import synthetic_sequences, synthetic_utterances

GRID = {"hidden_size": [8], "batch_size": [32], "max_epochs": [40], "learning_rate": [3e-3]}


@pytest.fixture(scope="module")
def data():
    table = synthetic_utterances(n_sessions=6, signal=3.0)
    return table, synthetic_sequences(table)


@pytest.fixture(scope="module")
def moderator(data):
    table, sequences = data
    return train_sequence_moderator(table, sequences, sessions=[f"s{i:02d}" for i in range(5)], grid=GRID, n_jobs=1)


def _session(data, name="s05"):
    table, sequences = data
    rows = table[table["session"] == name]
    return [sequence_utterance(row, sequences.loc[i]) for i, row in rows.iterrows()], rows


def _decide_all(robot, utterances, participants):
    robot.start(participants)
    return [robot.decide(u) for u in utterances]


def test_decisions_on_a_session_it_never_saw_find_the_planted_signal(moderator, data):
    utterances, rows = _session(data)
    assert "s05" not in moderator.metadata["training_sessions"]
    decisions = _decide_all(moderator, utterances, rows["participant"].unique())
    said = np.array([d.change for d in decisions])
    truth = (rows["label"].astype(str) != "not appropriate").to_numpy()
    assert (said == truth).mean() > 0.8  # the class is planted after the end in three signals
    assert all(d.rule in ("not appropriate", "appropriate/needed") for d in decisions)


def test_a_saved_file_reads_back_to_the_same_decisions_and_tampering_is_refused(moderator, data, tmp_path):
    utterances, rows = _session(data)
    path = moderator.save(tmp_path / "gru.zip")
    again = SequenceModerator.load(path)
    first = _decide_all(moderator, utterances[:10], rows["participant"].unique())
    second = _decide_all(again, utterances[:10], rows["participant"].unique())
    for a, b in zip(first, second):
        assert a.probabilities == pytest.approx(b.probabilities, abs=1e-6)
    (tmp_path / "bad.zip").write_bytes(path.read_bytes()[:200])
    with pytest.raises(ModeratorError, match="not a readable sequence-moderator file"):
        SequenceModerator.load(tmp_path / "bad.zip")

    class Payload:  # a pickle that would run code when loaded
        def __reduce__(self):
            return (print, ("this must never run",))

    evil = io.BytesIO()
    torch.save({"stack.w_input": Payload()}, evil)
    with zipfile.ZipFile(path) as original, zipfile.ZipFile(tmp_path / "evil.zip", "w") as forged:
        forged.writestr("moderator.json", original.read("moderator.json"))
        forged.writestr("network.pt", evil.getvalue())
    with pytest.raises(ModeratorError, match="its network does not load"):
        SequenceModerator.load(tmp_path / "evil.zip")


def test_onnx_gives_the_same_probabilities(moderator, data, tmp_path):
    import onnxruntime

    session = onnxruntime.InferenceSession(str(moderator.to_onnx(tmp_path / "gru.onnx")), providers=["CPUExecutionProvider"])
    z = np.random.default_rng(0).normal(size=(20, 17, len(SEQUENCE_SIGNALS))).astype(np.float32)
    with torch.no_grad():
        expected = moderator.decision(torch.from_numpy(z)).numpy()
    np.testing.assert_allclose(session.run(None, {"Z": z})[0], expected, atol=1e-5)
    utterances, rows = _session(data)
    torch_way = _decide_all(moderator, utterances[:5], rows["participant"].unique())
    onnx_way = _decide_all(SequenceModerator.load(moderator.save(tmp_path / "m.zip")).use_onnx(), utterances[:5],
                           rows["participant"].unique())
    for a, b in zip(torch_way, onnx_way):
        assert a.probabilities == pytest.approx(b.probabilities, abs=1e-5)


def test_with_no_prior_the_last_utterance_is_z_scored_with_the_whole_sessions_statistics(moderator, data):
    utterances, rows = _session(data)
    speaker = rows["participant"].iloc[0]
    mine = [u for u in utterances if u["participant"] == speaker]
    robot = SequenceModerator(moderator.signals, moderator.classes, moderator.task, moderator.decision,
                              moderator.prior_mean, moderator.prior_var, prior_weight=0.0)
    robot.start([speaker])
    for u in mine:
        robot.decide(u)
    samples = np.concatenate([np.array([u[s] for s in moderator.signals]).T for u in mine])  # (utterances × 17, 47)
    stats = robot._session[speaker]
    np.testing.assert_allclose(stats.mean, samples.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(np.sqrt(stats.sum_squares / stats.weight), samples.std(axis=0), atol=1e-9)


def test_bad_utterances_get_clear_errors(moderator, data):
    utterances, rows = _session(data)
    moderator.start(rows["participant"].unique())
    good = utterances[0]
    with pytest.raises(ModeratorError, match="lacks 1 field"):
        moderator.decide({k: v for k, v in good.items() if k != SEQUENCE_SIGNALS[3]})
    with pytest.raises(ModeratorError, match="has 16 samples; every signal needs 17"):
        moderator.decide(good | {SEQUENCE_SIGNALS[0]: good[SEQUENCE_SIGNALS[0]][:16]})
    with pytest.raises(ModeratorError, match="not finite"):
        moderator.decide(good | {SEQUENCE_SIGNALS[5]: [np.nan] * 17})
    with pytest.raises(ModeratorError, match="unknown speaker"):
        moderator.decide(good | {"participant": "nobody"})
    with pytest.raises(ModeratorError, match="not a sequence model"):
        train_sequence_moderator(*data, model="RF")
    assert sequence_column(SEQUENCE_SIGNALS[0], 0) in data[1].columns


def test_the_decide_process_takes_a_sequence_moderator(moderator, data, tmp_path):
    import json
    import subprocess
    import sys

    utterances, rows = _session(data)
    path = moderator.save(tmp_path / "gru.zip")
    lines = [json.dumps({"discussion": list(rows["participant"].unique())}), json.dumps(utterances[0]),
             json.dumps(utterances[1] | {SEQUENCE_SIGNALS[2]: [1.0] * 3}), "not json", json.dumps(utterances[2])]
    completed = subprocess.run([sys.executable, "-m", "topicutils", "decide", "--model", str(path)],
                               input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=120)
    replies = [json.loads(line) for line in completed.stdout.splitlines()]
    assert completed.returncode == 0 and len(replies) == 5
    assert replies[1]["decision"] in moderator.classes and "has 3 samples" in replies[2]["error"]
    assert replies[3]["line"] == 4 and replies[4]["decision"] in moderator.classes
