"""Regression tier: the model's outputs equal the stored reference arrays (tests/quad_env/pins.py).

The references were written with the code of this commit's parent chain: derivative, RK4 and
the deterministic ``paper-mass`` run equal the row-by-row kernel of commit 0274f28 (their
SHA-256 digests, checked once when the arrays were written); the sampled episodes and runs
were rewritten when the path from a seed to an episode was made independent of the CPU's SIMD
features (quad_env.physics.portable). A failure names the first field, row and size of the
difference;
regenerate on purpose with ``python -m tests.quad_env.pins --write CASE``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.quad_env import pins

pytestmark = pytest.mark.regression
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("case", list(pins.CASES))
def test_outputs_equal_the_references(case):
    diff = pins.check(case)
    assert diff is None, f"{case}: {diff}"


def test_every_pinned_output_is_finite_and_the_cases_cover_what_they_claim():
    rk4 = pins.load("rk4-256")
    assert np.all(np.isfinite(rk4["state"]))
    assert rk4["crashed"].any() and not rk4["crashed"].all()
    episodes = pins.load("episodes")
    from quad_env.episodes.scenarios import SCENARIOS

    assert {k.split("/")[0] for k in episodes} == {*SCENARIOS, "trim"}
    for loop in ("closed-loop-eval-heavy", "closed-loop-air-turbulent"):
        ref = pins.load(loop)
        assert np.all(np.isfinite(ref["state"]))
        assert (ref["status"] != 0).any()          # the crashing row crashed
        assert (ref["status"] == 0).any()
    assert np.abs(pins.load("closed-loop-air-turbulent")["turb"]).max() > 0


@pytest.mark.skipif(not pins.exact_platform(), reason="bit for bit is verified on x86-64 Linux")
def test_every_pin_is_bit_for_bit_with_glibcs_fma_builds_masked():
    """glibc picks its builds of exp, log, atan2, tanh … by CPU (FMA and AVX2, else others) and
    they differ in the last bits; the model calls none of them (quad_env.physics.ieee), so with
    the FMA ones masked, as on a CPU without FMA, every pin is still the same bits."""
    env = {**os.environ, "GLIBC_TUNABLES": pins.GLIBC_FMA_MASKED}
    out = subprocess.run([sys.executable, "-m", "tests.quad_env.pins", "--check", "--exact"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    assert out.returncode == 0, out.stdout + out.stderr


def cpu_features_to_disable() -> list[str]:
    """numpy's dispatched SIMD targets this CPU has (turning them all off leaves the baseline)."""
    from numpy._core import _multiarray_umath as m

    return [f for f in m.__cpu_dispatch__ if m.__cpu_features__.get(f)]


@pytest.mark.skipif(not cpu_features_to_disable(), reason="numpy dispatches no SIMD target here")
def test_a_seed_draws_the_same_episode_with_numpy_simd_turned_off():
    """The episodes and sampled runs, drawn again with numpy limited to its baseline code."""
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": " ".join(cpu_features_to_disable())}
    cases = ["episodes", "closed-loop-eval-heavy", "closed-loop-air-turbulent", "airspeed-off"]
    out = subprocess.run([sys.executable, "-m", "tests.quad_env.pins", "--check", *cases],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    assert out.returncode == 0, out.stdout + out.stderr


def test_difference_names_the_first_field_row_and_size():
    want = {"a": np.zeros((3, 2)), "b": np.arange(4)}
    assert pins.difference(want, {k: v.copy() for k, v in want.items()}) is None
    got = {"a": want["a"].copy(), "b": want["b"].copy()}
    got["a"][1, 1] = np.nextafter(0.0, 1.0)   # one ulp
    msg = pins.difference(want, got)
    assert msg.startswith("a[1, 1]") and "1 of 6 entries" in msg and "first row 1 of 3" in msg
    assert pins.difference(want, got, rtol=1e-6) is None
    got["a"][2, 0] = 1.0
    msg = pins.difference(want, got, rtol=1e-6)    # the ulp is within tolerance, 1.0 is not
    assert msg.startswith("a[2, 0]") and "1 of 6 entries" in msg
    assert "shape" in pins.difference(want, {"a": np.zeros(6), "b": want["b"]})
    assert "missing ['b']" in pins.difference(want, {"a": want["a"]})
    # -0.0 and 0.0 compare equal as numbers but not as bits
    assert pins.difference({"z": np.zeros(1)}, {"z": -np.zeros(1)}) is not None
