"""Counter-based Gaussian noise: a pure function of (episode key, step, component).

A SplitMix64 hash of the counter through Box–Muller. Every episode's noise (Dryden
turbulence, sensor noise) is a function of its key alone: seeds reproduce and a batch equals
a loop of single envs bit for bit, with no generator to carry per row. The counter is
``step · 16 + component``: a user of the noise owns its components (0–15) of each step.

Box–Muller's logarithm and trigonometry are the model's own IEEE-only functions
(:func:`quad_env.physics.ieee.log_unit`, :func:`quad_env.physics.trig.sincos`): the same
numbers on every CPU, and a loop over lanes of them (:func:`gaussian_pairs_block`) has no call
and no branch left, so it compiles to SIMD code.
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.jit import inline, kernel
from quad_env.physics import ieee, trig

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_53 = 2.0**-53
KEY_LIMIT = 2**52
"""Keys are drawn below this, so that a float64 slot holds them exactly."""


@inline
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@inline
def _uniforms(key: int, step: int, component: int) -> tuple[float, float]:
    c = np.uint64(step) * np.uint64(16) + np.uint64(component)
    h1 = _mix(np.uint64(key) ^ _mix(c * _GOLDEN + _GOLDEN))
    h2 = _mix(h1 + _GOLDEN)
    return (float(h1 >> _S11) + 0.5) * _TWO_53, float(h2 >> _S11) * _TWO_53


@kernel
def gaussian(key: int, step: int, component: int) -> float:
    """Standard normal number for (key, step, component), a pure function of the three."""
    u1, u2 = _uniforms(key, step, component)
    return math.sqrt(-2.0 * ieee.log_unit(u1)) * trig.cos(2.0 * math.pi * u2)


@kernel
def gaussian_pair(key: int, step: int, component: int) -> tuple[float, float]:
    """Two independent standard normal numbers for (key, step, component).

    The cosine one is :func:`gaussian`'s (same counter); the sine one comes with it free.
    """
    u1, u2 = _uniforms(key, step, component)
    r = math.sqrt(-2.0 * ieee.log_unit(u1))
    s, c = trig.sincos(2.0 * math.pi * u2)
    return r * c, r * s


@inline
def gaussian_pairs_block(keys, steps, component, first, second, n):
    """:func:`gaussian_pair` ``(keys[v], steps[v], component)`` into ``first[v], second[v]``.

    For the lanes ``v < n`` at once (int64 ``keys``, ``steps``): one loop with no call and no
    branch in it, which the compiler vectorises. The same bits as the scalar pair.
    """
    # Written out, not a call of gaussian_pair per lane: the call costs the sensed kernel about
    # 50 ns a vehicle-step more (profile_kernel, alternating runs, 2026-12-25).
    for v in range(n):
        u1, u2 = _uniforms(keys[v], steps[v], component)
        r = math.sqrt(-2.0 * ieee.log_unit(u1))
        s, c = trig.sincos(2.0 * math.pi * u2)
        first[v] = r * c
        second[v] = r * s
