"""Airspeed wind off reproduces the runs made before it existed, bit for bit.

The values were recorded with the code of commit e66e83c (before the plant saw the air's
velocity): 400 control steps (8 s) of the fuzzy compensator on one episode of each scenario,
final φ, θ, z, x, y, Ω1, v1 as exact float hex. The force wind and gusts of ``train`` and
``eval-storm`` act in these runs; the airspeed wind is zero.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils import seeding

from baselines import FuzzyCompensator
from quad_env.dynamics import PHI, THETA, X, Y, Z
from quad_env.task import TrackingTask

PINNED = {
    ("paper-wind", 0): ['-0x1.d9f96bdb17c71p-7', '0x1.5daefe73b6610p-6', '0x1.151e8eed3c3a5p+2',
                        '-0x1.5022f18328857p-1', '-0x1.81f275d74c18fp-1', '0x1.b44d2d79fcf61p+7',
                        '0x1.c108770cd33a2p+1'],
    ("train", 1_000_003): ['0x1.6973c0224e172p-3', '-0x1.a3bd1f170f8dcp-4',
                           '0x1.6fd3df0201239p+2', '0x1.fefa2e175d768p-1',
                           '-0x1.da2d46df465cfp-3', '0x1.d35370760e002p+7',
                           '0x1.fedc96e3f05d9p+1'],
    ("eval-storm", 1_000_007): ['0x1.07285675a96f0p-3', '0x1.0c1b4965faa31p-2',
                                '0x1.d9c0b9386afe7p+1', '-0x1.8bbe9f8dbf07cp-2',
                                '0x1.a1dbed6c46d49p-1', '0x1.d35adb6db1facp+7',
                                '0x1.0c2cbcc26d6b9p+2'],
}


@pytest.mark.parametrize("scenario,seed", list(PINNED))
def test_runs_without_airspeed_wind_are_unchanged_bit_for_bit(scenario, seed):
    task = TrackingTask(1, scenario)
    task.reset_rows(np.arange(1), [task.sample(seeding.np_random(seed)[0])])
    fuzzy = FuzzyCompensator(action_scale=task.action_scale)
    for _ in range(400):
        task.step(fuzzy(task.obs.astype(np.float32)))
    got = [float(v).hex() for v in task.loop.state[0, [PHI, THETA, Z, X, Y, 12, 16]]]
    assert got == PINNED[(scenario, seed)]
