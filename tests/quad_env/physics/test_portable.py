"""quad_env.physics.portable against the scalar IEEE-only functions (and through them mpmath,
test_ieee), and the sampling path against numpy's CPU-dispatched ufuncs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils import seeding

from quad_env.episodes.scenarios import SCENARIOS
from quad_env.physics import ieee, portable, trig

X = np.random.default_rng(0).uniform(-10.0, 10.0, 4001)
UNARY = [(portable.exp, ieee.exp, X), (portable.log, ieee.log, np.abs(X) + 1e-3),
         (portable.sin, trig.sin, X), (portable.cos, trig.cos, X), (portable.tan, ieee.tan, X),
         (portable.arccos, ieee.acos, X / 10.001), (portable.expm1, ieee.expm1, X),
         (portable.tanh, ieee.tanh, X)]


@pytest.mark.parametrize(("fn", "ref", "x"), UNARY, ids=lambda v: getattr(v, "__name__", ""))
def test_unary_functions_equal_the_scalar_ieee_ones_bit_for_bit(fn, ref, x):
    got = fn(x.reshape(-1, 1))
    assert got.shape == (x.size, 1)
    want = np.array([ref(v) for v in x])
    assert np.array_equal(got.ravel().view(np.uint64), want.view(np.uint64))


def test_binary_functions_broadcast_and_equal_the_scalar_ieee_ones():
    y = X[::-1].copy()
    want = [ieee.atan2(a, b) for a, b in zip(X, y, strict=True)]
    assert np.array_equal(portable.arctan2(X, y), want)
    base = np.abs(X) + 0.1
    assert np.array_equal(portable.power(base, 1.2), [ieee.pow(a, 1.2) for a in base])
    assert portable.power(base[:3, None], np.array([0.4, 3.0])).shape == (3, 2)


def test_gammainc_against_mpmath_and_its_bad_input():
    import mpmath

    mpmath.mp.prec = 120
    x = np.concatenate([np.logspace(-9, 2, 300), [0.0]])
    for n in (1, 2, 3):
        got = portable.gammainc(n, x)
        exact = np.array([float(mpmath.gammainc(n, 0, float(v), regularized=True)) for v in x])
        assert np.all(np.abs(got - exact) <= 4 * np.spacing(np.maximum(exact, 1e-300)))
    assert math.isnan(float(portable.gammainc(2, -1.0)))
    with pytest.raises(ValueError, match="whole n >= 1"):
        portable.gammainc(0, 1.0)


def test_out_of_domain_inputs_give_nan_or_inf_not_an_exception():
    assert math.isnan(portable.arccos(2.0)) and math.isnan(portable.log(-1.0))
    assert portable.log(0.0) == -math.inf


DISPATCHED = ("sin", "cos", "tan", "exp", "exp2", "log", "log2", "log10", "expm1", "log1p",
              "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh", "arcsinh",
              "arccosh", "arctanh", "power", "float_power", "cbrt", "hypot", "dot", "matmul",
              "inner", "einsum")
"""numpy functions whose float64 results may depend on the CPU (SIMD kernels, BLAS).
Arithmetic, sqrt, reductions along an axis (``linalg.norm(..., axis=k)``) and interp are
exact or in a fixed order on every CPU, and stay allowed; a 1-D ``linalg.norm`` calls BLAS's
dot through a method this trap cannot see, and is not used on the path."""


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_drawing_an_episode_calls_no_cpu_dispatched_numpy_function(name, monkeypatch):
    """An independent check of the property the regression tier tests on one machine: no
    function on the path from a seed to an episode may round differently on another CPU."""
    from quad_env.episodes import authority

    authority.trim_table()  # measured once per process: its own path is checked below
    # Compiled first (numba's typing reads the ufuncs the trap replaces); a compiled kernel
    # calls no Python-level numpy function, so this hides none of the path's calls.
    SCENARIOS[name].sample(seeding.np_random(7)[0], 1)
    calls = []
    for fn in DISPATCHED:
        def trap(*args, _fn=fn, **kwargs):
            calls.append(_fn)
            raise AssertionError(f"numpy.{_fn} called while drawing an episode")
        monkeypatch.setattr(np, fn, trap)
    SCENARIOS[name].sample(seeding.np_random(1_000_000)[0], 1)
    assert calls == []


def test_the_trim_table_calls_no_cpu_dispatched_numpy_function(monkeypatch):
    from quad_env.episodes import authority

    for fn in DISPATCHED:
        monkeypatch.setattr(np, fn, lambda *a, _fn=fn, **k: (_ for _ in ()).throw(
            AssertionError(f"numpy.{_fn} called")))
    authority.trim_table.__wrapped__()
