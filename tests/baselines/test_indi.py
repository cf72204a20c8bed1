"""INDI's outer loop (Smeur et al. 2016; Tal & Karaman 2021) is dob-imu: the thrust increment
f_cmd = f_filt + m (a_cmd − a_filt), with the accelerometer's acceleration and the applied
thrust through the same low-pass filter, cancels the filtered residual
m a_filt − (f_filt − m g e_z); written out here on its own, it gives dob-imu's estimate, and
so its actions, on a sensed flight. The one difference is where a filter starts: INDI's
residual carries m g e_z unfiltered, dob-imu filters it from zero with the rest, so their z
estimates differ by m g (1 − α_z)^k, gone (below 1e-16 N) after the first 100 steps;
started at hover, INDI's filters would not differ at all."""

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation

import quad_env  # noqa: F401  (registers QuadFIBS-v0)
from baselines.dob import default_observer
from quad_env.envs.observation import OBS_INDEX


def test_indi_outer_loop_is_dob_imu_on_a_sensed_flight():
    dob = default_observer(source="accelerometer")
    m, g = dob.model.mass, dob.model.gravity
    alpha = dob.filter_weight(dob.gains.tau_xy), dob.filter_weight(dob.gains.tau_z)
    env = gym.make("QuadFIBS-v0", scenario="sense-onboard", observation="imu")
    obs, _ = env.reset(seed=1_000_003)
    acc_filt, force_filt = np.zeros(3), np.zeros(3)
    worst_xy, worst_z, steps = 0.0, 0.0, 0
    for k in range(400):
        o = np.asarray(obs, dtype=np.float64)
        action = dob(o[None])[0]
        if k > 0:  # the first observation only starts the observer's history
            rot = Rotation.from_euler("ZYX", [o[OBS_INDEX["psi"]], o[OBS_INDEX["theta"]],
                                             o[OBS_INDEX["phi"]]]).as_matrix()
            accel = o[[OBS_INDEX[f"accel_{a}"] for a in "xyz"]]
            thrust = o[OBS_INDEX["ibs_thrust_minus_weight"]] + m * g
            a_world = rot @ accel - np.array([0.0, 0.0, g])  # a = R a_spec + g_vec
            f_world = thrust * rot[:, 2]                     # U1 R e_z
            w = np.array([alpha[0], alpha[0], alpha[1]])
            acc_filt += w * (a_world - acc_filt)             # the same filter on both
            force_filt += w * (f_world - force_filt)
            residual = m * acc_filt - (force_filt - np.array([0.0, 0.0, m * g]))
            gap = np.abs(residual - dob.estimate[0, :3])
            worst_xy = max(worst_xy, float(gap[:2].max()))
            if k > 100:
                worst_z = max(worst_z, float(gap[2]))
            steps += 1
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    env.close()
    assert steps > 300
    assert worst_xy < 1e-9 and worst_z < 1e-9, (worst_xy, worst_z)  # N: round-off only
