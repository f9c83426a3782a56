"""Session-wise statistics: bootstrap over sessions, paired comparisons, chance levels."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sklearn.dummy import DummyClassifier
from sklearn.metrics import f1_score

from topicutils.studies.sessionwise import bootstrap_ci, chance_scores, paired_comparison, per_session, summarise


def _scores(shift: float, n: int = 20, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.4, 0.7, n)
    sessions = [f"s{i:02d}" for i in range(n)]
    return pd.concat([pd.DataFrame({"task": "step1", "model": "SPB", "holdout_session": sessions, "f1_macro": base}),
                      pd.DataFrame({"task": "step1", "model": "RF", "holdout_session": sessions,
                                    "f1_macro": base + shift + rng.normal(0, 0.01, n)})], ignore_index=True)


def test_a_clearly_better_model_wins_in_most_sessions_and_a_twin_does_not():
    better = paired_comparison(_scores(0.1), "SPB").iloc[0]
    assert better["wins"] == 20 and better["wilcoxon_p"] < 0.001 and better["mean_difference"] == pytest.approx(0.1, abs=0.01)
    twin = paired_comparison(_scores(0.0), "SPB").iloc[0]
    assert twin["wilcoxon_p"] > 0.05 and 5 <= twin["wins"] <= 15


def test_the_bootstrap_interval_holds_the_mean_and_narrows_with_more_sessions():
    wide = bootstrap_ci(np.random.default_rng(1).uniform(0, 1, 10))
    narrow = bootstrap_ci(np.random.default_rng(1).uniform(0, 1, 400))
    assert wide[0] < 0.5 < wide[1] and (narrow[1] - narrow[0]) < (wide[1] - wide[0]) / 3
    with pytest.raises(ValueError, match="at least two sessions"):
        bootstrap_ci([0.5])
    table = summarise(_scores(0.1))
    assert set(table["model"]) == {"SPB", "RF"} and (table["ci_low"] <= table["mean"]).all() and (table["sessions"] == 20).all()


def test_chance_levels_match_scikit_learns_dummies():
    rng = np.random.default_rng(0)
    labels = pd.Series(rng.choice(["not appropriate", "appropriate/needed"], 4000, p=[0.74, 0.26]))
    sessions = pd.Series(np.repeat(["a", "b"], 2000))
    chance = chance_scores(sessions, labels, ("not appropriate", "appropriate/needed")).set_index("holdout_session")
    for name in ("a", "b"):
        y = labels[sessions == name]
        majority = DummyClassifier(strategy="constant", constant="not appropriate").fit(y.to_frame(), y).predict(y.to_frame())
        assert chance.loc[name, "majority"] == pytest.approx(f1_score(y, majority, average="macro"), abs=1e-12)
        drawn = DummyClassifier(strategy="stratified", random_state=0).fit(y.to_frame(), y).predict(y.to_frame())
        assert chance.loc[name, "stratified"] == pytest.approx(f1_score(y, drawn, average="macro"), abs=0.03)


def test_per_session_scores_average_the_fold_models_of_each_held_out_session():
    rows = pd.DataFrame({"set": "holdout", "task": "step1", "model": "RF", "holdout_session": ["a", "a", "b"],
                         "f1_macro": [0.6, 0.8, 0.5]})
    table = per_session(pd.concat([rows, rows.assign(set="test")]))
    assert table.set_index("holdout_session")["f1_macro"].to_dict() == pytest.approx({"a": 0.7, "b": 0.5})
