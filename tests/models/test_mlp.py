"""The torch MLP: it learns, stops on the validation rows it is given, learns in a stack
as it would alone, and in a grid search stops on each fold's own validation rows."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from sklearn.base import clone
from sklearn.datasets import make_classification
from sklearn.exceptions import NotFittedError

from topicutils.models.nn import stacked
from topicutils.models.nn.mlp import MLPStack, StackableMLPClassifier
from topicutils.models.nn.stacked import fit_together
from topicutils.tuning import search as search_module

from conftest import require_compiled


def _data(n=400, seed=0):
    X, y = make_classification(n, 10, n_informative=4, n_classes=3, random_state=seed)
    return X.astype(np.float32), np.array(["a", "b", "c"])[y]


def test_it_learns_a_planted_signal_and_keeps_sklearn_conventions():
    X, y = _data()
    model = StackableMLPClassifier(hidden_layer_sizes=(32,), batch_size=16, random_state=0)
    with pytest.raises(NotFittedError):
        model.predict(X)
    model.fit(X[:300], y[:300])
    assert (model.predict(X[300:]) == y[300:]).mean() > 0.7  # chance: 1/3
    assert model.predict_proba(X[:5]).sum(axis=1) == pytest.approx(np.ones(5), abs=1e-5)
    assert list(model.classes_) == ["a", "b", "c"] and clone(model).get_params() == model.get_params()


def test_it_stops_on_the_validation_rows_it_is_given():
    X, y = _data()
    noise = np.random.default_rng(0).permutation(y[300:])  # validation rows it cannot learn
    patient = StackableMLPClassifier(max_epochs=40, patience=40, random_state=0).fit(X[:300], y[:300], (X[300:], noise))
    hasty = StackableMLPClassifier(max_epochs=40, patience=2, random_state=0).fit(X[:300], y[:300], (X[300:], noise))
    assert patient.n_epochs_ == 40 and hasty.n_epochs_ < 20
    best = int(np.argmin([h["val_loss"] for h in hasty.history_]))
    assert hasty.n_epochs_ == best + 1 + 2  # the best epoch, then the patience


def test_a_member_learns_in_a_stack_as_it_would_alone():
    X, y = _data()
    data = [(X[:300], y[:300], X[300:], y[300:]), (X[100:], y[100:], X[:100], y[:100])]
    def make(seed, batch):
        return StackableMLPClassifier(hidden_layer_sizes=(8, 4), batch_size=batch, max_epochs=5, patience=99,
                                      random_state=seed)
    together = fit_together([make(0, 16), make(1, 32)], data)
    for (seed, batch), fitted, d in zip([(0, 16), (1, 32)], together, data):
        alone = fit_together([make(seed, batch)], [d])[0]
        np.testing.assert_allclose(fitted.predict_proba(X), alone.predict_proba(X), atol=1e-5)


def test_members_with_fewer_inputs_learn_beside_wider_ones_as_alone():
    X, y = _data()
    narrow = X[:, :3]  # a member of another feature set, in the same stack
    data = [(X[:300], y[:300], X[300:], y[300:]), (narrow[:300], y[:300], narrow[300:], y[300:])]
    def make(seed):
        return StackableMLPClassifier(hidden_layer_sizes=(8,), batch_size=16, max_epochs=5, patience=99,
                                      random_state=seed)
    wide, small = fit_together([make(0), make(1)], data)
    alone = fit_together([make(1)], [data[1]])[0]
    assert small.n_features_in_ == 3 and small.module_.weights[0].shape == (1, 3, 8)
    np.testing.assert_allclose(small.predict_proba(narrow), alone.predict_proba(narrow), atol=1e-5)
    with pytest.raises(ValueError, match="features"):
        small.predict(X)


def test_the_l2_penalty_shrinks_the_weights():
    X, y = _data()
    def norm(m):
        return sum(float((w.detach() ** 2).sum()) for w in m.module_.weights)
    free = StackableMLPClassifier(alpha=0.0, max_epochs=20, patience=99, random_state=0).fit(X, y)
    penalised = StackableMLPClassifier(alpha=5.0, max_epochs=20, patience=99, random_state=0).fit(X, y)
    assert norm(penalised) < 0.5 * norm(free)


def test_in_a_grid_search_each_fit_stops_on_its_folds_validation_rows(monkeypatch):
    import pandas as pd
    from imblearn.over_sampling import RandomOverSampler
    from imblearn.pipeline import Pipeline
    from sklearn.model_selection import StratifiedKFold

    X, y = _data(300)
    X = pd.DataFrame(X)
    y = np.where(np.arange(300) < 240, "a", y)  # imbalanced: the sampler duplicates rows
    seen = []
    original = stacked.fit_together  # what search.fit_stacked calls

    def spy(estimators, datasets, progress=False, n_inputs=None):
        seen.extend(datasets)
        return original(estimators, datasets, progress, n_inputs)

    monkeypatch.setattr(stacked, "fit_together", spy)
    pipe = Pipeline([("balance", RandomOverSampler(random_state=0)),
                     ("model", StackableMLPClassifier(max_epochs=3, random_state=0))])
    folds = StratifiedKFold(3, shuffle=True, random_state=0)
    search = search_module.FoldGridSearchCV(pipe, {"model__batch_size": [16, 32]}, cv=folds).fit(X, y)
    assert len(seen) == 6
    for train, val in search.folds_:
        for X_fit, y_fit, X_val, y_val in (d for d in seen if len(d[3]) == len(val) and (d[3] == y[val]).all()):
            fit_rows = {tuple(r) for r in np.asarray(X_fit).round(5)}
            val_rows = {tuple(r) for r in np.asarray(X_val).round(5)}
            assert not fit_rows & val_rows  # no duplicate on both sides
            assert len(X_fit) > len(train)  # oversampled, training side only
    assert all(isinstance(d[0], np.memmap) for d in seen)  # made arrays once per fold, waiting on disk


@pytest.mark.parametrize("hidden", [(6,), (6, 5)])
@pytest.mark.parametrize("members", [None, [0, 2]])
def test_the_compiled_training_step_is_autograds_bit_for_bit(hidden, members):
    """Losses and every gradient of the compiled step equal those of the forward pass, the
    row-weighted cross-entropy plus the L2 penalty per row and autograd, exactly: for every
    member or some, with one hidden layer or two, members of different inputs."""
    require_compiled()
    generator = torch.Generator().manual_seed(9)
    stack = MLPStack(5, hidden, 3, [1e-4, 0.5, 2.0], [torch.Generator().manual_seed(k) for k in range(3)], [5, 3, 5])
    all_x = torch.randn(60, 5, generator=generator)
    stepped = 3 if members is None else len(members)
    index = torch.randint(0, 60, (stepped, 7), generator=generator)
    targets = torch.randint(0, 3, (stepped * 7,), generator=generator)
    count = torch.tensor([7.0, 5.0, 6.0][:stepped])
    weight = (torch.arange(7)[None] < count[:, None]).float() / count[:, None]  # short batches padded
    chosen = None if members is None else torch.tensor(members)
    logits = stack(all_x[index], members=chosen)
    losses = torch.nn.functional.cross_entropy(logits.reshape(-1, 3), targets, reduction="none").view(stepped, -1)
    expected = (losses * weight).sum(dim=1) + stack.penalty(chosen) / count
    expected.sum().backward()
    grads = [p.grad.clone() for p in stack.parameters()]
    for p in stack.parameters():
        p.grad = None
    compiled = stack.compiled_step(all_x, index, None, None, targets, weight, chosen, count=count)
    assert torch.equal(compiled, expected.detach())
    for k, (p, grad) in enumerate(zip(stack.parameters(), grads)):
        assert p.grad.shape == grad.shape and torch.equal(p.grad, grad), k
