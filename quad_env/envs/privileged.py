"""The privileged observation's entries: what the episode drew and the true state.

A teacher (issue 34) reads them; no contender of the slot's comparisons does. They follow the
``base`` entries (quad_env.envs.observation, ``privileged`` mode) and are filled after each
step and reset from the closed loop's own arrays: the true tracking error, the wind and gust
force and the air velocity over the coming control period, the payload's mass and inertia
scales now, and the plant's thrust and torque coefficient scales.
"""

from __future__ import annotations

import numpy as np

from quad_env.envs.observation import OB
from quad_env.envs.termination import END
from quad_env.jit import kernel
from quad_env.physics.disturbance import air_velocity_row, external_force_times, payload_scales
from quad_env.physics.params import P


@kernel
def fill_privileged(rows, obs, error, code, dist, turb_coef, turb, plant, step, dt) -> None:
    """Write the privileged entries of ``rows`` of ``obs (n, 57)``.

    ``error (n, 8)`` the true tracking error; ``code (n,)`` the rows' termination codes (a
    non-finite state's row stays zero, as its observation); ``dist``, ``turb_coef``, ``turb``,
    ``plant`` and ``step`` (physics steps so far) the closed loop's arrays; ``dt`` the physics
    step [s].
    """
    t1 = np.empty(1)
    f = np.empty((3, 1))
    w = np.empty(3)
    for k in range(rows.shape[0]):
        r = rows[k]
        if code[r] == END.NONFINITE:
            continue
        t = step[r] * dt
        for j in range(8):
            obs[r, OB.TRUE_ERROR + j] = error[r, j]
        t1[0] = t
        external_force_times(dist[r], t1, f, 1)
        air_velocity_row(dist[r], turb_coef[r], turb[r], t, w)
        for j in range(3):
            obs[r, OB.TRUE_FORCE + j] = f[j, 0]
            obs[r, OB.TRUE_AIR + j] = w[j]
        ms, js = payload_scales(dist, r, t, 1.0, 1.0)
        obs[r, OB.TRUE_SCALES] = ms
        obs[r, OB.TRUE_SCALES + 1] = js
        obs[r, OB.TRUE_SCALES + 2] = plant[r, P.THRUST_SCALE]
        obs[r, OB.TRUE_SCALES + 3] = plant[r, P.TORQUE_SCALE]
