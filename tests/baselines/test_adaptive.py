"""The adaptive compensator: its filter against a first-order filter and scipy's rotation,
convergence on a constant force, agreement with the observer in the simulator, bad input."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from gymnasium.utils import seeding
from scipy.spatial.transform import Rotation

from baselines.adaptive import CONSTANT, FEATURES, AdaptiveCompensator, Basis, adaptive_observer
from baselines.dob import DEFAULT_DOB_GAINS, default_observer
from quad_env.envs.observation import OBS_IMU, OBS_INDEX
from quad_env.envs.task import TrackingTask
from quad_env.episodes.scenarios import Scenario
from quad_env.physics.disturbance import external_force

RNG = np.random.default_rng(3)


def imu_rows(n, steps, force=None):
    """Random ``imu`` observations (T, n, 31); with ``force`` (3,) [N], level flight whose
    accelerometer reads the thrust plus that constant force."""
    comp = adaptive_observer()
    m, g = comp.model.mass, comp.model.gravity
    obs = RNG.normal(0.0, 0.3, (steps, n, OBS_IMU))
    obs[..., OBS_INDEX["ibs_thrust_minus_weight"]] = RNG.normal(0.0, 1.0, (steps, n))
    obs[..., OBS_INDEX["prev_action_z"]] = 0.0
    if force is not None:
        for name in ("phi", "theta", "psi"):
            obs[..., OBS_INDEX[name]] = 0.0
        thrust = obs[..., OBS_INDEX["ibs_thrust_minus_weight"]] + m * g
        accel = np.broadcast_to(np.asarray(force) / m, (steps, n, 3)).copy()
        accel[..., 2] += thrust / m
        obs[..., OBS_INDEX["accel_x"]:OBS_INDEX["accel_x"] + 3] = accel
    return obs


@pytest.mark.parametrize("make", [adaptive_observer,
                                  lambda: default_observer(source="accelerometer")],
                         ids=["constant-basis", "observer-kernel"])
def test_the_constant_basis_is_the_observers_first_order_filter_of_the_rotated_accelerometer(
        make):
    """Both the adaptive filter on φ ≡ 1 and the observer's compiled kernel with the
    accelerometer source (``dob-imu``, the env's base of that name) are this filter."""
    n, steps = 5, 60
    obs = imu_rows(n, steps)
    comp = make()
    m, g = comp.model.mass, comp.model.gravity
    alpha = np.array([-math.expm1(-comp.model.control_period / tau)
                      for tau in DEFAULT_DOB_GAINS.time_constants[:3]])
    expected = np.zeros((n, 3))
    for k in range(steps):
        comp(obs[k])
        o = obs[k]
        rot = Rotation.from_euler("ZYX", o[:, [OBS_INDEX["psi"], OBS_INDEX["theta"],
                                               OBS_INDEX["phi"]]]).as_matrix()
        body = m * o[:, OBS_INDEX["accel_x"]:OBS_INDEX["accel_x"] + 3]
        body[:, 2] -= o[:, OBS_INDEX["ibs_thrust_minus_weight"]] + m * g
        y = np.einsum("nij,nj->ni", rot, body)
        if k > 0:  # the first observation of an episode only starts it
            expected += alpha * (y - expected)
            np.testing.assert_allclose(comp.estimate[:, :3], expected, rtol=1e-9, atol=1e-12)


def random_basis(size=4, seed=0):
    rng = np.random.default_rng(seed)
    w1, b1 = rng.normal(0, 1, (len(FEATURES), 8)), rng.normal(0, 0.3, 8)
    w2, b2 = rng.normal(0, 0.5, (8, size - 1)), rng.normal(0, 0.3, size - 1)
    return Basis(layers=((w1, b1), (w2, b2)), prior=np.zeros((size, 3)))


@pytest.mark.parametrize("basis, rate", [(CONSTANT, 1.0), (random_basis(), 1.0),
                                         (random_basis(), 0.0)])
def test_adaptation_converges_on_a_constant_force(basis, rate):
    force = np.array([0.8, -0.5, 1.2])
    steps = 1500
    obs = imu_rows(3, steps, force)
    comp = adaptive_observer(basis=basis, shape_rate=rate)
    for k in range(steps):
        action = comp(obs[k])
    # Within 2 % (the learned functions' coefficients random-walk: not exactly zero).
    np.testing.assert_allclose(comp.estimate, np.broadcast_to(force, (3, 3)), rtol=0.02)
    expected = np.broadcast_to(-force / comp.action_scale[:3], (3, 3))
    np.testing.assert_allclose(action[:, :3], expected, rtol=0.02)


def test_in_the_simulator_the_constant_basis_flies_as_the_observer_kernel_on_the_accelerometer():
    """The two implementations of ``dob-imu`` take the same float32 actions on one flight."""
    task = TrackingTask(4, "sense-onboard", "imu", max_episode_steps=150)
    task.reset_rows(np.arange(4), task.sample_many([seeding.np_random(s)[0] for s in range(4)]))
    ada, ker = adaptive_observer(), default_observer(source="accelerometer")
    for _ in range(task.max_episode_steps):
        obs = task.obs.astype(np.float32)
        action = ada(obs)
        np.testing.assert_array_equal(ker(obs), action)
        task.step(action)
    assert np.abs(action).max() > 0.01


def test_in_the_simulator_it_estimates_the_force_the_observer_estimates():
    scen = Scenario("adaptive-test", trajectories=("hover",), authority="any", duration=4.0,
                    wind=(3.0, -2.0, -4.0), wind_on=(1.0, 1.0))
    task = TrackingTask(1, scen, "imu")
    task.reset_rows(np.arange(1), task.sample(seeding.np_random(0)[0]))
    imu, dob = adaptive_observer(), default_observer()
    for _ in range(task.max_episode_steps):
        obs = task.obs.astype(np.float32)
        action = imu(obs)
        dob(obs[:, :28])
        task.step(action)
    force = external_force(task.loop.dist, np.array([3.5]))[0, 0]
    # Two estimators of one force: the accelerometer's and the differentiated velocity's.
    assert np.abs(imu.estimate[0] - force).max() < 0.05
    assert np.abs(imu.estimate[0] - dob.estimate[0, :3]).max() < 0.05


def test_basis_save_and_load_give_the_same_functions(tmp_path):
    basis = replace(random_basis(), meta={"seed": 3})
    loaded = Basis.load(basis.save(tmp_path / "b.json"))
    x = RNG.normal(size=(7, OBS_IMU))
    np.testing.assert_array_equal(loaded(x), basis(x))
    assert loaded.meta == {"seed": 3} and basis(x)[:, -1].tolist() == [1.0] * 7


@pytest.mark.parametrize("obs, match", [(np.zeros((2, 28)), r"imu observation.*\(n, 31\)"),
                                        (np.full((2, OBS_IMU), np.nan), "NaN"),
                                        (np.array([["a"] * OBS_IMU]), "numeric")])
def test_bad_observations_are_refused_by_name(obs, match):
    with pytest.raises(ValueError, match=match):
        adaptive_observer()(obs)


def test_a_changed_batch_needs_a_reset():
    comp = adaptive_observer()
    comp(np.zeros((2, OBS_IMU)))
    with pytest.raises(ValueError, match="call reset"):
        comp(np.zeros((3, OBS_IMU)))
    comp.reset()
    assert comp(np.zeros((3, OBS_IMU))).shape == (3, 4)


@pytest.mark.parametrize("kwargs, match", [({"shape_rate": 2.0}, r"shape_rate.*\[0, 1\]"),
                                           ({"basis": "x"}, "Basis"),
                                           ({"gains": 1}, "DOBGains")])
def test_bad_settings_are_refused(kwargs, match):
    model = adaptive_observer().model
    with pytest.raises(ValueError, match=match):
        AdaptiveCompensator((1.0, 1.0, 1.0, 0.1), model, **kwargs)


def test_malformed_basis_weights_are_refused():
    with pytest.raises(ValueError, match="layer 0"):
        Basis(layers=((np.zeros((2, 4)), np.zeros(4)),), prior=np.zeros((5, 3)))
    with pytest.raises(ValueError, match="prior"):
        Basis(prior=np.zeros((2, 3)))
