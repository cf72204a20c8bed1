"""The privileged observation's entries: what the episode drew and the true state.

A teacher (issue 34) reads them; no contender of the slot's comparisons does. They follow the
``base`` entries (quad_env.envs.observation, ``privileged`` mode) and are filled after each
step and reset from the closed loop's own arrays: the true tracking error, the wind and gust
force and the air velocity over the coming control period, the payload's mass and inertia
scales now, and the plant's thrust and torque coefficient scales. The ``oracle`` mode adds the
true disturbance itself, what a compensation would cancel (:func:`fill_true_disturbance`).
"""

from __future__ import annotations

import numpy as np

from quad_env.envs.observation import OB
from quad_env.envs.termination import END
from quad_env.jit import kernel
from quad_env.physics.disturbance import air_velocity_row, external_force_times, payload_scales
from quad_env.physics.dynamics import S, derivative_row, rotation_entries
from quad_env.physics.mixer import rotor_map
from quad_env.physics.params import N, P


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


@kernel
def fill_true_disturbance(rows, obs, state, code, plant, nominal, u_applied, step) -> None:
    """Write the true disturbance of ``rows`` into ``obs (n, 61)`` (the ``oracle`` entries).

    After :func:`fill_privileged` of the same rows, whose entries it reads.

    The force and yaw moment the plant applies now beyond the IBS's nominal model, in the
    slot's frame: d = m (a + g e_z) − U₁ R e_z [N, world] and d_ψ = I_zz (ψ̈ − a₅ θ̇ φ̇) − U₄
    [N·m], where a and ψ̈ are the true plant's accelerations at the current state (its
    derivative, with the wind, the air, the payload and the coefficient errors), and m, I_zz,
    a₅ = (I_xx − I_yy)/I_zz the nominal model's and U = (U₁ … U₄) the IBS's last applied
    command (after the rotors' clipping: a rotor at its limit is the IBS's saturation, not a
    disturbance — as the observer differences the applied force), or at an episode's start,
    before any command, the rotors' speeds through the nominal rotor map. A compensation of
    −(d, d_ψ) makes the nominal model exact at this instant. The wind and gust force, the air
    velocity and the payload's scales are the privileged entries :func:`fill_privileged`
    wrote for these rows just before; ``state``, ``plant``, ``nominal``, ``u_applied (n, 4)``
    and ``step`` are the loop's arrays.
    """
    dx = np.empty(state.shape[1])
    omega = np.empty(4)
    m, g, izz = nominal[N.MASS], nominal[N.G], nominal[N.IZZ]
    a5 = (nominal[N.IXX] - nominal[N.IYY]) / izz
    for k in range(rows.shape[0]):
        r = rows[k]
        if code[r] == END.NONFINITE:
            continue
        for i in range(4):
            omega[i] = state[r, S.OMEGA + i]
        derivative_row(state[r], omega, plant[r], obs[r, OB.TRUE_FORCE:OB.TRUE_FORCE + 3],
                       obs[r, OB.TRUE_AIR:OB.TRUE_AIR + 3], obs[r, OB.TRUE_SCALES],
                       obs[r, OB.TRUE_SCALES + 1], dx)
        u1, u4 = u_applied[r, 0], u_applied[r, 3]
        if step[r] == 0:
            u1, _, _, u4 = rotor_map(omega[0] ** 2, omega[1] ** 2, omega[2] ** 2,
                                     omega[3] ** 2, nominal[N.B], nominal[N.ARM], nominal[N.D])
        _, _, r02, _, _, r12, _, _, r22 = rotation_entries(state[r, S.PHI], state[r, S.THETA],
                                                           state[r, S.PSI])
        obs[r, OB.TRUE_DISTURBANCE] = m * dx[S.DX] - u1 * r02
        obs[r, OB.TRUE_DISTURBANCE + 1] = m * dx[S.DY] - u1 * r12
        obs[r, OB.TRUE_DISTURBANCE + 2] = m * (dx[S.DZ] + g) - u1 * r22
        obs[r, OB.TRUE_DISTURBANCE + 3] = izz * (dx[S.DPSI] - a5 * state[r, S.DTHETA]
                                                 * state[r, S.DPHI]) - u4
