"""Random forests of a grid's ``n_estimators`` and ``max_depth`` settings from one fit.

The paper's forest grid crosses the number of trees with the depth limit (Hadjiantonis et
al., 2024, Sec. IV-B). One fit, at the grid's largest forest without a depth limit, serves
every cell of that grid:

- a forest of k trees is the first k trees of a larger forest with the same seed:
  scikit-learn draws the trees' seeds in sequence, which is also what makes ``warm_start``
  equivalent to fitting at once (:func:`forest_prefix`); this is exact;
- a forest limited to depth d is the unlimited forest with every tree cut at depth d
  (:func:`cut_tree`): each node above d holds the split a depth-limited tree would choose
  for its rows, and each node at d becomes a leaf of its rows' classes.

A cut tree is a tree of its setting, drawn from the same distribution as scikit-learn's fit
of it, but not the very tree that fit gives: the builder draws its candidate features from
one random stream, node by node, depth first, so the nodes below d that the unlimited tree
split change the draws of every node built after them. Where no node at d or below was
split or tried (:func:`same_tree_at_depth`), the cut tree is scikit-learn's, node for node.
Cutting costs nothing next to growing the trees again, which took most of the forests'
grid time (``benchmarks/grids.py``); the forests' scores move within their spread over
seeds (``benchmarks/compare.py``, the full protocol's records before and after).
``tests/tuning/test_forests.py`` holds cut trees equal to scikit-learn's wherever the builder's
draws cannot matter. A cut tree is written through the state of scikit-learn's private
``sklearn.tree._tree.Tree``, as pickling writes it: no public API cuts a fitted tree. This
is the one module that reaches into it, kept for the share of the full run it saves (the
book's page *How the book runs fast*); scikit-learn is pinned.
"""

from __future__ import annotations

import copy
from numbers import Integral

import numpy as np
from sklearn.base import clone
from sklearn.ensemble import RandomForestClassifier
from sklearn.tree._tree import Tree

_EPSILON = np.finfo("double").eps  # the tree builder's threshold for a pure node
_LEAF, _UNDEFINED = -1, -2  # scikit-learn's marks of a leaf's children, feature and threshold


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
    trees are grown depth first (no ``max_leaf_nodes``), node by node by rules that do not
    depend on the depth limit (no monotonic constraints, which bound a node by its
    ancestors' values)."""
    return forest.max_leaf_nodes is None and getattr(forest, "monotonic_cst", None) is None


def _node_depths(tree) -> np.ndarray:
    """Each node's depth (the root's is 0); children always come after their parent."""
    left, right = tree.children_left, tree.children_right
    depths = np.zeros(tree.node_count, dtype=int)
    for node in range(tree.node_count):
        if left[node] != _LEAF:
            depths[left[node]] = depths[right[node]] = depths[node] + 1
    return depths


def same_tree_at_depth(tree, max_depth: int) -> bool:
    """Whether a fitted tree is, node for node, what its settings, seed and rows give when
    limited to ``max_depth``: no node at that depth or below was split or tried (a node
    is tried unless it is pure or too small to split)."""
    if tree.get_depth() < max_depth:
        return True
    if tree.get_depth() > max_depth or not isinstance(tree.min_samples_split, Integral) \
            or not isinstance(tree.min_samples_leaf, Integral):
        return False
    nodes = _node_depths(tree.tree_) == max_depth  # all leaves: nothing is deeper
    too_small = tree.tree_.n_node_samples[nodes] < max(tree.min_samples_split, 2 * tree.min_samples_leaf)
    pure = tree.tree_.impurity[nodes] <= _EPSILON
    return bool(np.all(too_small | pure))


def cut_tree(tree, max_depth):
    """A fitted decision tree cut at ``max_depth``: its nodes down to that depth, those at
    it made leaves (of their rows' classes, as the tree stored them), the rest dropped."""
    cut = copy.copy(tree)
    cut.max_depth = max_depth
    if max_depth is None or tree.get_depth() <= max_depth:
        return cut  # the same fitted nodes, under its setting
    depths = _node_depths(tree.tree_)
    keep = depths <= max_depth
    state = tree.tree_.__getstate__()
    nodes, values = state["nodes"][keep], state["values"][keep]  # copies, in the same (depth-first) order
    position = np.cumsum(keep) - 1  # a kept node's index among the kept ones
    leaves = depths[keep] == max_depth
    for side in ("left_child", "right_child"):
        nodes[side] = np.where(leaves | (nodes[side] == _LEAF), _LEAF, position[np.maximum(nodes[side], 0)])
    nodes["feature"][leaves] = _UNDEFINED
    nodes["threshold"][leaves] = _UNDEFINED
    nodes["missing_go_to_left"][leaves] = 0
    cut.tree_ = Tree(tree.n_features_in_, np.atleast_1d(tree.n_classes_).astype(np.intp), tree.n_outputs_)
    cut.tree_.__setstate__(dict(state, max_depth=max_depth, node_count=int(keep.sum()),
                                nodes=np.ascontiguousarray(nodes), values=np.ascontiguousarray(values)))
    return cut


def forest_at_depth(forest: RandomForestClassifier, max_depth, n_trees: int | None = None) -> RandomForestClassifier:
    """The forest of ``forest``'s settings limited to ``max_depth``, its trees cut from
    those of ``forest``, fitted deeper (:func:`cut_tree`). ``n_trees``: only the first so
    many (default: all)."""
    if _depth(max_depth) > _depth(forest.max_depth) or not shares_depths(forest):
        raise ValueError(f"a forest at max_depth={max_depth} cannot be cut from one fitted at "
                         f"max_depth={forest.max_depth} with these settings; fit it instead")
    part = forest_prefix(forest, len(forest.estimators_) if n_trees is None else n_trees)
    part.max_depth = max_depth
    if max_depth != forest.max_depth:
        part.estimators_ = [cut_tree(tree, max_depth) for tree in part.estimators_]
    return part


def fit_forests(estimators, datasets, progress: bool = False):
    """Fit random forests that differ only in ``n_estimators`` and ``max_depth`` (and share
    their data): the deepest and largest once, the others cut from it."""
    X, y = datasets[0][:2]
    deepest = clone(max(estimators, key=lambda e: _depth(e.max_depth)))
    deepest.set_params(n_estimators=max(e.n_estimators for e in estimators)).fit(X, y)
    forests = {}
    for depth in {e.max_depth for e in estimators}:
        n_trees = max(e.n_estimators for e in estimators if e.max_depth == depth)
        forests[depth] = forest_at_depth(deepest, depth, n_trees)
    return [forest_prefix(forests[e.max_depth], e.n_estimators) for e in estimators]
