"""The block kernel computes what the row-by-row kernel did, bit for bit.

SHA-256 digests of the raw bytes of each case's outputs, recorded with the code of commit
0274f28 (the plant, RK4 and closed loop one vehicle at a time, before ``derivative_block``):
full-plant and design-model vehicles, idle rotors, τ = 0 motors, no ground effect, floor
contact and crashes, force and airspeed wind, payload changes inside the run, turbulence, at
batch sizes 1, 5 and 256 (the vectorised part of a block and its scalar tail) and on the serial
and parallel closed-loop kernels. Every output here is finite (NaN sign bits are not pinned).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from quad_env import dynamics
from quad_env.params import DEFAULT_PARAMS, DESIGN_PARAMS, P_GROUND, P_TAU1, pack_plant
from quad_env.scenarios import get_scenario
from quad_env.simulator import ClosedLoop

PINNED = {
    "derivative": "12995b6f0132b4fb6d9a841fdbc431a450f855227416b1a4e6c82fbd5cfc8d4c",
    "rk4-1": "de95c5a3f74f54d48d40a2f9eab6f10f6ee752e05bc77cffe3febea4888727c4",
    "rk4-5": "4ceb8fee840a7b2c7adea9e1be76c87f8195be64b4686b37d27c3f8bae38054a",
    "rk4-256": "460d1f4f12d230a751e9158cdcbf7b96067a7e0d3761c85d466cf44ea167cd41",
    "eval-heavy-40": "325239d756320b7fd0d6332da6f2f2a3ef53f123d8d83e6531ca9909fe011e02",
    "air-turbulent-19": "08f03a26d943ff1da183f621adf7880a27741b3422ca47eea97c968260357672",
    "paper-mass-3": "58e7d64397ce23d40ab99575055d697ffed9ae401668579aba2ab5d8ddbbbf3a",
}


def plant_cases(n=256, seed=2026):
    rng = np.random.default_rng(seed)
    full, design = pack_plant(DEFAULT_PARAMS), pack_plant(DESIGN_PARAMS)
    x = np.zeros((n, 20))
    x[:, 0:6] = rng.normal(0.0, 0.5, (n, 6))
    x[:, 6] = rng.uniform(0.0, 3.0, n)
    x[:, 7:12] = rng.normal(0.0, 3.0, (n, 5))
    x[:, 12:16] = rng.uniform(120.0, 320.0, (n, 4))
    x[::9, 13] = 0.5                      # idle rotors
    x[:, 16:20] = rng.uniform(0.0, 6.0, (n, 4))
    x[::13, 6] = 0.001                     # near the floor
    x[::13, 7] = -4.0                      # falling: ground contact, some crash
    plant = np.tile(full, (n, 1))
    plant[::5] = design
    plant[::7, P_TAU1 + 1] = 0.0
    plant[::11, P_GROUND] = 0.0
    cmd = rng.uniform(0.0, 420.0, (n, 4))
    force = rng.normal(0.0, 1.0, (n, 3))
    air = rng.normal(0.0, 4.0, (n, 3))
    return x, cmd, plant, force, air

def digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()

def closed_loop(scenario, n, periods, seed):
    spec = get_scenario(scenario).sample(np.random.default_rng(seed), n)
    spec.state0[n // 2, 6] = 0.05
    spec.state0[n // 2, 7] = -5.0               # crashes in its first period
    comp = np.random.default_rng(seed + 1).uniform(-2.0, 2.0, (n, 4)) * [1, 1, 1, 0.01]
    loop = ClosedLoop(n)
    loop.reset(spec)
    for _ in range(periods):
        loop.advance(comp)
    return digest(loop.state, loop.integ, loop.step_count, loop.status, loop.u_applied,
                  loop.saturation, loop.turb)


def test_derivative_is_unchanged():
    x, cmd, plant, force, air = plant_cases()
    assert digest(dynamics.derivative(x, cmd, plant, force, air)) == PINNED["derivative"]


@pytest.mark.parametrize("n", [1, 5, 256])
def test_rk4_is_unchanged(n):
    x, cmd, plant, force, air = plant_cases()
    s, crashed = dynamics.rk4(x[:n], cmd[:n], plant[:n], 0.002, 7, force[:n], air[:n])
    assert np.all(np.isfinite(s))
    if n == 256:
        assert crashed.any() and not crashed.all()
    assert digest(s, crashed) == PINNED[f"rk4-{n}"]


@pytest.mark.parametrize(("scenario", "n", "periods"),
                         [("eval-heavy", 40, 300), ("air-turbulent", 19, 60),
                          ("paper-mass", 3, 1100)])
def test_closed_loop_is_unchanged(scenario, n, periods):
    assert closed_loop(scenario, n, periods, 5) == PINNED[f"{scenario}-{n}"]
