"""The dense layers every learned compensator's numpy inference runs (one compiled copy).

No BLAS: each output is summed in a fixed order (BLAS's summation order and FMA use depend on
the CPU, and its worker threads spin against the simulator's for the small matrices of a
policy), tanh is the C library's. The same bits on every x86-64 CPU.
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.jit import kernel

ACTIVATIONS = {"tanh": 1, "relu": 2}
"""Hidden-layer activations the forward pass knows, with their kernel codes."""


@kernel
def _dense(h_t, w, b, act, out_t):
    """out_t = act(w @ h_t + b) on transposed batches: ``h_t (k, n)`` → ``out_t (m, n)``.

    Each output is b_j + w_j0·h_0 + w_j1·h_1 + … summed in that order (no BLAS kernel, whose
    summation order and FMA use depend on the CPU), vectorised across the batch; tanh is the
    C library's. The same bits on every x86-64 CPU.
    """
    n = h_t.shape[1]
    for j in range(w.shape[0]):
        for r in range(n):
            out_t[j, r] = b[j]
        for k in range(w.shape[1]):
            wjk = w[j, k]
            for r in range(n):
                out_t[j, r] += wjk * h_t[k, r]
        if act == 1:
            for r in range(n):
                out_t[j, r] = math.tanh(out_t[j, r])
        elif act == 2:
            for r in range(n):
                out_t[j, r] = max(out_t[j, r], 0.0)


def forward(layers: list[tuple[np.ndarray, np.ndarray]], act: int, h: np.ndarray) -> np.ndarray:
    """The MLP ``layers`` [(w (m, k), b (m,)), …] on normalised inputs ``h (n, k)`` → ``(n, m)``.

    Hidden layers use activation code ``act`` (:data:`ACTIVATIONS`), the last none.
    """
    h_t = np.ascontiguousarray(np.asarray(h, dtype=np.float64).T)
    for i, (w, b) in enumerate(layers):
        out_t = np.empty((w.shape[0], h_t.shape[1]))
        _dense(h_t, w, b, act if i < len(layers) - 1 else 0, out_t)
        h_t = out_t
    return h_t.T
