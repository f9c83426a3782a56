"""Random forests of a grid's ``n_estimators`` and ``max_depth`` settings from one fit.

The paper's forest grid crosses the number of trees with the depth limit (Hadjiantonis et
al., 2024, Sec. IV-B). Two facts let one fit serve every cell of that grid, each forest
the very one scikit-learn would fit for its setting:

- a forest of k trees is the first k trees of a larger forest with the same seed:
  scikit-learn draws the trees' seeds in sequence, which is also what makes ``warm_start``
  equivalent to fitting at once (:func:`forest_prefix`);
- tree i of a forest limited to depth d has the seed and bootstrap rows of tree i of the
  deeper forest. It is that tree whenever no node at depth d or below was split, or tried
  for a split, in the deeper one. A node is tried unless it is pure or too small to split;
  a try draws from the tree's random state and so changes every node built after it
  (:func:`same_tree_at_depth`). In the book's data most trees stop before the grid's
  depth 20, so the forest at depth 20 keeps most of the unlimited forest's trees.
  The other trees are grown again, each with its own seed and rows.

Growing one tree of a forest again uses scikit-learn's private ``_parallel_build_trees``,
the function its forests grow each tree with; scikit-learn is pinned, and
``tests/test_forests.py`` holds the forests equal to plain fits, tree for tree.
"""

from __future__ import annotations

import copy
from numbers import Integral

import numpy as np
from sklearn.base import clone
from sklearn.ensemble import RandomForestClassifier
from sklearn.ensemble._forest import _parallel_build_trees
from sklearn.utils import check_array

_EPSILON = np.finfo("double").eps  # the tree builder's threshold for a pure node


def forest_prefix(forest: RandomForestClassifier, n_trees: int) -> RandomForestClassifier:
    """The forest of the first ``n_trees`` trees of a fitted forest: the same model as a
    forest fitted with ``n_estimators=n_trees`` and the same seed and data."""
    part = copy.copy(forest)
    part.estimators_ = forest.estimators_[:n_trees]
    part.n_estimators = n_trees
    return part


def _depth(max_depth) -> float:
    return np.inf if max_depth is None else max_depth


def shares_depths(forest: RandomForestClassifier) -> bool:
    """Whether forests of this one's settings at other depths can be cut from it: its
    builder's stopping rules are the depth-first ones :func:`same_tree_at_depth` reads."""
    return (forest.max_leaf_nodes is None and forest.min_weight_fraction_leaf == 0
            and isinstance(forest.min_samples_split, Integral) and isinstance(forest.min_samples_leaf, Integral)
            and getattr(forest, "monotonic_cst", None) is None)


def _node_depths(tree) -> np.ndarray:
    """Each node's depth (the root's is 0); children always come after their parent."""
    left, right = tree.children_left, tree.children_right
    depths = np.zeros(tree.node_count, dtype=int)
    for node in range(tree.node_count):
        if left[node] != -1:
            depths[left[node]] = depths[right[node]] = depths[node] + 1
    return depths


def same_tree_at_depth(tree, max_depth: int) -> bool:
    """Whether a fitted tree is, node for node, what its settings, seed and rows give when
    limited to ``max_depth``: no node at that depth or below was split or tried."""
    if tree.get_depth() < max_depth:
        return True
    if tree.get_depth() > max_depth:
        return False
    nodes = _node_depths(tree.tree_) == max_depth  # all leaves: nothing is deeper
    too_small = tree.tree_.n_node_samples[nodes] < max(tree.min_samples_split, 2 * tree.min_samples_leaf)
    pure = tree.tree_.impurity[nodes] <= _EPSILON
    return bool(np.all(too_small | pure))


def forest_at_depth(forest: RandomForestClassifier, max_depth, X, y, n_trees: int | None = None
                    ) -> RandomForestClassifier:
    """The forest of ``forest``'s settings limited to ``max_depth``, from ``forest`` fitted
    deeper on the rows ``X``, ``y``: its trees where they are the same, the others grown
    again. ``n_trees``: only the first so many (default: all)."""
    if _depth(max_depth) > _depth(forest.max_depth) or not shares_depths(forest):
        raise ValueError(f"a forest at max_depth={max_depth} cannot be cut from one fitted at "
                         f"max_depth={forest.max_depth} with these settings; fit it instead")
    part = forest_prefix(forest, len(forest.estimators_) if n_trees is None else n_trees)
    part.max_depth = max_depth
    if max_depth == forest.max_depth:
        return part
    X = check_array(X, dtype=np.float32, ensure_all_finite=True)  # as the forest's fit gives its trees
    y = np.unique(np.asarray(y), return_inverse=True)[1].astype(np.float64).reshape(-1, 1)
    trees = []
    for i, tree in enumerate(part.estimators_):
        if same_tree_at_depth(tree, max_depth):
            tree = copy.copy(tree)  # the same fitted nodes, under its setting
            tree.max_depth = max_depth
        else:
            tree = _parallel_build_trees(clone(tree).set_params(max_depth=max_depth), forest.bootstrap, X, y,
                                         forest._sample_weight, i, len(part.estimators_),
                                         class_weight=forest.class_weight,
                                         n_samples_bootstrap=forest._n_samples_bootstrap)
        trees.append(tree)
    part.estimators_ = trees
    return part


def fit_forests(estimators, datasets, progress: bool = False):
    """Fit random forests that differ only in ``n_estimators`` and ``max_depth`` (and share
    their data): the deepest and largest once, the others cut from it."""
    X, y = datasets[0][:2]
    depths = {e.max_depth for e in estimators}
    if len(depths) > 1 and np.isnan(np.asarray(X, dtype=float)).any():  # trees grow otherwise with missing values
        groups = [[e for e in estimators if e.max_depth == depth] for depth in depths]
    else:
        groups = [estimators]
    forests = {}
    for group in groups:
        deepest = clone(max(group, key=lambda e: _depth(e.max_depth)))
        deepest.set_params(n_estimators=max(e.n_estimators for e in group)).fit(X, y)
        for depth in {e.max_depth for e in group}:
            n_trees = max(e.n_estimators for e in group if e.max_depth == depth)
            forests[depth] = forest_at_depth(deepest, depth, X, y, n_trees)
    return [forest_prefix(forests[e.max_depth], e.n_estimators) for e in estimators]
