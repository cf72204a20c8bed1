"""The dense layers every learned compensator's numpy inference runs (one compiled copy).

No BLAS: each output is summed in a fixed order (BLAS's summation order and FMA use depend on
the CPU, and its worker threads spin against the simulator's for the small matrices of a
policy), tanh is the C library's: the same bits on every x86-64 CPU whose glibc runs its FMA
build of tanh (it picks a build per CPU: FMA and AVX2, else FMA4 or SSE2, which differ in the
last bits; docs/reproducibility.md).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from quad_env.jit import inline, serial_and_parallel
from quad_env.physics import ieee

ACTIVATIONS = {"tanh": 1, "relu": 2}
"""Hidden-layer activations the forward pass knows, with their kernel codes."""


@inline
def _unit(h_t, w, b, act, out_t, j):
    """Output ``j`` of :func:`dense` for every row: b_j + w_j0·h_0 + w_j1·h_1 + … in order."""
    n = h_t.shape[1]
    for r in range(n):
        out_t[j, r] = b[j]
    for k in range(w.shape[1]):
        wjk = w[j, k]
        for r in range(n):
            out_t[j, r] += wjk * h_t[k, r]
    if act == 1:
        for r in range(n):
            out_t[j, r] = ieee.tanh(out_t[j, r])
    elif act == 2:
        for r in range(n):
            out_t[j, r] = max(out_t[j, r], 0.0)


def _units(h_t, w, b, act, out_t):
    for j in nb.prange(w.shape[0]):
        # int64: a parallel loop's index is uint64, which would compile the body again.
        _unit(h_t, w, b, act, out_t, np.int64(j))


_units_serial, _units_parallel = serial_and_parallel(_units)

PARALLEL_ROWS = 64
"""Batches of at least this many rows spread their output units over all cores (the C
library's tanh is most of a layer's time, one call per unit and row); smaller ones stay on one."""


def dense(h_t: np.ndarray, w: np.ndarray, b: np.ndarray, act: int, out_t: np.ndarray) -> None:
    """out_t = act(w @ h_t + b) on transposed batches: ``h_t (k, n)`` → ``out_t (m, n)``.

    Each output is b_j + w_j0·h_0 + w_j1·h_1 + … summed in that order (no BLAS kernel, whose
    summation order and FMA use depend on the CPU), vectorised across the batch; tanh is the
    C library's. An output's bits do not depend on the batch or on the core that computes it.
    """
    kernel_ = _units_parallel if h_t.shape[1] >= PARALLEL_ROWS else _units_serial
    kernel_(h_t, w, b, act, out_t)


def forward(layers: list[tuple[np.ndarray, np.ndarray]], act: int, h: np.ndarray) -> np.ndarray:
    """The MLP ``layers`` [(w (m, k), b (m,)), …] on normalised inputs ``h (n, k)`` → ``(n, m)``.

    Hidden layers use activation code ``act`` (:data:`ACTIVATIONS`), the last none.
    """
    h_t = np.ascontiguousarray(np.asarray(h, dtype=np.float64).T)
    for i, (w, b) in enumerate(layers):
        out_t = np.empty((w.shape[0], h_t.shape[1]))
        dense(h_t, w, b, act if i < len(layers) - 1 else 0, out_t)
        h_t = out_t
    return h_t.T
