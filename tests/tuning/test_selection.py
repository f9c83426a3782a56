import numpy as np
import pandas as pd
import pytest

from topicutils.tuning.selection import forward_selection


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


def test_a_search_continued_from_its_first_steps_equals_one_run_from_nothing():
    rng = np.random.default_rng(2)
    X = pd.DataFrame(rng.normal(size=(150, 6)), columns=list("abcdef"))
    y = np.where(X["a"] + 0.5 * X["c"] + rng.normal(scale=0.5, size=150) > 0, "x", "y")
    whole = forward_selection(X, y, 4, cv=3, random_state=1)
    continued = forward_selection(X, y, 4, cv=3, random_state=1, start=forward_selection(X, y, 2, cv=3, random_state=1))
    pd.testing.assert_frame_equal(continued, whole)


def test_the_runner_keeps_one_search_per_split_and_extends_it(monkeypatch):
    from topicutils.experiments import runner as experiments
    from topicutils.experiments.runner import ExperimentRunner
    from topicutils.protocol.splits import PaperSplit

    from conftest import synthetic_utterances

    steps_run = []
    original = experiments.forward_selection

    def spy(X, y, n, *args, start=None, **kwargs):
        steps_run.append(n - len(start))
        return original(X, y, n, *args, start=start, **kwargs)

    monkeypatch.setattr(experiments, "forward_selection", spy)
    runner = ExperimentRunner(synthetic_utterances(), PaperSplit(n_repeats=1, min_holdout_per_class=3), cv=3, n_jobs=1)
    short = runner.selection_table("all", 0, "step1", n=2)
    longer = runner.selection_table("all", 0, "step1", n=4)
    again = runner.selection_table("all", 0, "step1", n=3)
    assert steps_run == [2, 2]  # the third call is served by the stored search
    pd.testing.assert_frame_equal(longer.iloc[:2], short)
    pd.testing.assert_frame_equal(again, longer.iloc[:3])
    fresh = ExperimentRunner(synthetic_utterances(), PaperSplit(n_repeats=1, min_holdout_per_class=3), cv=3, n_jobs=1,
                             use_cache=False)
    pd.testing.assert_frame_equal(fresh.selection_table("all", 0, "step1", n=4), longer)


def test_candidates_score_as_cross_val_score_of_an_undersampler_and_the_svm():
    from imblearn.pipeline import Pipeline
    from imblearn.under_sampling import RandomUnderSampler
    from sklearn.model_selection import StratifiedKFold, cross_val_score
    from sklearn.svm import SVC

    from topicutils.tuning.selection import balanced_folds, cv_score

    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 3))
    y = np.where(X[:, 0] + rng.normal(size=200) > 0.8, "rare", "common")
    pipeline = Pipeline([("balance", RandomUnderSampler(random_state=7)), ("svm", SVC(kernel="rbf"))])
    expected = cross_val_score(pipeline, X, y, cv=StratifiedKFold(5, shuffle=True, random_state=7), scoring="f1_macro")
    assert cv_score(SVC(kernel="rbf"), X, y, balanced_folds(y, 5, random_state=7)) == expected.mean()


def test_the_selections_macro_f1_is_scikit_learns_bit_for_bit():
    from sklearn.metrics import f1_score

    from topicutils.protocol.evaluate import macro_f1

    rng = np.random.default_rng(0)
    for n_classes, n in [(2, 7), (3, 50), (3, 400), (5, 33)]:
        y_true = rng.integers(0, n_classes, n)
        for y_pred in (rng.integers(0, n_classes, n), np.zeros(n, int), np.where(y_true == 1, 2, y_true)):
            assert macro_f1(y_true, y_pred) == f1_score(y_true, y_pred, average="macro", zero_division=0)
    assert macro_f1(np.array([0, 0, 1]), np.array([0, 2, 1])) == pytest.approx((2 / 3 + 1 + 0) / 3)  # 2: predicted only
    names = np.array(["needed", "appropriate", "not appropriate"], dtype=object)  # as a search's folds hold them
    y_true, y_pred = names[rng.integers(0, 3, 60)], names[rng.integers(0, 3, 60)].astype(str)
    assert macro_f1(y_true, y_pred) == f1_score(y_true, y_pred, average="macro")


def test_the_runner_ranks_with_the_selector_it_is_given():
    from sklearn.naive_bayes import GaussianNB
    from sklearn.svm import SVC

    from topicutils.experiments.runner import ExperimentRunner
    from topicutils.protocol.splits import PaperSplit

    from conftest import synthetic_utterances

    table, split = synthetic_utterances(signal=3.0), PaperSplit(n_repeats=1, min_holdout_per_class=3)
    svm, bayes = (ExperimentRunner(table, split, cv=3, n_jobs=1, selector=s) for s in (None, GaussianNB()))
    ours, theirs = (r.selection_table("all", 0, "three_class", n=1) for r in (svm, bayes))  # one cache: keyed apart
    assert ours["feature"].iloc[0] == theirs["feature"].iloc[0] == "acoustic_energy_max_before"
    assert ours["score"].iloc[0] != theirs["score"].iloc[0]
    weights = {k: 1.0 for k in range(100)}  # a parameter long enough for the repr to elide it
    keys = [ExperimentRunner(table, split, selector=SVC(class_weight=weights | {90: w}))._key for w in (1.0, 2.0)]
    assert keys[0]["selector"] != keys[1]["selector"]


def test_precomputed_kernels_score_candidates_as_the_rbf_svm_does():
    from sklearn.svm import SVC

    from topicutils.tuning.selection import balanced_folds, cv_score, rbf_cv_scores

    rng = np.random.default_rng(5)
    X = rng.normal(size=(240, 6)) * [1, 3, 0.2, 1, 1, 5]
    y = np.digitize(X[:, 0] + X[:, 1] / 3 + rng.normal(size=240), [-0.5, 0.8])  # three classes, unequal
    folds = balanced_folds(y, 3, random_state=2)
    for svm in (SVC(), SVC(C=10, gamma="auto"), SVC(gamma=0.3, class_weight="balanced")):
        for base in ([], [0], [2, 1]):
            candidates = [c for c in range(6) if c not in base]
            plain = [cv_score(svm, X[:, base + [c]], y, folds) for c in candidates]
            np.testing.assert_array_equal(rbf_cv_scores(svm, X, y, folds, base, candidates), plain)


def test_a_selection_from_precomputed_kernels_is_the_plain_one(monkeypatch):
    from topicutils.tuning import selection

    rng = np.random.default_rng(6)
    X = pd.DataFrame(rng.normal(size=(180, 7)), columns=list("abcdefg"))
    y = np.where(X["b"] - X["e"] + rng.normal(size=180) > 0.3, "x", "y")
    fast = forward_selection(X, y, 4, cv=3, random_state=3, n_jobs=2)  # the candidates in two chunks
    monkeypatch.setattr(selection, "rbf_cv_scores", lambda *args: pytest.fail("the plain path took the kernels"))
    assert selection._precomputable(selection.SVC(), "f1_macro")
    monkeypatch.setattr(selection, "_precomputable", lambda estimator, scoring: False)
    pd.testing.assert_frame_equal(fast, forward_selection(X, y, 4, cv=3, random_state=3))


def test_a_selection_refuses_missing_values_and_names_their_columns():
    X = pd.DataFrame(np.random.default_rng(7).normal(size=(60, 3)), columns=["a", "b", "c"])
    X.loc[4, "b"] = np.nan
    with pytest.raises(ValueError, match=r"\['b'\] hold NaN"):
        forward_selection(X, np.repeat(["x", "y"], 30), 2, cv=3)
