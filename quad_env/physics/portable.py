"""Element-wise transcendental functions that give the same bits whatever numpy's SIMD width.

numpy dispatches its float64 ``sin``, ``cos``, ``exp``, ``log``, ``tan``, ``arctan2``,
``power``, ``tanh`` … to SIMD code chosen for the CPU it runs on (AVX-512 SVML kernels, AVX2
kernels, or the C library's scalar functions), and those differ in the last bits. Anything on
the path from a seed to an episode — the trajectory shapes, the authority check that accepts or
redraws a draw, the start state, the turbulence filters — goes through the functions here
instead: compiled loops that call the C library's scalar functions (the same ones Python's
``math`` module calls), whatever the CPU's vector width, except for ``sin`` and ``cos``, which
are the model's own (:mod:`quad_env.physics.trig`: the same bits with every C library too).
Arithmetic
(``+ − × ÷``, ``sqrt``) is IEEE-exact in numpy and needs no wrapper (a hypotenuse is written
√(a² + b²), not ``hypot``, whose results differ between C libraries).

The C library's functions are themselves built per CPU: glibc runs FMA builds of ``exp``,
``log``, ``atan2``, ``tanh`` … on CPUs with FMA and AVX2 and others elsewhere, whose last bits
differ (docs/reproducibility.md): the same bits on every x86-64 CPU with FMA and AVX2.

Every function takes array-likes (broadcast against each other) and returns a float64 array of
the broadcast shape. The test suite checks each against ``math`` (sin and cos against
:mod:`quad_env.physics.trig`) element for element, and that
no numpy transcendental ufunc is called while an episode is drawn.
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.jit import kernel
from quad_env.physics import trig


@kernel
def _unary(code, a, out):
    for i in range(a.shape[0]):
        v = a[i]
        if code == 0:
            out[i] = math.exp(v)
        elif code == 1:
            out[i] = math.log(v)
        elif code == 4:
            out[i] = math.tan(v)
        elif code == 5:
            out[i] = math.acos(v)
        elif code == 6:
            out[i] = math.expm1(v)
        else:
            out[i] = math.tanh(v)


@kernel
def _binary(code, a, b, out):
    for i in range(a.shape[0]):
        if code == 0:
            out[i] = math.atan2(a[i], b[i])
        else:
            out[i] = a[i] ** b[i]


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


def power(a, b) -> np.ndarray:
    """a^b (the C library's ``pow``)."""
    return _apply_binary(1, a, b)
