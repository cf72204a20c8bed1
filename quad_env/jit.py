"""How the compiled core is built: one numba decorator per role, so every part compiles alike.

* :data:`kernel` — a compiled function called from Python (a batch loop or a helper).
* :data:`row` — a per-vehicle function (one row of a batch: the plant derivative, RK4, the IBS,
  the mixer, the reference, the wind) that batch kernels call in their inner loops. Row
  functions are inlined into their callers at numba-IR level. Left as calls, every compiled
  call increfs and decrefs each array argument with an atomic instruction — ten per plant
  derivative, ≈ 70 per physics step — and on two threads that share one batch array those
  contend for one cache line; inlined, numba prunes them (docs/benchmarks.md, "Where the time
  goes"). Inlining changes no arithmetic: results are bit-identical. A row function called
  from Python (tests, helpers) still compiles on its own.
* :func:`serial_and_parallel` — one batch loop built twice, on one core and on all.

All roles use numpy's error model (division by zero gives inf/NaN, caught by the kernels'
finiteness checks, instead of raising inside a compiled loop) and numba's on-disk cache.
"""

from __future__ import annotations

import types

import numba as nb

kernel = nb.njit(cache=True, error_model="numpy")
"""Decorator: a compiled function called from Python."""

row = nb.njit(cache=True, error_model="numpy", inline="always")
"""Decorator: a per-vehicle function inlined into the kernels that call it."""


def serial_and_parallel(fn):
    """Compile one batch loop twice: on one core and across all cores (``prange``).

    The parallel build gets its own function name: numba's on-disk cache is keyed by the
    function's name and line, so two builds of one function would share (and swap) entries.
    """
    clone = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel",
                               fn.__defaults__, fn.__closure__)
    clone.__qualname__ = fn.__qualname__ + "_parallel"
    return (nb.njit(cache=True, error_model="numpy")(fn),
            nb.njit(cache=True, error_model="numpy", parallel=True)(clone))
