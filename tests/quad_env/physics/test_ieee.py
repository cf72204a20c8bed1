"""quad_env.physics.ieee against mpmath (an independent arbitrary-precision library), at its
special values, and with numba compiling for a CPU without SSE4, AVX or FMA."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import mpmath
import numpy as np
import pytest

from quad_env.physics import ieee

ROOT = Path(__file__).resolve().parents[3]
_rng = np.random.default_rng(11)


def _spread(lo: float, hi: float, n: int) -> np.ndarray:
    return _rng.uniform(lo, hi, n)


def _log_spread(lo: float, hi: float, n: int) -> np.ndarray:
    return np.exp(_rng.uniform(math.log(lo), math.log(hi), n))


SMALL = np.array([1e-300, 5e-324, 2.0**-1022, 1e-20, 2.0**-28, 2.0**-54, 1e-9, 1e-5])
ARGS = {
    "exp": np.concatenate([_spread(-745.0, 709.7, 800), _spread(-2.0, 2.0, 800), SMALL, -SMALL,
                           0.5 * math.log(2.0) * np.array([1, -1, 3, -3]), [700.0, -740.0]]),
    "log": np.concatenate([_log_spread(1e-300, 1e300, 800), _spread(0.5, 2.0, 800), SMALL,
                           1.0 + np.array([2.0**-52, 2.0**-21, 1e-7]), [1.0 - 2.0**-53]]),
    "expm1": np.concatenate([_spread(-40.0, 700.0, 600), _spread(-2.0, 2.0, 800),
                             _spread(-1e-3, 1e-3, 200), SMALL, -SMALL, [-50.0, 60.0]]),
    "tanh": np.concatenate([_spread(-25.0, 25.0, 800), _spread(-1.2, 1.2, 800), SMALL, -SMALL]),
    "atan": np.concatenate([_log_spread(1e-10, 1e25, 800), -_log_spread(1e-10, 1e25, 400),
                            _spread(-3.0, 3.0, 800), [0.4375, 11 / 16, 19 / 16, 2.4375, 1e30]]),
    "asin": np.concatenate([_spread(-1.0, 1.0, 1200), 1.0 - _log_spread(1e-16, 0.5, 400),
                            SMALL, [0.5, -0.5, 0.975, 1.0, -1.0]]),
    "acos": np.concatenate([_spread(-1.0, 1.0, 1200), 1.0 - _log_spread(1e-16, 0.5, 200),
                            -1.0 + _log_spread(1e-16, 0.5, 200), SMALL,
                            [0.5, -0.5, 1.0, -1.0, 0.0]]),
    "tan": np.concatenate([_spread(-1.5, 1.5, 1200), _spread(-50.0, 50.0, 400), SMALL]),
}
EXACT = {"exp": mpmath.exp, "log": mpmath.log, "expm1": mpmath.expm1, "tanh": mpmath.tanh,
         "atan": mpmath.atan, "asin": mpmath.asin, "acos": mpmath.acos, "tan": mpmath.tan}


def _ulp_error(got: float, exact) -> float:
    """|got − exact| in units of the last place of the correctly rounded exact value."""
    near = float(exact)
    ulp = math.ulp(near) if near != 0.0 else 5e-324
    return float(abs(mpmath.mpf(got) - exact) / ulp)


def _max_error(fn, exact, args) -> float:
    mpmath.mp.prec = 160
    return max(_ulp_error(fn(float(x)), exact(mpmath.mpf(float(x)))) for x in args)


@pytest.mark.parametrize("name", sorted(EXACT))
def test_within_its_stated_ulp_of_the_correctly_rounded_value(name):
    err = _max_error(getattr(ieee, name), EXACT[name], ARGS[name])
    assert err < ieee.ULP_BOUND[name], f"{name}: {err:.3f} ulp"


def test_atan2_in_every_quadrant_and_at_the_extremes():
    ys = np.concatenate([_spread(-10.0, 10.0, 600), _log_spread(1e-30, 1e30, 200)])
    xs = np.concatenate([_spread(-10.0, 10.0, 600), -_log_spread(1e-30, 1e30, 200)])
    mpmath.mp.prec = 160
    err = max(_ulp_error(ieee.atan2(float(y), float(x)),
                         mpmath.atan2(mpmath.mpf(float(y)), mpmath.mpf(float(x))))
              for y, x in zip(ys, xs, strict=True))
    assert err < ieee.ULP_BOUND["atan2"]
    inf = math.inf
    for y, x in [(0.0, 1.0), (-0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0),
                 (inf, inf), (-inf, inf), (inf, -inf), (-inf, -inf), (1.0, inf), (-1.0, -inf),
                 (inf, 1.0), (1e300, 1e-300), (1e-300, -1e300), (3.0, 1.0)]:
        got = ieee.atan2(y, x)
        assert got == math.atan2(y, x) or abs(got - math.atan2(y, x)) <= 2 * math.ulp(got)
        assert math.copysign(1.0, got) == math.copysign(1.0, math.atan2(y, x))
    assert math.isnan(ieee.atan2(math.nan, 1.0)) and math.isnan(ieee.atan2(1.0, math.nan))


def test_pow_for_the_exponents_the_model_takes():
    bases = np.concatenate([_spread(0.17, 1.0, 600), _log_spread(0.05, 20.0, 400)])
    mpmath.mp.prec = 160
    for b in (0.4, 1.2, -0.4, 0.5, 1.5, -2.5):
        for a in bases:
            err = _ulp_error(ieee.pow(float(a), b), mpmath.power(mpmath.mpf(float(a)), b))
            assert err < ieee.pow_ulp_bound(a, b), (a, b, err)
    for a in bases[:50]:  # whole exponents multiply: the rounding of each product
        assert ieee.pow(a, 2.0) == a * a and ieee.pow(a, 3.0) == a * a * a
    assert ieee.pow(2.0, 0.0) == 1.0 and ieee.pow(0.0, 0.5) == 0.0
    assert ieee.pow(0.0, -1.5) == math.inf and math.isnan(ieee.pow(-2.0, 0.5))


def test_special_values():
    inf, nan = math.inf, math.nan
    assert ieee.exp(0.0) == 1.0 and ieee.exp(-inf) == 0.0 and ieee.exp(inf) == inf
    assert ieee.exp(710.0) == inf and ieee.exp(-746.0) == 0.0 and math.isnan(ieee.exp(nan))
    assert ieee.log(1.0) == 0.0 and ieee.log(0.0) == -inf and ieee.log(-0.0) == -inf
    assert math.isnan(ieee.log(-1.0)) and ieee.log(inf) == inf and math.isnan(ieee.log(nan))
    assert ieee.expm1(0.0) == 0.0 and math.copysign(1, ieee.expm1(-0.0)) == -1
    assert ieee.expm1(-inf) == -1.0 and ieee.expm1(-60.0) == -1.0 and ieee.expm1(inf) == inf
    assert ieee.tanh(inf) == 1.0 and ieee.tanh(-inf) == -1.0 and ieee.tanh(30.0) == 1.0
    assert math.isnan(ieee.tanh(nan)) and ieee.tanh(-0.0) == 0.0
    assert ieee.atan(inf) == math.pi / 2 and ieee.atan(-inf) == -math.pi / 2
    assert ieee.asin(1.0) == math.pi / 2 and ieee.asin(-1.0) == -math.pi / 2
    assert math.isnan(ieee.asin(1.0 + 2.0**-52)) and math.isnan(ieee.acos(-1.5))
    assert ieee.acos(1.0) == 0.0 and ieee.acos(-1.0) == math.pi
    for fn in (ieee.exp, ieee.log, ieee.expm1, ieee.tanh, ieee.atan, ieee.asin, ieee.acos):
        assert math.isnan(fn(nan))


def test_odd_functions_are_odd():
    x = _spread(-3.0, 3.0, 300)
    for fn in (ieee.tanh, ieee.atan, ieee.tan):
        assert all(fn(-v) == -fn(v) for v in x)
    x = _spread(-1.0, 1.0, 300)
    assert all(ieee.asin(-v) == -ieee.asin(v) for v in x)


def test_the_same_bits_with_generic_x86_64_code(tmp_path):
    """numba compiling for a CPU without SSE4, AVX or FMA gives the bits it gives here."""
    args = np.concatenate(list(ARGS.values()))
    path = str(tmp_path / "args.npy")
    np.save(path, args)
    names = ["exp", "log", "expm1", "tanh", "atan", "asin", "acos", "tan"]
    code = ("import sys, numpy as np; from quad_env.physics import ieee; "
            "x = np.load(sys.argv[1]); "
            f"out = [[getattr(ieee, f)(float(v)) for v in x] for f in {names!r}]; "
            "out.append([ieee.atan2(float(a), float(b)) for a, b in zip(x, x[::-1])]); "
            "out.append([ieee.pow(abs(float(a)) + 0.1, 0.4) for a in x]); "
            "sys.stdout.write(np.array(out).tobytes().hex())")
    here = subprocess.run([sys.executable, "-c", code, path], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout
    env = {**os.environ, "NUMBA_CPU_NAME": "generic"}
    generic = subprocess.run([sys.executable, "-c", code, path], cwd=ROOT, env=env,
                             capture_output=True, text=True, check=True).stdout
    assert here == generic and len(here) > 1000
