"""A moderator that knows the discussion's state: it keeps the state itself from the robot's
events, as the dataset's batch computation does, and it saves, exports and refuses as the others."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from topicutils.data.dataset import PAPER_VARIANT, load_utterances
from topicutils.data.features import FEATURE_COLUMNS
from topicutils.data.state import STATE_COLUMNS, StateTracker, load_with_state
from topicutils.robot.moderator import Moderator, ModeratorError, train_moderator
from topicutils.robot.replay import judge, replay

HELD_OUT = "2022-06-29_08-18-34"


@pytest.fixture(scope="module")
def utterances(real_data):
    return load_with_state(real_data, 2.0, **PAPER_VARIANT)


@pytest.fixture(scope="module")
def knows(utterances):
    sessions = sorted(set(utterances["session"]) - {HELD_OUT})
    return train_moderator(utterances, model="RF-cw", features="all+state", sessions=sessions, quick=True, n_jobs=1)


def test_the_moderator_keeps_the_state_the_dataset_gives(knows, utterances, monkeypatch):
    seen = {}
    observe = StateTracker.observe

    def spy(self, utterance):
        state = observe(self, utterance)
        seen[utterance.name] = state
        return state

    monkeypatch.setattr(StateTracker, "observe", spy)
    session = utterances[utterances["session"] == HELD_OUT]
    timeline = replay(knows, session)
    assert len(timeline) == len(seen) == len(session)
    online = pd.DataFrame.from_dict(seen, orient="index")[list(STATE_COLUMNS)].sort_index()
    pd.testing.assert_frame_equal(online, session[list(STATE_COLUMNS)].sort_index(), check_dtype=False)
    assert knows.reads_state and knows.delay == 2.0 and knows.unscaled.sum() == len(STATE_COLUMNS)


def test_with_the_state_it_catches_more_topic_ends_than_the_rule(knows, utterances):
    timeline = replay(knows, utterances[utterances["session"] == HELD_OUT])
    model, rule = judge(timeline, "decision"), judge(timeline, "rule")
    assert model["caught_share"] > rule["caught_share"] and model["untimely_share"] < 0.5


def test_its_file_and_its_onnx_graph_decide_as_it_does(knows, utterances, tmp_path):
    session = utterances[utterances["session"] == HELD_OUT]
    again = Moderator.load(knows.save(tmp_path / "knows.skops"))
    assert again.delay == knows.delay and (again.unscaled == knows.unscaled).all()
    first, second = replay(knows, session), replay(again, session)
    pd.testing.assert_frame_equal(first, second)
    fast = Moderator.load(tmp_path / "knows.skops").use_onnx()
    np.testing.assert_allclose(replay(fast, session)["p_change"], first["p_change"], atol=1e-5)


def test_what_it_cannot_take_is_named(knows, utterances, real_data, tmp_path):
    row = utterances[utterances["session"] == HELD_OUT].iloc[0]
    knows.start(utterances.loc[utterances["session"] == HELD_OUT, "participant"].unique())
    with pytest.raises(ModeratorError, match="end_0"):
        knows.decide(row.drop("end_0"))
    with pytest.raises(ModeratorError, match="duration_pause"):
        knows.decide(row.drop("duration_pause"))
    plain = load_utterances(real_data, **PAPER_VARIANT)
    with pytest.raises(ModeratorError, match="load_with_state"):
        train_moderator(plain, model="RF-cw", features="all+state", quick=True)
    with pytest.raises(ModeratorError, match="another delay"):
        train_moderator(utterances, model="RF-cw", features="state", quick=True, delay=1.0)
    whole = load_with_state(real_data, 2.0)
    last = whole[whole["session"] == "2022-08-22_11-08-31"]  # the recording ends without a pause
    with pytest.raises(ModeratorError, match="no pause"):
        replay(knows, last)
    with pytest.raises(ModeratorError, match="start"):
        Moderator.load(knows.save(tmp_path / "fresh.skops")).new_topic()  # no discussion begun


def test_the_decide_process_takes_the_robots_events(knows, utterances, tmp_path):
    saved = knows.save(tmp_path / "knows.skops")
    rows = utterances[utterances["session"] == HELD_OUT].sort_values("end_0").head(3)
    fields = list(FEATURE_COLUMNS) + ["participant", "amount_speech", "duration_pause", "start_0", "end_0"]
    said = [json.dumps({k: (v.item() if hasattr(v, "item") else v) for k, v in row[fields].items()})
            for _, row in rows.iterrows()]
    lines = [json.dumps({"discussion": list(rows["participant"].unique())}), said[0], '{"topic": "robots at home"}',
             said[1], '{"follow_up": 1}', said[2].replace('"start_0": ', '"start_0": null, "x": ')]
    done = subprocess.run([sys.executable, "-m", "topicutils", "decide", "--model", str(saved)], input="\n".join(lines),
                          capture_output=True, text=True, timeout=120, check=False)
    replies = [json.loads(line) for line in done.stdout.splitlines()]
    assert done.returncode == 0 and len(replies) == len(lines)
    assert replies[1]["decision"] and replies[2] == {"topic": "robots at home"} and replies[4] == {"follow_up": 1}
    assert "start_0" in replies[5]["error"] and replies[5]["line"] == 6
