"""Forests of every grid setting cut from one fit are, tree for tree, the forests that
scikit-learn fits at each setting."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.datasets import make_classification
from sklearn.ensemble import RandomForestClassifier

from topicutils.forests import fit_forests, forest_at_depth, forest_prefix, same_tree_at_depth


def _rows():
    """Three unequal classes, and rows repeated as oversampling repeats them, some with
    another class: nodes that are impure but cannot be split."""
    X, y = make_classification(400, 8, n_informative=4, n_classes=3, weights=[0.6, 0.3, 0.1], flip_y=0.1,
                               random_state=0)
    twins = np.random.default_rng(0).choice(400, 120)
    return np.vstack([X, X[twins]]), np.concatenate([y, (y[twins] + 1) % 3])


def _assert_same_trees(ours, theirs):
    assert len(ours.estimators_) == len(theirs.estimators_)
    for mine, reference in zip(ours.estimators_, theirs.estimators_):
        assert mine.get_params() == reference.get_params()
        for part in ("children_left", "children_right", "feature", "threshold", "value", "n_node_samples"):
            np.testing.assert_array_equal(getattr(mine.tree_, part), getattr(reference.tree_, part))


def test_a_forest_of_k_trees_is_the_first_k_trees_of_a_larger_one():
    X, y = make_classification(300, 8, random_state=0)
    large = RandomForestClassifier(n_estimators=40, max_depth=4, random_state=3).fit(X, y)
    small = RandomForestClassifier(n_estimators=15, max_depth=4, random_state=3).fit(X, y)
    np.testing.assert_array_equal(forest_prefix(large, 15).predict_proba(X), small.predict_proba(X))
    assert len(large.estimators_) == 40  # the larger forest is left whole


@pytest.mark.parametrize("class_weight", [None, "balanced", "balanced_subsample"])
def test_a_forest_cut_to_a_depth_is_the_forest_fitted_at_it(class_weight):
    X, y = _rows()
    settings = dict(n_estimators=40, class_weight=class_weight, random_state=4)
    deep = RandomForestClassifier(max_depth=None, **settings).fit(X, y)
    kept = 0
    for depth in (3, 8, 11, 14):
        cut = forest_at_depth(deep, depth, X, y)
        _assert_same_trees(cut, RandomForestClassifier(max_depth=depth, **settings).fit(X, y))
        kept += sum(same_tree_at_depth(tree, depth) for tree in deep.estimators_)
    assert 0 < kept < 4 * 40  # some trees kept, some grown again
    assert deep.max_depth is None and all(tree.max_depth is None for tree in deep.estimators_)  # left as it was


def test_a_tree_that_tried_a_split_at_the_limit_is_grown_again():
    X, y = _rows()
    deep = RandomForestClassifier(n_estimators=60, random_state=1).fit(X, y)
    tried = [(i, tree.get_depth()) for i, tree in enumerate(deep.estimators_)
             if not same_tree_at_depth(tree, tree.get_depth())]
    assert tried  # as deep as the limit, but an impure node there was tried and left a leaf
    differs = 0
    limited = {depth: RandomForestClassifier(n_estimators=60, max_depth=depth, random_state=1).fit(X, y)
               for depth in {depth for _, depth in tried}}  # one forest per depth: tree i is its i-th
    for i, depth in tried:
        tree = limited[depth].estimators_[i]
        differs += tree.tree_.node_count != deep.estimators_[i].tree_.node_count or not np.array_equal(
            tree.tree_.threshold, deep.estimators_[i].tree_.threshold)
    assert differs  # keeping such a tree would have been wrong


def test_one_fit_gives_every_forest_of_a_grid():
    X, y = _rows()
    grid = [RandomForestClassifier(n_estimators=n, max_depth=d, random_state=2) for n in (10, 30) for d in (4, 12, None)]
    for forest, reference in zip(fit_forests(grid, [(X, y, None, None)]), grid):
        _assert_same_trees(forest, RandomForestClassifier(**reference.get_params()).fit(X, y))
    missing = X.copy()
    missing[::7, 2] = np.nan  # trees split missing values their own way: each depth fitted alone
    for forest, reference in zip(fit_forests(grid, [(missing, y, None, None)]), grid):
        _assert_same_trees(forest, RandomForestClassifier(**reference.get_params()).fit(missing, y))
    with pytest.raises(ValueError, match="cannot be cut"):
        forest_at_depth(RandomForestClassifier(n_estimators=3, max_depth=4).fit(X, y), None, X, y)
