import numpy as np
import pandas as pd

from topicutils.selection import forward_selection


def test_forward_selection_ranks_planted_features_first():
    rng = np.random.default_rng(0)
    n = 300
    first, second = rng.normal(size=n), rng.normal(size=n)
    y = np.where(2 * first + second > 0, "a", "b")  # the second feature adds what the first lacks
    X = pd.DataFrame(rng.normal(size=(n, 6)), columns=[f"noise{i}" for i in range(6)])
    X["strong"] = first + rng.normal(scale=0.1, size=n)
    X["weak"] = second + rng.normal(scale=0.1, size=n)
    X["constant"] = 1.0
    table = forward_selection(X, y, n_features=2, cv=3)
    assert table["feature"].tolist() == ["strong", "weak"]
    assert table["step"].tolist() == [1, 2]
    assert table["score"].iloc[0] > 0.8


def test_forward_selection_is_deterministic():
    rng = np.random.default_rng(1)
    X = pd.DataFrame(rng.normal(size=(120, 5)), columns=list("abcde"))
    y = rng.choice(["x", "y", "z"], 120)
    first = forward_selection(X, y, 3, cv=3, random_state=4)
    pd.testing.assert_frame_equal(first, forward_selection(X, y, 3, cv=3, random_state=4))
