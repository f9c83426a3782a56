"""The sequence models: shapes, dropout masks, determinism, a planted temporal signal."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from sklearn.base import clone
from sklearn.utils import check_array

from topicutils.data.sequences import sequence_column, wide_sequences
from topicutils.models.nn.recurrent import GATES, RecurrentClassifier, RecurrentStack, VariationalRecurrent, to_tensor
from topicutils.models.nn.stacked import _MaskedAdam, dropout_mask, fit_together
from topicutils.protocol.preprocessing import SequenceScaler

from conftest import require_compiled


def _planted(n=400, steps=17, signals=3, seed=0):
    """Class 'late' has a bump in signal 0 after step 12 only; 'early' before step 4."""
    rng = np.random.default_rng(seed)
    y = rng.choice(["early", "late"], n)
    values = rng.normal(scale=0.5, size=(n, steps, signals))
    values[y == "late", 12:, 0] += 1.5
    values[y == "early", :4, 0] += 1.5
    return values, y


def test_wide_table_round_trips_to_a_tensor():
    values, _ = _planted(n=5)
    wide = wide_sequences(values, ["a", "b", "c"])
    assert list(wide.columns[:4]) == ["a@00", "b@00", "c@00", "a@01"]
    by_step_backwards = sorted(wide.columns, key=lambda c: -int(c.split("@")[1]))
    shuffled = wide[by_step_backwards].assign(participant="p")  # step order and extra columns do not matter
    np.testing.assert_allclose(to_tensor(shuffled, 17).numpy(), values.astype(np.float32))
    with pytest.raises(ValueError, match="17 steps"):
        to_tensor(values[:, :10], 17)
    np.testing.assert_array_equal(to_tensor(wide, 17).numpy().reshape(len(wide), -1),  # check_array's values
                                  check_array(wide[wide.columns], dtype=np.float32))
    gap = wide.copy()
    gap.iloc[2, 4] = np.nan
    with pytest.raises(ValueError, match=r"NaN or infinite values in 1 columns, e.g. \['b@01'\]"):
        to_tensor(gap, 17)
    with pytest.raises(ValueError, match="could not convert"):  # not numbers: check_array says what
        to_tensor(wide.astype(object).assign(**{"a@00": "x"}), 17)


def test_output_shape_and_both_cells():
    x = torch.randn(7, 17, 4)
    for cell in ("lstm", "gru"):
        assert VariationalRecurrent(4, 8, 3, cell).eval()(x).shape == (7, 3)
    with pytest.raises(ValueError, match="cell must be"):
        VariationalRecurrent(4, 8, 3, "rnn")


def test_dropout_masks_are_inverted_and_one_per_sequence():
    mask = dropout_mask((64, 4), 0.5, torch.Generator().manual_seed(0))
    assert set(mask.unique().tolist()) == {0.0, 2.0} and mask.shape == (64, 4)
    assert torch.equal(dropout_mask((64, 4), 0.0), torch.ones(64, 4))
    module = VariationalRecurrent(4, 8, 2, "gru").eval()
    x = torch.ones(64, 17, 4)
    assert torch.equal(module(x), module(x))  # a fitted network draws no masks


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_recurrent_dropout_reaches_the_state_not_only_the_inputs(cell):
    stack = RecurrentStack(4, [8], 2, cell, [torch.Generator().manual_seed(0)])
    x = torch.randn(1, 32, 17, 4)
    keep_inputs = torch.ones(1, 32, 4)
    state = dropout_mask((1, 32, 8), 0.9, torch.Generator().manual_seed(1))
    assert torch.equal(stack(x, keep_inputs, torch.ones(1, 32, 8)), stack(x))
    assert not torch.allclose(stack(x, keep_inputs, state), stack(x))  # only the recurrent mask differs


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_a_planted_temporal_signal_is_learnt(cell):
    values, y = _planted()
    model = RecurrentClassifier(cell=cell, hidden_size=8, batch_size=16, max_epochs=40, patience=8,
                                learning_rate=5e-3, random_state=0).fit(values[:300], y[:300])
    assert (model.predict(values[300:]) == y[300:]).mean() > 0.9
    proba = model.predict_proba(values[300:])
    np.testing.assert_allclose(proba.sum(axis=1), 1, rtol=1e-5)
    assert list(model.classes_) == ["early", "late"] and model.n_epochs_ == len(model.history_)


def test_same_seed_same_model():
    values, y = _planted(n=120)
    def fit():
        return RecurrentClassifier(hidden_size=4, batch_size=16, max_epochs=3, random_state=5).fit(values, y)
    np.testing.assert_array_equal(fit().predict_proba(values), fit().predict_proba(values))


def test_follows_scikit_learn_conventions():
    model = RecurrentClassifier(cell="lstm", hidden_size=32, batch_size=8, random_state=1)
    assert clone(model).get_params() == model.get_params()
    assert model.get_params()["recurrent_dropout"] == 0.1


def test_sequence_scaler_pools_steps_per_participant_and_passes_extras_through():
    values, _ = _planted(n=60)
    values[:30] += 10  # participant a is offset
    wide = wide_sequences(values, ["a", "b", "c"]).assign(participant=["a"] * 30 + ["b"] * 30, extra=1.5)
    out = SequenceScaler().fit(wide.iloc[::2]).transform(wide)
    assert list(out.columns[-1:]) == ["extra"] and (out["extra"] == 1.5).all()
    tensor = to_tensor(out, 17).numpy()
    first, second = tensor[:30, :, 1].mean(), tensor[30:, :, 1].mean()
    assert abs(first - second) < 0.2  # the offset is gone
    assert tensor.min() >= -1.5 and tensor.max() <= 1.5
    assert sequence_column("a", 3) == "a@03"


def _three_datasets():
    """Three different training/validation sets of planted sequences."""
    out = []
    for seed in range(3):
        values, y = _planted(n=90 + 10 * seed, seed=seed)
        out.append((values[:-30], y[:-30], values[-30:], y[-30:]))
    return out


def test_a_member_learns_in_a_stack_as_it_would_alone():
    data = _three_datasets()
    settings = [dict(hidden_size=8, batch_size=16), dict(hidden_size=32, batch_size=8), dict(hidden_size=16, batch_size=32)]
    def make(s, seed):
        return RecurrentClassifier(max_epochs=4, patience=99, random_state=seed, **s)
    together = fit_together([make(s, seed) for seed, s in enumerate(settings)], data)
    for seed, (s, d, member) in enumerate(zip(settings, data, together)):
        alone = fit_together([make(s, seed)], [d])[0]
        np.testing.assert_allclose(member.predict_proba(d[2]), alone.predict_proba(d[2]), atol=1e-4)
        assert member.module_.stack.hidden_sizes == [s["hidden_size"]]  # unpadded copy of the member
        assert [h["val_loss"] for h in member.history_] == pytest.approx([h["val_loss"] for h in alone.history_], abs=1e-4)


def test_fits_and_predictions_run_on_the_models_threads(monkeypatch):
    X, y = _planted(n=120)
    model = RecurrentClassifier(hidden_size=4, max_epochs=2, random_state=0, threads=1)
    seen = []
    step = RecurrentStack.compiled_step
    monkeypatch.setattr(RecurrentStack, "compiled_step",
                        lambda self, *a, **k: seen.append(("fit", torch.get_num_threads())) or step(self, *a, **k))
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        model.fit(X, y)
        torch.set_num_threads(2)
        forward = model._forward
        model._forward = lambda inputs: seen.append(("predict", torch.get_num_threads())) or forward(inputs)
        model.predict(X)
        assert torch.get_num_threads() == 1  # and the process goes on on one
    finally:
        torch.set_num_threads(before)
    assert seen and set(seen) == {("fit", 1), ("predict", 1)}


def test_members_with_fewer_signals_learn_beside_wider_ones_as_alone():
    data = _three_datasets()
    narrow = [(d[0][:, :, :2], d[1], d[2][:, :, :2], d[3]) for d in data]  # another feature set's members
    # the wide members stop first: the narrow ones go on alone in a stack of the wide's inputs
    def make(seed):
        return RecurrentClassifier(hidden_size=8, batch_size=16, max_epochs=2 if seed < 3 else 4, patience=99,
                                   random_state=seed)
    together = fit_together([make(k) for k in range(6)], data + narrow)
    for k, (d, member) in enumerate(zip(data + narrow, together)):
        alone = fit_together([make(k)], [d])[0]
        assert member.n_epochs_ == alone.n_epochs_ == (2 if k < 3 else 4)
        assert member.n_features_in_ == d[0].shape[-1] == member.module_.stack.w_input.shape[1]
        np.testing.assert_allclose(member.predict_proba(d[2]), alone.predict_proba(d[2]), atol=1e-4)


def test_members_stop_early_each_on_its_own_validation_rows():
    values, y = _planted(n=150)
    noise = np.random.default_rng(3).permutation(y[-50:])  # validation labels without signal: stops early
    patient, hasty = RecurrentClassifier(max_epochs=15, patience=15, random_state=0), \
        RecurrentClassifier(max_epochs=15, patience=2, random_state=0)
    fit_together([patient, hasty], [(values[:100], y[:100], values[100:], y[100:]),
                                    (values[:100], y[:100], values[100:], noise)])
    assert patient.n_epochs_ == 15 and hasty.n_epochs_ < 15
    best = int(np.argmin([h["val_loss"] for h in hasty.history_]))
    assert hasty.n_epochs_ == best + 1 + 2  # the best epoch, then the patience
    model = RecurrentClassifier(max_epochs=3, random_state=0).fit(values[:100], y[:100],
                                                                  validation_data=(values[100:], y[100:]))
    assert model.n_epochs_ == 3
    with pytest.raises(ValueError, match="classes"):
        fit_together([RecurrentClassifier()], [(values[:100], y[:100], values[100:], np.full(50, "other"))])


def test_the_masked_optimiser_is_adam_and_leaves_members_out_untouched():
    torch.manual_seed(0)
    start = torch.randn(3, 5)
    stacked = torch.nn.Parameter(start.clone())
    reference = [torch.nn.Parameter(start[k].clone()) for k in range(3)]
    masked = _MaskedAdam([stacked], torch.tensor([0.1, 0.1, 0.1]))
    plain = [torch.optim.Adam([p], lr=0.1) for p in reference]
    for step in range(6):
        members = torch.tensor([0, 2] if step % 2 else [0, 1, 2])  # member 1 sits out every other step
        target = torch.randn(5)
        stacked.grad = None
        ((stacked[members] - target) ** 2).sum().backward()
        before = stacked.detach().clone()
        masked.step(members)
        for k in members.tolist():
            plain[k].zero_grad()
            ((reference[k] - target) ** 2).sum().backward()
            plain[k].step()
        if step % 2:
            assert torch.equal(stacked[1], before[1])
    for k in range(3):
        torch.testing.assert_close(stacked[k], reference[k].detach())


def test_the_compiled_optimiser_step_is_the_tensor_operations_bit_for_bit():
    """The compiled Adam step gives the values of the tensor operations exactly, for every
    member or some, with a parameter that has no gradient, over steps whose moments grow."""
    require_compiled()
    generator = torch.Generator().manual_seed(5)
    shapes = [(4, 7, 3), (4, 6), (4, 2, 33)]  # 93 values a member: vector loops end with a remainder
    start = [torch.randn(shape, generator=generator) for shape in shapes]
    runs = {}
    for compiled in (False, True):
        params = [torch.nn.Parameter(t.clone()) for t in start]
        optimiser = _MaskedAdam(params, torch.tensor([1e-3, 3e-3, 1e-2, 0.1]), compiled=compiled)
        draw = torch.Generator().manual_seed(6)
        for step in range(25):
            for k, p in enumerate(params):
                p.grad = None if (k == 1 and step % 3 == 0) else torch.randn(p.shape, generator=draw) * (step + 1)
            optimiser.step(torch.tensor([0, 1, 2, 3] if step % 2 else [1, 3]))
        runs[compiled] = [p.detach() for p in params] + [optimiser.first, optimiser.second]
    assert not torch.equal(runs[True][0], start[0])
    for python, compiled in zip(runs[False], runs[True]):
        assert torch.equal(compiled, python)


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_a_pass_without_gradients_runs_a_few_members_at_a_time_to_the_same_logits(cell):
    stack = RecurrentStack(4, [3, 8, 5], 2, cell, [torch.Generator().manual_seed(k) for k in range(3)])
    x = torch.randn(3, 40, 17, 4, generator=torch.Generator().manual_seed(7))
    whole = stack(x).detach()  # with gradients: every member at once
    stack.chunk_values = 17 * 40 * GATES[cell] * 8 * 2  # two members a pass
    with torch.no_grad():
        assert torch.equal(stack(x), whole)
        assert torch.equal(stack(x[[2, 0]], members=[2, 0]), whole[[2, 0]])


@pytest.mark.parametrize("cell", ["lstm", "gru"])
@pytest.mark.parametrize("masked", [True, False])
@pytest.mark.parametrize("members", [None, [0, 2]])
def test_the_compiled_training_step_is_autograds_bit_for_bit(cell, masked, members):
    """Losses and every gradient of the compiled step equal those of the forward pass, the
    row-weighted cross-entropy and autograd, exactly: for every member or some, with and
    without dropout masks (as fit_together steps a stack)."""
    require_compiled()
    generator = torch.Generator().manual_seed(8)
    stack = RecurrentStack(5, [6, 6, 6], 3, cell, [torch.Generator().manual_seed(k) for k in range(3)])
    all_x = torch.randn(60, 17, 5, generator=generator)
    stepped = 3 if members is None else len(members)
    index = torch.randint(0, 60, (stepped, 7), generator=generator)
    targets = torch.randint(0, 3, (stepped * 7,), generator=generator)
    weight = torch.full((stepped, 7), 1 / 7)
    masks = (dropout_mask((stepped, 7, 5), 0.3, generator), dropout_mask((stepped, 7, 6), 0.3, generator)) \
        if masked else (None, None)
    chosen = None if members is None else torch.tensor(members)
    logits = stack(all_x[index], *masks, members=chosen)
    losses = torch.nn.functional.cross_entropy(logits.reshape(-1, 3), targets, reduction="none").view(stepped, -1)
    expected = (losses * weight).sum(dim=1)
    expected.sum().backward()
    grads = [p.grad.clone() for p in stack.parameters()]
    for p in stack.parameters():
        p.grad = None
    compiled = stack.compiled_step(all_x, index, *masks, targets, weight, chosen)
    assert torch.equal(compiled, expected.detach())
    for name, p, grad in zip(("w_input", "b_input", "w_state", "b_state", "w_output", "b_output"), stack.parameters(), grads):
        assert p.grad.shape == grad.shape and torch.equal(p.grad, grad), name
    assert RecurrentStack(5, [6, 8], 3, cell).compiled_step(all_x, index[:2], None, None, targets[:14], weight[:2]) is None


def test_padded_units_of_a_stack_stay_silent():
    stack = RecurrentStack(4, [3, 8], 2, "lstm", [torch.Generator().manual_seed(k) for k in range(2)])
    x = torch.randn(2, 5, 17, 4)
    alone = stack.member(0)
    torch.testing.assert_close(stack(x)[0], alone(x[:1])[0])
    stack(x).sum().backward()
    assert torch.all(stack.w_state.grad[0, 3:] == 0) and torch.all(stack.w_input.grad[0, :, :, 3:] == 0)


def test_sklearn_recognises_the_sequence_scaler_as_a_transformer_and_an_unfitted_model():
    from sklearn.base import is_classifier
    from sklearn.exceptions import NotFittedError
    from sklearn.utils._tags import get_tags

    assert get_tags(SequenceScaler()).transformer_tags is not None
    assert is_classifier(RecurrentClassifier())
    with pytest.raises(NotFittedError):
        RecurrentClassifier().predict(np.zeros((2, 17, 3)))


@pytest.fixture(params=["python", "compiled"])
def recurrence(request, monkeypatch):
    """Each of the two implementations of the recurrence in turn: the Python loop and the
    compiled one, which must build wherever the tests run unless $TOPICUTILS_FUSED=0."""
    from topicutils.models.nn import fused_recurrent

    if request.param == "python":
        monkeypatch.setattr(fused_recurrent, "available", lambda: False)
    else:
        require_compiled()
    return request.param


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_a_member_is_pytorch_s_own_cell_forward_and_backward(cell, recurrence):
    """The hand-written unrolling (and its backward pass), in Python and compiled, computes
    what ``nn.LSTM``/``nn.GRU`` with a dense layer on the last state compute, weights'
    gradients included."""
    n_inputs, hidden, gates = 3, 5, {"lstm": 4, "gru": 3}[cell]
    stack = RecurrentStack(n_inputs, [hidden], 2, cell, [torch.Generator().manual_seed(1)])
    reference = (torch.nn.LSTM if cell == "lstm" else torch.nn.GRU)(n_inputs, hidden, batch_first=True)
    with torch.no_grad():
        reference.weight_ih_l0.copy_(stack.w_input[0].reshape(n_inputs, gates * hidden).T)
        reference.bias_ih_l0.copy_(stack.b_input[0].reshape(-1))
        reference.weight_hh_l0.copy_(stack.w_state[0].reshape(hidden, gates * hidden).T)
        reference.bias_hh_l0.copy_(stack.b_state[0].reshape(-1))
    x = torch.randn(6, 17, n_inputs, generator=torch.Generator().manual_seed(2))
    expected = reference(x)[0][:, -1] @ stack.w_output[0] + stack.b_output[0]
    ours = stack(x[None])[0]
    torch.testing.assert_close(ours, expected)
    expected.square().sum().backward()
    ours.square().sum().backward()
    torch.testing.assert_close(stack.w_state.grad[0].reshape(hidden, -1).T, reference.weight_hh_l0.grad)
    torch.testing.assert_close(stack.b_state.grad[0].reshape(-1), reference.bias_hh_l0.grad)
    torch.testing.assert_close(stack.w_input.grad[0].reshape(n_inputs, -1).T, reference.weight_ih_l0.grad)
    torch.testing.assert_close(stack.b_input.grad[0].reshape(-1), reference.bias_ih_l0.grad)
    with torch.no_grad():  # the path without a backward pass gives the same logits
        torch.testing.assert_close(stack(x[None])[0], ours.detach())


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_the_unrolled_backward_pass_matches_finite_differences_with_recurrent_dropout(cell):
    from topicutils.models.nn.recurrent import _Unrolled

    gates, generator = {"lstm": 4, "gru": 3}[cell], torch.Generator().manual_seed(0)
    members, steps, batch, width = 2, 4, 3, 4
    projected = torch.randn(members, steps, batch, gates, width, dtype=torch.double, generator=generator)
    w_state = 0.5 * torch.randn(members, width, gates * width, dtype=torch.double, generator=generator)
    inner = torch.randn(members, 1, width, dtype=torch.double, generator=generator) if cell == "gru" else None
    mask = dropout_mask((members, batch, width), 0.4, generator).double()
    inputs = tuple(t.requires_grad_() for t in (projected, w_state, inner) if t is not None)
    call = (lambda *args: _Unrolled.apply(*args, None, mask, cell)) if inner is None else \
        (lambda *args: _Unrolled.apply(*args, mask, cell))
    assert torch.autograd.gradcheck(call, inputs)


def _recurrence_inputs(cell, seed, members, batch, width, masked):
    """Random arguments of the recurrence (as :func:`topicutils.models.nn.recurrent.unroll` takes
    them) over 17 steps, and the generator that drew them."""
    gates, generator = {"lstm": 4, "gru": 3}[cell], torch.Generator().manual_seed(seed)
    projected = torch.randn(members, 17, batch, gates, width, generator=generator)
    w_state = 0.4 * torch.randn(members, width, gates * width, generator=generator)
    inner = torch.randn(members, 1, width, generator=generator) if cell == "gru" else None
    mask = dropout_mask((members, batch, width), 0.3, generator) if masked else None
    return projected, w_state, inner, mask, generator


@pytest.mark.parametrize("cell", ["lstm", "gru"])
@pytest.mark.parametrize("masked", [True, False])
def test_the_compiled_recurrence_is_the_python_loop_with_recurrent_dropout(cell, masked):
    """Last states and every gradient of the compiled loops equal the Python ones to float
    rounding, for a stack of several members with and without a recurrent dropout mask."""
    from topicutils.models.nn.fused_recurrent import FusedUnrolled
    from topicutils.models.nn.recurrent import _Unrolled

    require_compiled()
    projected, w_state, inner, mask, generator = _recurrence_inputs(cell, 3, 3, 5, 12, masked)
    upstream = torch.randn(3, 5, 12, generator=generator)
    results = []
    for function in (_Unrolled, FusedUnrolled):
        inputs = [t.clone().requires_grad_() for t in (projected, w_state, inner) if t is not None]
        h = function.apply(inputs[0], inputs[1], inputs[2] if inner is not None else None, mask, cell)
        (h * upstream).sum().backward()
        results.append([h.detach()] + [t.grad for t in inputs])
    for python, compiled in zip(*results):
        torch.testing.assert_close(compiled, python, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("cell", ["lstm", "gru"])
@pytest.mark.parametrize("masked", [True, False])
def test_the_compiled_last_state_without_gradients_is_the_differentiable_one(cell, masked):
    """Where no gradient is asked for, the compiled recurrence keeps nothing for a backward
    pass (member by member) and gives the last state that the differentiable pass gives."""
    from topicutils.models.nn.fused_recurrent import FusedUnrolled, last_state

    require_compiled()
    projected, w_state, inner, mask, _ = _recurrence_inputs(cell, 4, 4, 37, 10, masked)
    kept = FusedUnrolled.apply(projected.requires_grad_(), w_state, inner, mask, cell)
    assert kept.requires_grad
    with torch.no_grad():
        alone = last_state(projected, w_state, inner, mask, cell)
    assert not alone.requires_grad
    torch.testing.assert_close(alone, kept.detach(), rtol=1e-6, atol=1e-6)
