"""Forests of every grid setting from one fit: the first k trees of the largest forest are
scikit-learn's forest of k trees, and a forest cut to a depth is a forest of that depth."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.datasets import make_classification
from sklearn.ensemble import RandomForestClassifier

from topicutils.tuning.forests import (
    _node_depths,
    cut_tree,
    fit_forests,
    forest_at_depth,
    forest_prefix,
    same_tree_at_depth,
)

STRUCTURE = ("children_left", "children_right", "feature", "threshold", "n_node_samples", "missing_go_to_left")
#: sums over a node's weighted rows: a node's own pass and its parent's split add them in
#: another order, which may move their last bit
WEIGHED = ("value", "impurity", "weighted_n_node_samples")


def _rows():
    """Three unequal classes, and rows repeated as oversampling repeats them, some with
    another class: nodes that are impure but cannot be split."""
    X, y = make_classification(400, 8, n_informative=4, n_classes=3, weights=[0.6, 0.3, 0.1], flip_y=0.1,
                               random_state=0)
    twins = np.random.default_rng(0).choice(400, 120)
    return np.vstack([X, X[twins]]), np.concatenate([y, (y[twins] + 1) % 3])


def _assert_same_tree(mine, reference):
    assert mine.get_params() == reference.get_params()
    assert (mine.get_depth(), mine.get_n_leaves()) == (reference.get_depth(), reference.get_n_leaves())
    for part in STRUCTURE:
        np.testing.assert_array_equal(getattr(mine.tree_, part), getattr(reference.tree_, part), err_msg=part)
    for part in WEIGHED:
        np.testing.assert_allclose(getattr(mine.tree_, part), getattr(reference.tree_, part), rtol=1e-12, err_msg=part)


def _reached_at(tree, X, max_depth):
    """The node of the uncut ``tree`` each row reaches at ``max_depth`` (or its leaf above it)."""
    paths = tree.decision_path(X).tolil().rows  # a row's nodes, root first
    depths = _node_depths(tree.tree_)
    return np.array([[n for n in path if depths[n] <= max_depth][-1] for path in paths])


def test_a_forest_of_k_trees_is_the_first_k_trees_of_a_larger_one():
    X, y = make_classification(300, 8, random_state=0)
    large = RandomForestClassifier(n_estimators=40, max_depth=4, random_state=3).fit(X, y)
    small = RandomForestClassifier(n_estimators=15, max_depth=4, random_state=3).fit(X, y)
    np.testing.assert_array_equal(forest_prefix(large, 15).predict_proba(X), small.predict_proba(X))
    assert len(large.estimators_) == 40  # the larger forest is left whole


@pytest.mark.parametrize("class_weight", [None, "balanced_subsample"])
def test_where_the_builders_draws_cannot_matter_a_cut_tree_is_scikit_learns(class_weight):
    # every feature tried at every node, no bootstrap: a tree does not depend on its random
    # stream (but for ties, which the large nodes of the first levels do not have)
    X, y = _rows()
    settings = dict(n_estimators=4, max_features=None, bootstrap=False, class_weight=class_weight, random_state=0)
    deep = RandomForestClassifier(**settings).fit(X, y)
    for depth in (1, 2, 3):
        cut = forest_at_depth(deep, depth)
        reference = RandomForestClassifier(max_depth=depth, **settings).fit(X, y)
        for mine, theirs in zip(cut.estimators_, reference.estimators_):
            _assert_same_tree(mine, theirs)
        np.testing.assert_allclose(cut.predict_proba(X), reference.predict_proba(X), rtol=1e-12)
        np.testing.assert_allclose(cut.feature_importances_, reference.feature_importances_)
    assert deep.max_depth is None and all(t.max_depth is None for t in deep.estimators_)  # left as it was
    assert all(t.get_depth() > 3 for t in deep.estimators_)  # so every tree was cut


def test_a_cut_tree_scores_a_row_by_the_node_it_reaches_at_the_depth():
    X, y = _rows()
    deep = RandomForestClassifier(n_estimators=10, random_state=1).fit(X, y)
    missing = X.copy()
    missing[::5, 3] = np.nan  # rows that follow each node's side for missing values
    for depth in (2, 5, 9):
        for tree in deep.estimators_:
            cut = cut_tree(tree, depth)
            assert cut.get_depth() == min(depth, tree.get_depth()) and cut.tree_.max_depth == cut.get_depth()
            for rows in (X, missing):
                reached = _reached_at(tree, rows, depth)
                values = tree.tree_.value[reached, 0]
                np.testing.assert_allclose(cut.predict_proba(rows), values / values.sum(axis=1, keepdims=True),
                                           rtol=1e-12)
                np.testing.assert_array_equal(cut.tree_.n_node_samples[cut.apply(rows)],
                                              tree.tree_.n_node_samples[reached])
    assert all(t.max_depth is None for t in deep.estimators_)  # the uncut trees are left as they were


def test_a_tree_that_no_cut_can_change_is_scikit_learns_at_the_depth():
    X, y = _rows()
    settings = dict(n_estimators=30, random_state=4)
    deep = RandomForestClassifier(**settings).fit(X, y)
    kept = 0
    for depth in (8, 11, 14):
        reference = RandomForestClassifier(max_depth=depth, **settings).fit(X, y)
        for i, tree in enumerate(deep.estimators_):
            if same_tree_at_depth(tree, depth):
                _assert_same_tree(cut_tree(tree, depth), reference.estimators_[i])
                kept += 1
    assert 0 < kept < 3 * 30  # some trees of each kind


def test_one_fit_gives_every_forest_of_a_grid():
    X, y = _rows()
    grid = [RandomForestClassifier(n_estimators=n, max_depth=d, random_state=2) for n in (10, 30) for d in (4, 12, None)]
    missing = X.copy()
    missing[::7, 2] = np.nan  # trees that send missing values one way at each node: cut as well
    for rows in (X, missing):
        forests = fit_forests(grid, [(rows, y, None, None)])
        unlimited = RandomForestClassifier(n_estimators=30, random_state=2).fit(rows, y)
        for forest, setting in zip(forests, grid):
            assert forest.get_params() == setting.get_params() and len(forest.estimators_) == setting.n_estimators
            for mine, uncut in zip(forest.estimators_, unlimited.estimators_):
                _assert_same_tree(mine, cut_tree(uncut, setting.max_depth))
    with pytest.raises(ValueError, match="cannot be cut"):
        forest_at_depth(RandomForestClassifier(n_estimators=3, max_depth=4).fit(X, y), None)
    with pytest.raises(ValueError, match="cannot be cut"):
        forest_at_depth(RandomForestClassifier(n_estimators=3, max_leaf_nodes=8).fit(X, y), 2)


def test_cut_forests_score_as_scikit_learns_forests_of_their_depth():
    # not the same trees, but the same model: held-out accuracy within a point over seeds
    X, y = make_classification(1500, 10, n_informative=5, n_classes=3, flip_y=0.05, random_state=5)
    train, test = slice(0, 1000), slice(1000, None)
    for depth in (3, 6):
        cut = [forest_at_depth(RandomForestClassifier(50, random_state=s).fit(X[train], y[train]), depth)
               for s in range(4)]
        fitted = [RandomForestClassifier(50, max_depth=depth, random_state=s).fit(X[train], y[train]) for s in range(4)]
        scores = [np.mean([f.score(X[test], y[test]) for f in forests]) for forests in (cut, fitted)]
        assert abs(scores[0] - scores[1]) < 0.01, (depth, scores)
