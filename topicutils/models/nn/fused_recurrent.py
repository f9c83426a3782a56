"""The stacked LSTM/GRU recurrence compiled: each step's element-wise work in one pass
(and the stacked networks' optimiser step).

:class:`topicutils.models.nn.recurrent._Unrolled` runs the recurrence and its backward pass as about
a dozen tensor operations per step. On this book's small networks a batch's time goes
mostly to those operations' dispatch and passes over memory, not to the matrix products.
``fused_recurrent.cpp`` does the same arithmetic with each step's gates in one loop over
the units, vectorised by the compiler (the products stay with ATen's ``bmm``). It is built
on first use by :func:`torch.utils.cpp_extension.load` (g++ and ninja; some seconds) for
the CPU it runs on (``-march=native``), in ``$TORCH_EXTENSIONS_DIR`` (by default
``~/.cache/torch_extensions``), in a folder named by a hash of the source, the flags, the
versions of torch and Python and the CPU's instruction sets; later processes load that
build directly. The set-up builds it (``python -m topicutils.models.nn.fused_recurrent``).

A pass without gradients (a validation or prediction pass, :func:`last_state`) keeps
nothing for a backward pass and runs member by member, so that its state stays in cache
however many rows it has. The same library holds the optimiser step of every stacked
network (LSTM, GRU and MLP, :class:`topicutils.models.nn.stacked._MaskedAdam`): two compiled passes
over each member's values instead of a dozen tensor operations, equal to them bit for bit;
and a stack's whole training step (``train_step``,
:meth:`topicutils.models.nn.recurrent.RecurrentStack.compiled_step`; ``mlp_train_step``,
:meth:`topicutils.models.nn.mlp.MLPStack.compiled_step`): forward pass, weighted cross-entropy (and
the MLP's L2 penalty) and backward pass in one call, with the ATen operations autograd
would run, so that its losses and gradients are autograd's bit for bit.

Where it cannot be built (no compiler), or where ``$TOPICUTILS_FUSED=0`` asks so,
:func:`available` is false and the Python loop is used. The two agree to float rounding
(``tests/models/test_recurrent.py``), not bit for bit. ``TOPICUTILS_FUSED=0 python
benchmarks/stacked.py`` against ``python benchmarks/stacked.py`` times the two.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import subprocess
import warnings
from pathlib import Path

import torch

from topicutils.utils.cache import cpu_signature

SOURCE = Path(__file__).with_name("fused_recurrent.cpp")
#: Set to 0 to use the Python loop even where the compiled one can be built.
FUSED_ENV = "TOPICUTILS_FUSED"


#: g++'s flags: vectorised for this CPU (no trapping maths lets it if-convert the clamps).
CFLAGS = ["-O3", "-march=native", "-fopenmp-simd", "-fno-trapping-math", "-fno-tree-loop-distribute-patterns"]


def _build_folder() -> Path:
    """Where this source, these flags, this torch and this CPU's build lives."""
    from torch.utils import cpp_extension

    key = hashlib.sha256("\0".join([SOURCE.read_text(), *CFLAGS, torch.__version__, platform.python_version(),
                                    cpu_signature()]).encode()).hexdigest()[:12]
    root = Path(os.environ.get("TORCH_EXTENSIONS_DIR") or cpp_extension.get_default_build_root())
    return root / f"topicutils_fused_{key}"


@functools.cache
def _library() -> bool:
    """Load the compiled recurrence, building it first if this machine has no build of
    this version; False where it cannot be built.

    A finished build is loaded directly. torch's loader is called only to build, one
    process at a time under a lock that the system releases if its holder dies: torch's
    own lock is a file that a killed process leaves behind, after which every later load
    would wait for ever."""
    if os.environ.get(FUSED_ENV, "1") == "0":
        return False
    from torch.utils import cpp_extension

    folder = _build_folder()
    library = folder / f"{folder.name}.so"
    try:
        if not library.is_file():
            import fcntl  # POSIX only: elsewhere this fails as a build would, and the Python loop is used

            folder.mkdir(parents=True, exist_ok=True)
            with open(folder / "build.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be building it: wait for it
                if not library.is_file():
                    (folder / "lock").unlink(missing_ok=True)  # torch's, left by a build that was killed
                    cpp_extension.load(folder.name, [str(SOURCE)], extra_cflags=CFLAGS, build_directory=str(folder),
                                       is_python_module=False, verbose=False)
                    return True  # torch's loader has loaded it
        torch.ops.load_library(str(library))
    except (OSError, RuntimeError, ImportError, subprocess.CalledProcessError) as error:  # no compiler, a failed build
        first = str(error).splitlines()[0] if str(error) else ""
        warnings.warn(f"the compiled recurrence ({SOURCE.name}) could not be built, so the slower Python loop "
                      f"is used ({type(error).__name__}: {first}); install g++ and ninja, or set {FUSED_ENV}=0 "
                      f"to silence this", RuntimeWarning, stacklevel=3)
        return False
    return True


def available() -> bool:
    """Whether the compiled recurrence is used (built here, and not turned off)."""
    return _library()


def path() -> str:
    """Which recurrence (and optimiser step) this process runs: ``"compiled"`` or
    ``"python"``. The two agree to float rounding only, so cached fits name it."""
    return "compiled" if available() else "python"


def last_state(projected, w_state, inner, state_mask, cell) -> torch.Tensor:
    """The last state of a stacked LSTM or GRU layer, the arguments as
    :func:`topicutils.models.nn.recurrent.unroll` takes them; differentiable where a gradient is
    asked for (:class:`FusedUnrolled`), else computed without keeping anything for a
    backward pass, member by member (a validation or prediction pass over many rows)."""
    if torch.is_grad_enabled() and any(t is not None and t.requires_grad for t in (projected, w_state, inner)):
        return FusedUnrolled.apply(projected, w_state, inner, state_mask, cell)
    projected, inner, mask, gru = _op_arguments(projected, inner, state_mask, cell)
    return torch.ops.topicutils_fused.forward(projected, w_state, inner, mask, gru, False)[0]


def _op_arguments(projected, inner, state_mask, cell):
    """The compiled forward's arguments: contiguous, with empty tensors for what is absent."""
    gru = cell == "gru"
    empty = projected.new_empty(0)
    inner = inner.reshape(inner.shape[0], -1).contiguous() if gru else empty
    mask = empty if state_mask is None else state_mask.contiguous()
    return projected.contiguous(), inner, mask, gru


class FusedUnrolled(torch.autograd.Function):
    """:class:`topicutils.models.nn.recurrent._Unrolled` with the compiled loops: the last state of
    a stacked LSTM or GRU layer, and its backward pass through time."""

    @staticmethod
    def forward(ctx, projected, w_state, inner, state_mask, cell):
        projected, inner, mask, gru = _op_arguments(projected, inner, state_mask, cell)
        h, masked, kept, carried = torch.ops.topicutils_fused.forward(projected, w_state, inner, mask, gru, True)
        ctx.gru = gru
        ctx.save_for_backward(w_state, mask, masked, kept, carried)
        return h

    @staticmethod
    def backward(ctx, dh):
        w_state, mask, masked, kept, carried = ctx.saved_tensors
        d_projected, d_w_state, d_inner = torch.ops.topicutils_fused.backward(dh, w_state, mask, masked, kept, carried, ctx.gru)
        return d_projected, d_w_state, d_inner if ctx.gru else None, None, None


def main() -> None:
    """Build the compiled recurrence now (``python -m topicutils.models.nn.fused_recurrent``; the set-up does)."""
    used = available()
    print(f"recurrence: {'compiled' if used else 'Python loop'} ({SOURCE.name})")


if __name__ == "__main__":
    main()
