"""The stacked LSTM/GRU recurrence compiled: each step's element-wise work in one pass.

:class:`topicutils.recurrent._Unrolled` runs the recurrence and its backward pass as about
a dozen tensor operations per step. On this book's small networks a batch's time goes
mostly to those operations' dispatch and passes over memory, not to the matrix products.
``fused_recurrent.cpp`` does the same arithmetic with each step's gates in one loop over
the units, vectorised by the compiler (the products stay with ATen's ``bmm``). It is built
on first use by :func:`torch.utils.cpp_extension.load` (g++ and ninja; some seconds, once
per machine and version of the source, kept in ``$TORCH_EXTENSIONS_DIR``, by default
``~/.cache/torch_extensions``), for the CPU it runs on (``-march=native``, the build folder
named by the CPU's instruction sets). The set-up builds it (``python -m
topicutils.fused_recurrent``), so that parallel workers never race to.

Where it cannot be built (no compiler), or where ``$TOPICUTILS_FUSED=0`` asks so,
:func:`available` is false and the Python loop is used. The two agree to float rounding
(``tests/test_recurrent.py``), not bit for bit. ``TOPICUTILS_FUSED=0 python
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

SOURCE = Path(__file__).with_name("fused_recurrent.cpp")
#: Set to 0 to use the Python loop even where the compiled one can be built.
FUSED_ENV = "TOPICUTILS_FUSED"


def _machine() -> str:
    """A short signature of this CPU's kind and instruction sets: a build for one machine
    (``-march=native``) is never loaded on another that shares the build folder."""
    flags = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        flags = next((line for line in cpuinfo.read_text().splitlines() if line.startswith("flags")), "")
    return hashlib.sha256(f"{platform.machine()} {platform.processor()} {flags}".encode()).hexdigest()[:10]


@functools.cache
def _library() -> bool:
    """Build (or find built) and load the compiled recurrence; False where it cannot be."""
    if os.environ.get(FUSED_ENV, "1") == "0":
        return False
    from torch.utils import cpp_extension

    try:
        cpp_extension.load(f"topicutils_fused_{_machine()}", [str(SOURCE)], is_python_module=False, verbose=False,
                           extra_cflags=["-O3", "-march=native", "-fopenmp-simd", "-fno-trapping-math",
                                         "-fno-tree-loop-distribute-patterns"])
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


class FusedUnrolled(torch.autograd.Function):
    """:class:`topicutils.recurrent._Unrolled` with the compiled loops: the last state of
    a stacked LSTM or GRU layer, and its backward pass through time."""

    @staticmethod
    def forward(ctx, projected, w_state, inner, state_mask, cell):
        gru = cell == "gru"
        empty = projected.new_empty(0)
        inner = inner.reshape(inner.shape[0], -1).contiguous() if gru else empty
        mask = empty if state_mask is None else state_mask.contiguous()
        h, masked, kept, carried = torch.ops.topicutils_fused.forward(projected.contiguous(), w_state, inner, mask, gru)
        ctx.gru = gru
        ctx.save_for_backward(w_state, mask, masked, kept, carried)
        return h

    @staticmethod
    def backward(ctx, dh):
        w_state, mask, masked, kept, carried = ctx.saved_tensors
        d_projected, d_w_state, d_inner = torch.ops.topicutils_fused.backward(dh, w_state, mask, masked, kept, carried, ctx.gru)
        return d_projected, d_w_state, d_inner if ctx.gru else None, None, None


def main() -> None:
    """Build the compiled recurrence now (``python -m topicutils.fused_recurrent``; the set-up does)."""
    used = available()
    print(f"recurrence: {'compiled' if used else 'Python loop'} ({SOURCE.name})")


if __name__ == "__main__":
    main()
