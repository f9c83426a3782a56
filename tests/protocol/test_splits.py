import numpy as np
import pytest
from sklearn.model_selection import LeaveOneGroupOut

from topicutils.protocol.splits import PaperSplit, SessionSplit
from topicutils.protocol.tasks import task

from conftest import synthetic_utterances


@pytest.fixture(scope="module")
def rows(real_data):
    from topicutils.data.dataset import PAPER_VARIANT, load_utterances
    return load_utterances(real_data, **PAPER_VARIANT)


@pytest.fixture(scope="module")
def splits(rows):
    return list(PaperSplit(n_repeats=5).split(rows))


def _labels(rows, positions):
    return rows["label"].astype(str).to_numpy()[positions]


def test_holdout_is_one_whole_balanced_session_absent_elsewhere(rows, splits):
    sessions = rows["session"].to_numpy()
    for split in splits:
        holdout = split.evaluate["holdout"]
        assert set(sessions[holdout]) == {split.info["holdout_session"]}
        assert split.info["holdout_session"] not in set(sessions[split.train]) | set(sessions[split.evaluate["test"]])
        counts = np.unique(_labels(rows, holdout), return_counts=True)[1]
        assert len(counts) == 3 and len(set(counts)) == 1


def test_test_set_has_twenty_percent_of_the_smallest_class_per_class(rows, splits):
    for split in splits:
        outside = rows["session"] != split.info["holdout_session"]
        smallest = rows.loc[outside, "label"].value_counts().min()
        counts = np.unique(_labels(rows, split.evaluate["test"]), return_counts=True)[1]
        assert (counts == round(0.2 * smallest)).all()


def test_no_row_is_in_two_sets_and_every_row_outside_the_holdout_is_used(rows, splits):
    for split in splits:
        train, test, holdout = split.train, split.evaluate["test"], split.evaluate["holdout"]
        assert not set(train) & set(test) and not set(train) & set(holdout) and not set(test) & set(holdout)
        outside = np.flatnonzero(rows["session"].to_numpy() != split.info["holdout_session"])
        assert set(train) | set(test) == set(outside)


def test_splits_are_deterministic_per_seed_and_differ_between_seeds(rows, splits):
    again = PaperSplit(n_repeats=5).split_once(rows, splits[2].seed, splits[2].info["holdout_session"])
    np.testing.assert_array_equal(again.train, splits[2].train)
    assert not np.array_equal(splits[0].train, splits[1].train)


def test_the_seeds_of_a_run_hold_out_distinct_sessions(rows, splits):
    held = [s.info["holdout_session"] for s in splits]
    eligible = PaperSplit().eligible_sessions(rows)
    assert len(set(held)) == min(len(held), len(eligible)) and not splits[0].info["holdouts_repeat"]
    # independent draws (the first version) held out one session twice in five seeds
    independent = PaperSplit(n_repeats=5, distinct_holdouts=False).holdout_sessions(rows)
    assert len(set(independent)) < 5
    cycled = PaperSplit(n_repeats=len(eligible) + 1).holdout_sessions(rows)
    assert sorted(set(cycled)) == eligible and cycled[-1] == cycled[0]
    assert list(PaperSplit(n_repeats=len(eligible) + 1).split(rows))[0].info["holdouts_repeat"]


def test_a_holdout_that_cannot_be_balanced_is_refused(rows):
    splitter = PaperSplit(min_holdout_per_class=5)
    counts = rows.groupby("session")["label"].value_counts().unstack(fill_value=0)
    lacking = counts.index[(counts < 5).any(axis=1)][0]
    with pytest.raises(ValueError, match=str(lacking)):
        splitter.split_once(rows, 0, lacking)


def test_holdout_candidates_have_every_class(rows):
    splitter = PaperSplit(min_holdout_per_class=5)
    counts = rows.groupby("session")["label"].value_counts().unstack()
    for session in splitter.eligible_sessions(rows):
        assert (counts.loc[session] >= 5).all()
    assert len(splitter.eligible_sessions(rows)) < rows["session"].nunique()


def test_task_views_keep_the_split_and_rebalance(rows, splits):
    split = splits[0]
    for name in ("step1", "step2"):
        view = split.for_task(rows["label"], task(name))
        allowed = set(task(name).mapping)
        assert set(view.train) <= set(split.train) and set(_labels(rows, view.train)) <= allowed
        for set_name, positions in view.evaluate.items():
            assert set(positions) <= set(split.evaluate[set_name])
            mapped = rows["label"].astype(str).map(task(name).mapping).to_numpy()[positions]
            counts = np.unique(mapped, return_counts=True)[1]
            assert len(counts) == 2 and counts[0] == counts[1]


def test_session_split_wraps_a_group_splitter():
    table = synthetic_utterances(n_sessions=4)
    splits = list(SessionSplit(LeaveOneGroupOut()).split(table))
    assert len(splits) == 4
    for split in splits:
        held = set(table["session"].to_numpy()[split.evaluate["holdout"]])
        assert len(held) == 1 and held.isdisjoint(set(table["session"].to_numpy()[split.train]))
    view = splits[0].for_task(table["label"], task("three_class"))
    np.testing.assert_array_equal(view.evaluate["holdout"], splits[0].evaluate["holdout"])  # not balanced


def test_no_eligible_session_is_an_error():
    table = synthetic_utterances(n_sessions=2, per_session=10)
    with pytest.raises(ValueError, match="no session has 50 rows"):
        PaperSplit(min_holdout_per_class=50).split_once(table, 0)
