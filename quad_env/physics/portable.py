"""Element-wise transcendental functions that give the same bits on every CPU.

numpy dispatches its float64 ``sin``, ``cos``, ``exp``, ``log``, ``tan``, ``arctan2``,
``power``, ``tanh`` … to SIMD code chosen for the CPU it runs on (AVX-512 SVML kernels, AVX2
kernels, or the C library's scalar functions), and those differ in the last bits; the C
library's own functions are built per CPU too (glibc's FMA builds, docs/reproducibility.md).
Anything on the path from a seed to an episode — the trajectory shapes, the authority check
that accepts or redraws a draw, the start state, the turbulence filters — goes through the
functions here instead: compiled loops over the model's own IEEE-only functions
(:mod:`quad_env.physics.ieee`, :mod:`quad_env.physics.trig` for sine and cosine), whatever the
CPU and its vector width. Arithmetic (``+ − × ÷``, ``sqrt``) is IEEE-exact in numpy and needs
no wrapper (a hypotenuse is written √(a² + b²), not ``hypot``, whose results differ between C
libraries).

Every function takes array-likes (broadcast against each other) and returns a float64 array of
the broadcast shape. The test suite checks each against :mod:`quad_env.physics.ieee` element
for element, and that no numpy transcendental ufunc is called while an episode is drawn.
"""

from __future__ import annotations

import numpy as np

from quad_env.jit import kernel
from quad_env.physics import ieee, trig


@kernel
def _unary(code, a, out):
    for i in range(a.shape[0]):
        v = a[i]
        if code == 0:
            out[i] = ieee.exp(v)
        elif code == 1:
            out[i] = ieee.log(v)
        elif code == 4:
            out[i] = ieee.tan(v)
        elif code == 5:
            out[i] = ieee.acos(v)
        elif code == 6:
            out[i] = ieee.expm1(v)
        else:
            out[i] = ieee.tanh(v)


@kernel
def _binary(code, a, b, out):
    for i in range(a.shape[0]):
        if code == 0:
            out[i] = ieee.atan2(a[i], b[i])
        else:
            out[i] = ieee.pow(a[i], b[i])


def _apply_unary(code: int, a) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    flat = np.ascontiguousarray(arr.reshape(-1))
    out = np.empty(flat.size)
    _unary(code, flat, out)
    return out.reshape(arr.shape)


def _apply_binary(code: int, a, b) -> np.ndarray:
    x, y = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    out = np.empty(x.size)
    # Copies: a broadcast view handed to numba would be flagged read-only by a future numpy.
    _binary(code, np.array(x, copy=True).reshape(-1), np.array(y, copy=True).reshape(-1), out)
    return out.reshape(x.shape)


def exp(a) -> np.ndarray:
    """e^a."""
    return _apply_unary(0, a)


def log(a) -> np.ndarray:
    """Natural logarithm (−inf at 0, NaN below)."""
    return _apply_unary(1, a)


def sin(a) -> np.ndarray:
    """Sin a, a in rad (:func:`quad_env.physics.trig.sincos`)."""
    return trig.sincos_array(a)[0]


def cos(a) -> np.ndarray:
    """Cos a, a in rad (:func:`quad_env.physics.trig.sincos`)."""
    return trig.sincos_array(a)[1]


def tan(a) -> np.ndarray:
    """Tan a, a in rad."""
    return _apply_unary(4, a)


def arccos(a) -> np.ndarray:
    """Acos a in [0, π] rad (NaN outside [−1, 1])."""
    return _apply_unary(5, a)


def expm1(a) -> np.ndarray:
    """e^a − 1, accurate near 0."""
    return _apply_unary(6, a)


def tanh(a) -> np.ndarray:
    """Tanh a."""
    return _apply_unary(7, a)


def arctan2(y, x) -> np.ndarray:
    """atan2(y, x) in [−π, π] rad."""
    return _apply_binary(0, y, x)


@kernel
def _gammainc(n, x, out):
    for i in range(x.shape[0]):
        out[i] = ieee.gammainc_int(n, x[i])


def gammainc(n: int, x) -> np.ndarray:
    """The regularised lower incomplete gamma P(n, x) for a whole n ≥ 1 and x ≥ 0."""
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"gammainc takes a whole n >= 1; got {n!r}")
    arr = np.asarray(x, dtype=np.float64)
    flat = np.ascontiguousarray(arr.reshape(-1))
    out = np.empty(flat.size)
    _gammainc(n, flat, out)
    return out.reshape(arr.shape)


def power(a, b) -> np.ndarray:
    """a^b for a ≥ 0 (:func:`quad_env.physics.ieee.pow`)."""
    return _apply_binary(1, a, b)
