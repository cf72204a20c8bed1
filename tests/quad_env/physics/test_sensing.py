"""The measurement model: latency, bias and noise as specified; the IBS flies on it.

Oracles: the loop's own true state a known number of physics steps back (latency), the drawn
bias itself, the sample deviation of many draws against the drawn σ (noise), and the bare
IBS's score through the public env (it changes when it flies on measurements).
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import quad_env  # noqa: F401  (registers QuadFIBS-v0)
from quad_env.control.simulator import ClosedLoop
from quad_env.episodes.scenarios import Scenario
from quad_env.physics.dynamics import S
from quad_env.physics.sensing import MS, SE, SENSING, latency_steps

BASE = Scenario("sense-test", duration=4.0, trajectories=("circle",), wind_magnitude=(1.0, 2.0))


def _sensed(**fields) -> Scenario:
    return dataclasses.replace(BASE, **{k: (v, v) if np.isscalar(v) else v
                                        for k, v in fields.items()})


def _fly(scenario: Scenario, n: int = 4, periods: int = 60, seed: int = 5):
    """The loop after each period: true positions and the measurements it holds."""
    spec = scenario.sample_many([seeding.np_random(seed + i)[0] for i in range(n)])
    loop = ClosedLoop(n)
    loop.reset(spec)
    truth, meas = [loop.state.copy()], [loop.meas.copy()]
    for _ in range(periods):
        loop.advance(np.zeros((n, 4)))
        truth.append(loop.state.copy())
        meas.append(loop.meas.copy())
    return loop, np.array(truth), np.array(meas), spec


def test_a_latency_of_one_control_period_reads_the_state_one_period_old():
    # 20 ms = 10 physics steps = one control period: the measurement at a period's end is the
    # true state at the end of the one before, exactly (no noise, no bias).
    loop, truth, meas, _ = _fly(_sensed(estimator_latency=0.02, imu_latency=0.02))
    assert (loop.sense[:, SE.ESTIMATOR_DELAY] == 10).all()
    for k in range(1, truth.shape[0]):
        np.testing.assert_array_equal(meas[k, :, MS.POSITION:MS.POSITION + 3],
                                      truth[k - 1][:, [S.X, S.Y, S.Z]])
        np.testing.assert_array_equal(meas[k, :, MS.ATTITUDE:MS.ATTITUDE + 3],
                                      truth[k - 1][:, [S.PHI, S.THETA, S.PSI]])


def test_a_bias_is_a_constant_offset_with_a_random_sign_per_axis():
    loop, truth, meas, spec = _fly(_sensed(position_bias=0.03, rate_bias=0.004), n=16)
    bias = spec.sense[:, SE.POSITION_BIAS:SE.POSITION_BIAS + 3]
    np.testing.assert_allclose(np.abs(bias), 0.03)
    assert (bias > 0).any() and (bias < 0).any()
    offset = meas[:, :, MS.POSITION:MS.POSITION + 3] - truth[:, :, [S.X, S.Y, S.Z]]
    np.testing.assert_allclose(offset, np.broadcast_to(bias, offset.shape), atol=1e-12)
    rate_bias = spec.sense[:, SE.RATE_BIAS:SE.RATE_BIAS + 3]
    np.testing.assert_allclose(np.abs(rate_bias), 0.004)


@pytest.mark.parametrize(("field", "slot", "state"), [
    ("position_noise", MS.POSITION, [S.X, S.Y, S.Z]),
    ("velocity_noise", MS.VELOCITY, [S.DX, S.DY, S.DZ]),
    ("attitude_noise", MS.ATTITUDE, [S.PHI, S.THETA, S.PSI]),
    ("rate_noise", MS.RATE, [S.DPHI, S.DTHETA, S.DPSI]),
])
def test_noise_has_the_drawn_deviation_and_no_memory(field, slot, state):
    sigma = 0.02
    _, truth, meas, spec = _fly(_sensed(**{field: sigma}), n=32, periods=80)
    err = meas[1:, :, slot:slot + 3] - truth[1:][:, :, state]
    assert err.std() == pytest.approx(sigma, rel=0.05)
    assert abs(err.mean()) < 0.1 * sigma
    lag1 = np.corrcoef(err[1:].ravel(), err[:-1].ravel())[0, 1]
    assert abs(lag1) < 0.05  # white from one control period to the next
    np.testing.assert_array_equal(spec.sense[:, SE.POSITION_NOISE + (slot // 3)], sigma)


def test_a_batch_measures_as_each_vehicle_alone():
    scen = _sensed(position_noise=0.01, velocity_noise=0.03, rate_noise=0.002,
                   accel_noise=0.05, estimator_latency=(0.0, 0.03), imu_latency=(0.0, 0.006),
                   attitude_bias=(0.0, 0.01))
    batch, _, meas, spec = _fly(scen, n=40, periods=30)
    for i in (0, 17, 39):
        alone = ClosedLoop(1)
        alone.reset(spec.take([i]))
        for _ in range(30):
            alone.advance(np.zeros((1, 4)))
        np.testing.assert_array_equal(alone.meas[0], batch.meas[i])
        np.testing.assert_array_equal(alone.state[0], batch.state[i])


def test_the_ibs_flies_on_measurements_through_the_public_env():
    """Bare IBS's score on the same episodes moves with the sensing, and only then."""
    from quad_env.episodes.scenarios import GOOD_SENSING, ONBOARD_SENSING

    ideal = Scenario("calm", duration=6.0, trajectories=("circle", "figure8"))
    sensed = dataclasses.replace(ideal, name="calm-sensed", **GOOD_SENSING)
    onboard = dataclasses.replace(ideal, name="calm-onboard", **ONBOARD_SENSING)
    assert SENSING.active(sensed) and not SENSING.active(ideal)

    def score(scenario) -> float:
        env = gym.make("QuadFIBS-v0", scenario=scenario)
        sq = []
        for seed in range(3):
            env.reset(seed=1_000_000 + seed)
            done = False
            while not done:
                _, _, term, trunc, info = env.step(np.zeros(4, dtype=np.float32))
                sq.append(float(np.sum(info["tracking_error"][:3] ** 2)))
                done = term or trunc
        return float(np.sqrt(np.mean(sq)))

    calm, good, poor = score(ideal), score(sensed), score(onboard)
    # Good sensors move it either way (their 10 ms latency leads the IBS's lag on a circle a
    # little, their noise and bias push it off); an onboard estimator's noise ruins it.
    assert abs(good - calm) > 0.001, (calm, good)
    assert poor > 2.0 * calm, (calm, poor)
    assert score(ideal) == calm and score(sensed) == good  # and seeds reproduce


def test_latencies_beyond_the_history_are_refused_in_one_line():
    with pytest.raises(ValueError, match=r"Scenario.estimator_latency .* valid: latencies in"):
        Scenario("bad", estimator_latency=(0.0, 0.2))
    too_late = np.zeros((1, 24))
    too_late[0, SE.IMU_DELAY] = 0.5
    with pytest.raises(ValueError, match="latencies must lie in"):
        latency_steps(too_late, 0.002)


def test_a_blocks_true_samples_are_its_state_and_the_specific_force_in_the_body_frame():
    """truths_into: position … rates copied by name, the accelerometer Rᵀ(a + g e_z) (scipy)."""
    from scipy.spatial.transform import Rotation

    from quad_env.physics.dynamics import STATE_SIZE, S
    from quad_env.physics.sensing import MS, truths_into

    lanes, h, g = 5, 0.002, 9.81
    rng = np.random.default_rng(3)
    s = rng.normal(size=(STATE_SIZE, lanes)) * 0.5
    vel_before = s[[S.DX, S.DY, S.DZ]] - rng.normal(size=(3, lanes)) * h  # a ≈ N(0, 1) m/s²
    out = np.full((15, lanes), np.nan)
    truths_into(s, vel_before, h, np.full(lanes, g), out, lanes)
    names = {MS.POSITION: (S.X, S.Y, S.Z), MS.VELOCITY: (S.DX, S.DY, S.DZ),
             MS.ATTITUDE: (S.PHI, S.THETA, S.PSI), MS.RATE: (S.DPHI, S.DTHETA, S.DPSI)}
    for start, rows in names.items():
        for k, row in enumerate(rows):
            assert np.array_equal(out[start + k], s[row])
    for v in range(lanes):
        acc = (s[[S.DX, S.DY, S.DZ], v] - vel_before[:, v]) / h + [0.0, 0.0, g]
        rot = Rotation.from_euler("ZYX", [s[S.PSI, v], s[S.THETA, v], s[S.PHI, v]])
        np.testing.assert_allclose(out[MS.ACCEL:MS.ACCEL + 3, v], rot.inv().apply(acc),
                                   rtol=1e-12, atol=1e-12)
