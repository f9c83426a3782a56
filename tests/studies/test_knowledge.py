"""The state study: one run per feature set, models named by their set, the rule and chance
once; shuffled labels at chance with the state; the confound's rows left out as the rule says."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sklearn.model_selection import LeaveOneGroupOut

from topicutils.data.features import feature_set
from topicutils.data.state import STATE_COLUMNS
from topicutils.experiments.runner import ExperimentRunner, grid
from topicutils.models.registry import MODELS
from topicutils.protocol.splits import SessionSplit
from topicutils.studies.generalization import prediction_table
from topicutils.studies.knowledge import (
    ablation_effects,
    ablation_sets,
    grid_text,
    labelled,
    light_grids,
    rule_fired,
    run_state_study,
    without_the_rule,
)
from topicutils.studies.sessionwise import session_scores

from conftest import synthetic_utterances


def _with_planted_state(signal: float = 3.0, seed: int = 0) -> pd.DataFrame:
    """Synthetic utterances whose 88 features carry no class and whose state does."""
    table = synthetic_utterances(n_sessions=5, signal=0.0, seed=seed)
    rng = np.random.default_rng(seed)
    codes = table["label"].cat.codes.to_numpy()
    state = pd.DataFrame(rng.normal(size=(len(table), len(STATE_COLUMNS))), columns=list(STATE_COLUMNS))
    state["state_topic_prompts"] += signal * codes
    return pd.concat([table, state], axis=1)


def _runner(table) -> ExperimentRunner:
    return ExperimentRunner(table, SessionSplit(LeaveOneGroupOut()), quick=True, n_select=1, cv=3, n_jobs=1,
                            inner="session", keep_predictions=True, grids={"LR": {"C": [1.0]}})


@pytest.fixture(scope="module")
def study():
    runner = _runner(_with_planted_state())
    return runner, run_state_study(runner, ["LR"], [0, 1], tasks=("step1",))


def test_each_feature_set_is_a_model_of_its_own_and_the_rule_runs_once(study):
    _, result = study
    models = set(result.scores["model"])
    assert {"LR · all", "LR · all+state", "LR · state", "SPB", "majority", "stratified"} == models
    assert result.scores.groupby(["model", "holdout_session"]).size().max() == 1


def test_the_state_is_read_where_the_class_is(study):
    _, result = study
    mean = result.scores.groupby("model")["roc_auc"].mean()
    assert mean["LR · state"] > 0.9 and mean["LR · all+state"] > 0.9
    assert abs(mean["LR · all"] - 0.5) < 0.15  # the 88 carry nothing here


def test_shuffled_labels_with_the_state_score_at_chance():
    table = _with_planted_state()
    shuffled = table.assign(label=table["label"].sample(frac=1, random_state=3).to_numpy())
    runner = _runner(shuffled)
    cells = grid(["all"], ["LR"], runner.split_indices(), tasks=("step1",), features=("all+state",))
    runner.run(cells, progress=False)
    assert abs(session_scores(prediction_table(runner, cells))["roc_auc"].mean() - 0.5) < 0.1


def test_a_runner_without_the_state_is_refused():
    runner = _runner(synthetic_utterances(n_sessions=3))
    with pytest.raises(ValueError, match="session_runner"):
        run_state_study(runner, ["LR"], [0])


def test_ablations_take_one_thing_away_at_a_time():
    sets = ablation_sets()
    assert len(sets) == len(STATE_COLUMNS) + 3
    full = set(feature_set("all+state"))
    for name, features in sets.items():
        gone = full - set(feature_set(features))
        assert gone and gone <= full, name
    assert full - set(feature_set(sets["without silence"])) == {"state_silence"}
    assert sets["without the state"] == "all"  # the study's own set, by its name
    assert labelled("SPB", "state") == "SPB" and labelled("RF", "state") == "RF · state"


def test_the_confound_leaves_out_the_rows_where_the_rule_fired(study):
    runner, result = study
    fired = rule_fired(runner.utterances)
    assert 0 < fired.sum() < len(fired)
    expected = (runner.utterances["amount_speech"] >= 60) & (runner.utterances["duration_pause"] >= 2)
    pd.testing.assert_series_equal(fired, expected, check_names=False)
    kept = without_the_rule(runner, result.predictions)
    scored = result.predictions[~fired.to_numpy()[result.predictions["utterance_row"]]]
    assert set(kept["model"]) == set(result.predictions["model"])
    assert len(scored) < len(result.predictions)


def test_ablation_effects_are_paired_differences_over_sessions():
    scores = pd.DataFrame({"task": "step1", "holdout_session": ["a", "b", "c"] * 3,
                           "model": ["full"] * 3 + ["less"] * 3 + ["majority"] * 3,
                           "f1_macro": [0.8, 0.7, 0.6, 0.7, 0.7, 0.4, 0.3, 0.3, 0.3]})
    effects = ablation_effects(scores, "full", {"without x": "less", "absent": "never run"})
    assert effects["without"].tolist() == ["without x"] and effects["sessions"].tolist() == [3]
    assert effects["change"].iloc[0] == pytest.approx(-0.1)
    assert effects["ci_low"].iloc[0] <= -0.1 <= effects["ci_high"].iloc[0]


def test_topic_ends_caught_within_a_budget_of_untimely_changes_by_hand():
    from topicutils.studies.knowledge import caught_and_untimely, caught_within

    # one session: two topic ends, (1, 2) and (5, 5); four live rows
    timeline = pd.DataFrame({"holdout_session": "s", "model": "m",
                             "y": ["not appropriate", "appropriate/needed", "appropriate/needed", "not appropriate",
                                   "not appropriate", "appropriate/needed", "not appropriate"],
                             "p_change": [0.1, 0.3, 0.9, 0.8, 0.2, 0.6, 0.05]})
    at_half = caught_and_untimely(timeline, timeline["p_change"] >= 0.5)
    assert at_half == {"untimely_share": 0.25, "caught_share": 1.0, "topic_ends": 2}
    assert caught_within(timeline, 0.0) == 0.5  # above 0.8: only the 0.9 row, one end of two
    assert caught_within(timeline, 0.25) == 1.0  # one live row may change (the 0.8): both ends
    assert caught_within(timeline, 1.0) == 1.0


def test_a_sequence_model_reads_the_state_at_every_step_and_learns_from_it():
    from conftest import synthetic_sequences

    table = _with_planted_state()
    runner = ExperimentRunner(table, SessionSplit(LeaveOneGroupOut()), quick=True, n_select=1, cv=3, n_jobs=1,
                              inner="session", keep_predictions=True, sequences=synthetic_sequences(table, signal=0.0))
    columns = runner.columns("all+state", "sequence")
    assert "state_topic_prompts@16" in columns and "state_topic_prompts@00" in columns
    _, X, _ = runner.task_data("all", 0, "step1", columns)
    steps = X[[f"state_topic_prompts@{t:02d}" for t in range(17)]].to_numpy()
    assert (steps == table["state_topic_prompts"].to_numpy()[:, None]).all()  # the same value at every step
    cells = grid(["all"], ["GRU"], [0, 1], tasks=("step1",), features=("all+state",))
    runner.run(cells, progress=False)
    assert session_scores(prediction_table(runner, cells))["roc_auc"].mean() > 0.8  # the sequences carry nothing
    alone = grid(["all"], ["GRU"], [0], tasks=("step1",), features=("state",))  # balanced on a state feature
    assert runner.balance_feature(alone[0], "step1").startswith("state_")
    runner.run(alone, progress=False)


def test_light_grids_keep_the_forests_depths_at_fewer_trees_and_the_grus_first_size():
    grids = {"GRU": {"hidden_size": [16, 32], "batch_size": [32]}}
    light = light_grids(grids, "RF-cw", trees=100)
    assert light["RF-cw"] == {"n_estimators": [100], "max_depth": MODELS["RF-cw"].grid["max_depth"]}
    assert light["GRU"] == {"hidden_size": [16], "batch_size": [32]} and grids["GRU"]["hidden_size"] == [16, 32]
    assert "LR" not in light_grids({}, "LR") and grid_text(light["GRU"]) == "hidden_size 16, batch_size 32"


def test_the_out_of_fold_scores_are_gathered_only_when_asked_for(study):
    runner, without = study
    assert without.oof.empty  # this chapter fits no threshold on them: not held
    asked = run_state_study(runner, ["LR"], [0, 1], tasks=("step1",), oof=True)  # the same cells, from the cache
    pd.testing.assert_frame_equal(asked.predictions, without.predictions)
    pd.testing.assert_frame_equal(asked.scores, without.scores)
    training = len(runner.splits("all")[0].train) + len(runner.splits("all")[1].train)
    assert len(asked.oof) == 3 * training  # every training row of each split, once per feature set
    assert set(asked.oof["model"]) == {"LR · all", "LR · all+state", "LR · state"}
