"""The moderator a robot runs: online normalisation, decisions, its file, its process interface."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pandas as pd
import pytest

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.data.features import feature_set
from topicutils.robot.moderator import FixedStats, Moderator, ModeratorError, OnlineStats, train_moderator
from topicutils.robot.replay import judge, replay
from topicutils.studies.sessionwise import topic_ends

HELD_OUT = "2022-06-29_08-18-34"


@pytest.fixture(scope="module")
def utterances(real_data):
    return load_utterances(real_data, **PAPER_VARIANT)


@pytest.fixture(scope="module")
def moderator(utterances):
    sessions = sorted(set(utterances["session"]) - {HELD_OUT})
    return train_moderator(utterances, sessions=sessions, quick=True, balance_on="acoustic_energy_max_after", n_jobs=1)


@pytest.fixture(scope="module")
def saved(moderator, tmp_path_factory):
    return moderator.save(tmp_path_factory.mktemp("moderator") / "moderator.skops")


def test_online_statistics_move_from_the_population_to_the_speaker():
    rng = np.random.default_rng(0)
    x = rng.normal(10, 2, size=(200, 3))
    stats = OnlineStats(np.zeros(3), np.ones(3), prior_weight=5)
    for row in x:
        stats.update(row)
    prior = np.concatenate([np.zeros((5, 3)), x])  # as 5 pseudo-utterances at the prior mean, with its spread
    np.testing.assert_allclose(stats.mean, prior.mean(axis=0))
    np.testing.assert_allclose(stats.zscore(x[-1]), (x[-1] - stats.mean) / np.sqrt(stats.sum_squares / 205))
    assert np.allclose(stats.mean, 10, atol=0.5)  # after 200 utterances, the speaker's own mean
    fresh = OnlineStats(np.zeros(3), np.ones(3), prior_weight=5)
    fresh.update(np.array([np.nan, 1.0, 1.0]))  # a missing value leaves its feature's statistics alone
    assert fresh.mean[0] == 0 and fresh.weight.tolist() == [5, 6, 6]


def test_decisions_on_a_session_it_never_saw_beat_the_robots_rule(moderator, utterances):
    timeline = replay(moderator, utterances[utterances["session"] == HELD_OUT])
    model, rule = judge(timeline, "decision"), judge(timeline, "rule")
    assert len(timeline) == (utterances["session"] == HELD_OUT).sum()
    assert model["caught_share"] > rule["caught_share"]  # the rule (60 s, 2 s) catches few topic ends
    assert model["untimely_share"] < 0.5  # and the model does not simply always say "change"


def test_a_moderator_file_reads_back_to_the_same_decisions(moderator, saved, utterances):
    again = Moderator.load(saved)
    rows = utterances[utterances["session"] == HELD_OUT].head(10)
    first, second = moderator.start(rows["participant"].unique()), again.start(rows["participant"].unique())
    for _, row in rows.iterrows():
        assert first.decide(row) == second.decide(row)
    meta = again.metadata
    assert HELD_OUT not in meta["training_sessions"] and len(meta["training_sessions"]) == 24
    assert again.features == feature_set("all") and meta["versions"]["scikit-learn"]


def test_a_tampered_foreign_or_missing_file_is_refused(saved, tmp_path):
    broken = tmp_path / "broken.skops"
    broken.write_bytes(saved.read_bytes()[:500])
    with pytest.raises(ModeratorError, match="not a readable moderator file"):
        Moderator.load(broken)
    import skops.io as sio
    foreign = tmp_path / "foreign.skops"
    sio.dump({"format": 1, "payload": pd.Timestamp("2020-01-01")}, foreign)  # a type no moderator has
    with pytest.raises(ModeratorError, match="refused unread"):
        Moderator.load(foreign)
    old = tmp_path / "old.skops"
    sio.dump({"format": 0}, old)
    with pytest.raises(ModeratorError, match="layout 0"):
        Moderator.load(old)
    with pytest.raises(ModeratorError, match="no such moderator file"):
        Moderator.load(tmp_path / "none.skops")
    assert zipfile.is_zipfile(saved)


def test_bad_utterances_and_speakers_get_clear_errors(moderator, utterances):
    row = utterances[utterances["session"] == HELD_OUT].iloc[0].to_dict()
    robot = moderator.start([row["participant"]])
    with pytest.raises(ModeratorError, match="lacks 1 field"):
        robot.decide({k: v for k, v in row.items() if k != "acoustic_energy_max_after"})
    with pytest.raises(ModeratorError, match="not finite"):
        robot.decide(row | {"acoustic_energy_max_after": float("nan")})
    with pytest.raises(ModeratorError, match="not a number"):
        robot.decide(row | {"acoustic_energy_max_after": "loud"})
    with pytest.raises(ModeratorError, match="unknown speaker 'stranger'"):
        robot.decide(row | {"participant": "stranger"})
    assert robot.decide(row).rule in ("not appropriate", "appropriate/needed")


def test_replaying_a_training_session_is_refused(moderator, utterances):
    trained_on = moderator.metadata["training_sessions"][0]
    with pytest.raises(ModeratorError, match="trained on session"):
        replay(moderator, utterances[utterances["session"] == trained_on])


def test_topic_ends_are_runs_of_possible_changes():
    labels = pd.Series(["not appropriate", "appropriate", "needed", "not appropriate", "needed"])
    assert topic_ends(labels) == [(1, 2), (4, 4)]
    timeline = pd.DataFrame({"label": labels, "end": [0.0, 1, 2, 3, 4],
                             "decision": ["appropriate/needed", "not appropriate", "appropriate/needed",
                                          "not appropriate", "not appropriate"]})
    result = judge(timeline)
    assert (result["untimely"], result["caught"], result["mean_lag_utterances"]) == (1, 1, 1.0)


def test_the_decide_process_answers_every_line_and_survives_bad_ones(saved, utterances):
    rows = utterances[utterances["session"] == HELD_OUT].head(3)
    good = json.dumps({k: (None if pd.isna(v) else v) for k, v in rows.iloc[0].to_dict().items()}, default=str)
    lines = [json.dumps({"discussion": list(rows["participant"].unique())}), good, "not json", '{"participant": "x"}',
             good.replace('"acoustic_energy_max_after": ', '"acoustic_energy_max_after": NaN, "x": '), good]
    done = subprocess.run([sys.executable, "-m", "topicutils", "decide", "--model", str(saved)], input="\n".join(lines),
                          capture_output=True, text=True, timeout=120)
    replies = [json.loads(line) for line in done.stdout.splitlines()]
    assert done.returncode == 0 and len(replies) == len(lines)
    assert "discussion" in replies[0] and replies[1]["decision"] and replies[5]["decision"]
    assert replies[2]["line"] == 3 and "not JSON" in replies[2]["error"]
    assert "lacks" in replies[3]["error"] and "not finite" in replies[4]["error"]


def test_the_onnx_export_gives_the_same_probabilities(moderator, tmp_path):
    import onnxruntime

    session = onnxruntime.InferenceSession(str(moderator.to_onnx(tmp_path / "m.onnx")), providers=["CPUExecutionProvider"])
    z = np.random.default_rng(0).normal(size=(40, len(moderator.features))).astype(np.float32)
    label, probabilities = session.run(None, {"X": z})
    expected = moderator.inference.predict_proba(pd.DataFrame(z.astype(float), columns=moderator.features))
    np.testing.assert_allclose(probabilities, expected, atol=1e-5)
    clear = np.abs(expected[:, 0] - expected[:, 1]) > 1e-5  # a tie within float32's precision may go either way
    assert list(label[clear]) == list(np.asarray(moderator.classes)[expected.argmax(axis=1)][clear]) and clear.sum() > 30


def test_offline_normalisation_uses_the_whole_session_and_online_does_not(moderator, utterances):
    session = utterances[utterances["session"] == HELD_OUT].sort_values("end")  # the order replay decides in
    online, offline = replay(moderator, session), replay(moderator, session, offline=True)
    assert len(online) == len(offline) and not np.allclose(online["p_change"], offline["p_change"])
    later = session.iloc[len(session) // 2:]  # online, the first half's decisions do not depend on the second half
    changed = pd.concat([session.iloc[:len(session) // 2], later.assign(**{c: later[c] * 3 for c in moderator.features})])
    np.testing.assert_allclose(replay(moderator, changed)["p_change"].iloc[:len(session) // 2],
                               online["p_change"].iloc[:len(session) // 2])


def test_a_block_of_samples_counts_as_its_rows_one_by_one():
    x = np.random.default_rng(2).normal(3, 2, size=(17, 4))
    with_gap = x.copy()
    with_gap[5, 1] = np.nan  # a missing sample takes the row-by-row path
    for rows in (x, with_gap):
        one_by_one, at_once = (OnlineStats(np.ones(4), np.full(4, 2.0), prior_weight=5) for _ in range(2))
        for row in rows:
            one_by_one.update(row)
        at_once.update_many(rows)
        for name in ("weight", "mean", "sum_squares"):
            np.testing.assert_allclose(getattr(at_once, name), getattr(one_by_one, name))
    fixed = FixedStats(x)
    fixed.update_many(x + 100)  # the offline statistics do not move
    np.testing.assert_allclose(fixed.mean, x.mean(axis=0))


def test_online_statistics_end_where_the_offline_ones_are():
    x = np.random.default_rng(1).normal(3, 2, size=(30, 4))
    online = OnlineStats(np.zeros(4), np.ones(4), prior_weight=0)  # no prior: only the speaker's utterances
    for row in x:
        online.update(row)
    offline = FixedStats(x)  # the paper's: the whole session at once
    np.testing.assert_allclose(online.mean, offline.mean)
    np.testing.assert_allclose(online.zscore(x[-1]), offline.zscore(x[-1]))  # the session's last utterance


def test_the_onnx_backend_decides_as_scikit_learn_does_and_the_rule_as_its_class(moderator, utterances):
    from topicutils.models.baselines import SpeechPauseHeuristic

    session = utterances[utterances["session"] == HELD_OUT].sort_values("end")
    sklearn_run = replay(moderator, session)
    fast = Moderator(moderator.features, moderator.classes, moderator.task, moderator.inference, moderator.prior_mean,
                     moderator.prior_var, moderator.constant, moderator.prior_weight, None, moderator.metadata).use_onnx()
    onnx_run = replay(fast, session)
    assert fast.backend == "onnx" and moderator.backend == "sklearn"
    np.testing.assert_allclose(onnx_run["p_change"], sklearn_run["p_change"], atol=1e-5)
    rule = SpeechPauseHeuristic().fit(None).predict(utterances)
    mine = [moderator._rule_decision(s, p) for s, p in zip(utterances["amount_speech"], utterances["duration_pause"])]
    assert list(rule) == mine


def test_a_class_weighted_moderator_chooses_its_threshold_on_sessions_it_was_not_tuned_on(utterances, monkeypatch):
    from topicutils.robot import moderator as module

    seen = {}
    real = module.FoldGridSearchCV.fit

    def spy(self, X, y):  # the tuning folds: whole sessions on one side
        sessions = utterances.loc[utterances["session"] != HELD_OUT, "session"].to_numpy()
        seen["folds"] = [(set(sessions[t]), set(sessions[v])) for t, v in self.cv]
        return real(self, X, y)

    monkeypatch.setattr(module.FoldGridSearchCV, "fit", spy)
    sessions = sorted(set(utterances["session"]) - {HELD_OUT})
    # the class-weighted logistic regression: its probabilities, as a forest's, and fast to train
    strict = train_moderator(utterances, model="LR", sessions=sessions, quick=True, cost_untimely=3.0, n_jobs=1)
    assert all(not train & val for train, val in seen["folds"]) and len(seen["folds"]) == 5
    assert "balance" not in strict.inference.named_steps and strict.metadata["balance_on"] is None
    lenient = train_moderator(utterances, model="LR", sessions=sessions, quick=True, cost_untimely=0.3, n_jobs=1)
    assert strict.threshold > 0.5 > lenient.threshold  # dearer untimely changes: a stricter threshold
    timeline = {name: replay(m, utterances[utterances["session"] == HELD_OUT]) for name, m in
                (("strict", strict), ("lenient", lenient))}
    assert judge(timeline["strict"], "decision")["untimely_share"] < judge(timeline["lenient"], "decision")["untimely_share"]
    with pytest.raises(ModeratorError, match="without threshold"):
        train_moderator(utterances, sessions=sessions, quick=True, cost_untimely=2.0, threshold=0.6)


def test_the_default_model_is_the_recorded_best_on_unseen_sessions():
    from topicutils.models.registry import MODELS
    from topicutils.report.reproduction import SESSIONWISE_RECORD
    from topicutils.robot.moderator import DEFAULT_MODEL

    summary = pd.DataFrame(json.loads(SESSIONWISE_RECORD.read_text())["records"]["09_generalization"]["summary"])
    trainable = [name for name, spec in MODELS.items()  # what train_moderator takes
                 if spec.kind == "learned" and spec.inputs == "aggregated" and not spec.stacked]
    step1 = summary[(summary["task"] == "step1") & summary["model"].isin(trainable)]
    assert DEFAULT_MODEL == step1.loc[step1["mean"].idxmax(), "model"]
