"""The discussion's state: found from the data as the module says, and blind to the future."""

import numpy as np
import pandas as pd
import pytest
from sklearn.ensemble import RandomForestClassifier
from sklearn.metrics import f1_score
from sklearn.model_selection import GroupKFold, cross_val_predict

from topicutils.data.dataset import DatasetError, load_utterances
from topicutils.data.features import FEATURE_COLUMNS
from topicutils.data.state import STATE_COLUMNS, decision_order, discussion_state, topic_check, topic_starts, with_state


@pytest.fixture(scope="module")
def full(real_data):
    return load_utterances(real_data, include_unlabelled=True)


def _future_changed(session: pd.DataFrame, i, delay: float, rng) -> pd.DataFrame:
    """A copy of one session's rows with everything the robot cannot know at utterance
    ``i``'s decision (``delay`` after its end) changed: the later rows (every value, their
    ends kept later), every pause past the decision time, the robot's turns after it, and
    every later annotation."""
    changed = session.copy()
    decided = session.at[i, "end_0"] + delay
    later = session["end_0"] > session.at[i, "end_0"]
    n = int(later.sum())
    changed.loc[later, "end_0"] = session.at[i, "end_0"] + rng.uniform(0.01, 50, n)
    changed.loc[later, "start_0"] = changed.loc[later, "end_0"] - rng.uniform(0.1, 20, n)
    changed.loc[later, "amount_speech"] = rng.uniform(0, 200, n)
    changed.loc[later, "next_speaker"] = rng.choice([-1.0, 0.0, 1.0], n)
    changed.loc[later, list(FEATURE_COLUMNS)] = rng.normal(size=(n, len(FEATURE_COLUMNS)))
    unknown = (session["end_0"] + session["duration_pause"] > decided) & ~later  # pauses still going on
    known_so_far = decided - session.loc[unknown, "end_0"]
    changed.loc[unknown, "duration_pause"] = known_so_far + rng.uniform(0.01, 10, int(unknown.sum()))
    changed.loc[unknown, "next_speaker"] = rng.choice([-1.0, 0.0, 1.0], int(unknown.sum()))
    changed.loc[later, "duration_pause"] = rng.uniform(0, 10, n)
    changed["label"] = changed["label"].where(~later, changed["label"].sample(frac=1, random_state=0).to_numpy())
    return changed


@pytest.mark.parametrize("delay", [0.0, 0.5, 2.0])
def test_no_feature_looks_past_the_decision(full, delay):
    rng = np.random.default_rng(0)
    session = full[full["session"] == "2022-06-27_11-03-43"]
    before = discussion_state(session, delay)
    moved_pauses = 0
    for i in session.sample(12, random_state=1).index:
        changed = _future_changed(session, i, delay, rng)
        after = discussion_state(changed, delay)
        known = session["end_0"] <= session.at[i, "end_0"]
        pd.testing.assert_frame_equal(after[known], before[known])
        moved_pauses += int((changed.loc[known, "duration_pause"] != session.loc[known, "duration_pause"]).sum())
    assert moved_pauses > 0  # the change reached pauses the features read: a capless pause would have moved


def test_a_feature_of_the_future_would_be_caught(full, monkeypatch):
    """The check has teeth: the pause uncapped, which runs past the decision, is caught."""
    from topicutils.data import state as module

    monkeypatch.setitem(module.STATE_FEATURES, "state_silence",
                        lambda rows, delay: rows["duration_pause"].to_numpy(float))
    rng = np.random.default_rng(0)
    session = full[full["session"] == "2022-06-27_11-03-43"]
    before = discussion_state(session, 2.0)
    i = session.index[session["duration_pause"] > 2.5][0]
    after = discussion_state(_future_changed(session, i, 2.0, rng), 2.0)
    assert after.at[i, "state_silence"] != before.at[i, "state_silence"]


def test_topics_begin_where_the_count_of_speech_falls_after_a_robot_turn(full):
    starts = topic_starts(full)
    assert starts.groupby(full["session"]).sum().min() >= 1
    check = topic_check(full)
    assert check["starts_without_robot"].sum() == 0
    assert (check["topics"] == check["changes"] + 1).all()  # every topic but the first follows a change
    assert (check["follow_ups"] >= 0).all()
    ordered = decision_order(full)
    ordered = ordered[ordered["amount_speech"].notna()]
    within = ~topic_starts(ordered)
    grows = ordered["amount_speech"].diff()[within & ordered["session"].eq(ordered["session"].shift())]
    assert (grows >= -1e-6).all()


def test_the_robot_changed_topic_mostly_where_the_annotator_agreed(full):
    check = topic_check(full)
    agreed = check["changed after appropriate"].sum() + check["changed after needed"].sum()
    assert agreed > 2 * check["changed after not appropriate"].sum()


def test_the_silence_is_the_pause_capped_at_the_delay(full):
    at_once = discussion_state(full, 0.0)["state_silence"]
    assert (at_once.dropna() == 0).all()
    state = discussion_state(full, 1.0)
    pause = full["duration_pause"]
    assert np.allclose(state["state_silence"], np.minimum(pause, 1.0), equal_nan=True)
    assert state["state_silence"].isna().sum() == pause.isna().sum() == 1


def test_counts_restart_with_each_topic(full):
    state = discussion_state(full)
    starts = topic_starts(full)
    assert (state.loc[starts, "state_topic_utterances"] == 1).all()
    assert (state.loc[starts, "state_topic_prompts"] == 0).all()
    own = full.loc[starts, "end_0"] - full.loc[starts, "start_0"]
    np.testing.assert_allclose(state.loc[starts, "state_topic_seconds"], own)
    index = state.loc[decision_order(full).index, "state_topic_index"]
    assert (index.groupby(full["session"]).diff().dropna().isin([0, 1])).all()  # one topic after another


def test_state_is_matched_to_a_filtered_table_by_utterance(full, real_data):
    labelled = load_utterances(real_data)
    table = with_state(labelled, full)
    assert list(table.columns[-len(STATE_COLUMNS):]) == list(STATE_COLUMNS) and len(table) == len(labelled)
    direct = discussion_state(full).loc[full["label"].notna()]
    np.testing.assert_array_equal(table[list(STATE_COLUMNS)].to_numpy(), direct.to_numpy())


def test_bad_input_is_named(full):
    broken = full.copy()
    row = broken.index[broken["label"].notna()][5]
    broken.loc[row, "amount_speech"] = np.nan
    with pytest.raises(DatasetError, match=rf"{broken.at[row, 'session']}.*amount_speech"):
        discussion_state(broken)
    with pytest.raises(DatasetError, match="lack the column"):
        discussion_state(full.drop(columns="next_speaker"))
    with pytest.raises(ValueError, match="delay"):
        discussion_state(full, -1)
    with pytest.raises(DatasetError, match="not among the full sessions"):
        with_state(full, full.iloc[10:])


def test_with_the_state_shuffled_labels_score_at_chance_and_real_ones_do_not(full, real_data):
    table = with_state(load_utterances(real_data), full)
    X = table[list(FEATURE_COLUMNS) + list(STATE_COLUMNS)].fillna(0)
    y = table["label"].astype(str).to_numpy()
    shuffled = np.random.default_rng(0).permutation(y)
    model = RandomForestClassifier(n_estimators=60, min_samples_leaf=3, class_weight="balanced", random_state=0)
    folds = GroupKFold(n_splits=5)
    f1 = {name: f1_score(labels, cross_val_predict(model, X, labels, groups=table["session"], cv=folds),
                         average="macro") for name, labels in (("real", y), ("shuffled", shuffled))}
    assert f1["shuffled"] < 0.40 and f1["real"] > 0.45, f1


def test_the_robot_keeps_the_same_state_online_from_its_own_events(full):
    from topicutils.data.state import StateTracker, robot_events

    batch = discussion_state(full, 1.5)
    for _, session in full.groupby("session"):
        tracker = StateTracker(int(session["group_size"].iloc[0]), delay=1.5)
        for kind, index in robot_events(session):
            if kind == "topic":
                tracker.new_topic()
            elif kind == "follow_up":
                tracker.follow_up()
            elif np.isfinite(session.at[index, "duration_pause"]) and np.isfinite(session.at[index, "amount_speech"]):
                online = tracker.observe(session.loc[index])
                assert online == pytest.approx(batch.loc[index].to_dict()), (kind, index)
            else:  # the unlabelled first utterances have no count of speech, a last one no pause
                with pytest.raises(ValueError, match="amount_speech|duration_pause"):
                    tracker.observe(session.loc[index])
                tracker.utterances += 1  # as the batch counts it
                tracker.began = session.at[index, "start_0"] if tracker.began is None else tracker.began
