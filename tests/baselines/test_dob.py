"""The disturbance observer: estimates against the plant's own disturbances, and its contract.

References from outside the observer: the env's wind force (``quad_env.control.simulator
.external_force``), the payload's added weight Δm·g, the bare IBS's trajectory, the filter's
noise gain computed by ``scipy.signal.lfilter``, a time constant fitted to the recorded
estimate.
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace

import numpy as np
import pytest
from gymnasium.utils import seeding
from scipy import signal

from baselines.dob import (
    DEFAULT_DOB_GAINS,
    DisturbanceObserver,
    DOBGains,
    NominalModel,
    default_observer,
)
from experiments.compensators import make_compensator
from quad_env.envs.task import OBS_EXTENDED, TrackingTask
from quad_env.episodes.scenarios import Scenario
from quad_env.physics.disturbance import D, external_force
from quad_env.physics.dynamics import S
from quad_env.physics.params import DEFAULT_PARAMS, PlantModel
from quad_env.runs.rollout import rollout

SEED = 2_000_000  # validation seeds, never the test stream
DT = 0.02


def hover(**kw) -> Scenario:
    """A short hover with the given disturbance (kept whatever the IBS's authority)."""
    return Scenario("dob-test", trajectories=("hover",), authority="any",
                    **{"duration": 4.0, **kw})


def fly(scenario, comp, n=1, seed=SEED, params=DEFAULT_PARAMS, yaw_start=0.0):
    """Fly ``n`` episodes; the estimate (T, n, 4) after each observation, actions, the task.

    ``yaw_start`` [rad] starts the vehicle that far from the reference's yaw.
    """
    task = TrackingTask(n, scenario, "extended", params=params)
    specs = [task.sample(seeding.np_random(seed + i)[0]) for i in range(n)]
    for spec in specs:
        spec.state0[:, S.PSI] += yaw_start
    task.reset_rows(np.arange(n), specs)
    comp.reset()
    estimates, actions, saturation, observations = [], [], [], []
    for _ in range(task.max_episode_steps):
        obs = task.obs.astype(np.float32)
        action = comp(obs)
        observations.append(obs)
        estimates.append(comp.estimate)
        actions.append(action)
        task.step(action)
        saturation.append(task.loop.saturation.copy())
    # Observation k is taken at t = k Δt, after k control periods.
    t = np.arange(len(estimates)) * task.dt
    task.observations = np.array(observations)
    return t, np.array(estimates), np.array(actions), np.array(saturation), task


def test_without_disturbance_the_action_stays_at_zero_and_the_flight_is_bare_ibs():
    scen = hover(duration=6.0)
    seeds = [SEED, SEED + 1]
    bare = rollout(make_compensator("zero"), scen, seeds, record=True, observation="extended")
    dob = rollout(default_observer(), scen, seeds, record=True)
    # Tolerance: the plant's aerodynamics against the nominal model at hover, < 0.02 N.
    assert np.abs(dob.compensation).max() < 0.02
    assert np.abs(dob.position - bare.position).max() < 1e-3
    assert not dob.failed.any()


def fitted_time_constant(t, y, onset):
    """τ of y ≈ y0 + Δ(1 − e^{−(t − t0)/τ}) by a line through log(1 − share) on 10–90 %."""
    y0 = y[t <= onset][-1]
    final = y[-10:].mean()
    share = (y - y0) / (final - y0)
    use = (t > onset) & (share > 0.1) & (share < 0.9)
    slope, _ = np.polyfit(t[use], np.log(1.0 - share[use]), 1)
    return -1.0 / slope


# The IBS's design model as the plant: no aerodynamics beyond bΩ², no rotor counter-torque
# (so the yaw channel, which counts the full plant's rotor momentum, is left off on it).
DESIGN_PLANT = replace(DEFAULT_PARAMS, model=PlantModel.DESIGN)
OFF = dict(gain_xy=0.0, gain_z=0.0, gain_psi=0.0)


# Time constants of 5 control periods or more: at the default τ_z = 0.05 s (2.5 periods) the
# one-period sample timing alone moves a fit of the first samples by ~10 %.
RESOLVED = DOBGains(tau_xy=0.3, tau_z=0.1)


@pytest.mark.parametrize("gains", [replace(RESOLVED, gain_psi=0.0),
                                   replace(RESOLVED, **OFF),
                                   DOBGains(tau_xy=0.1, tau_z=0.5, **OFF)],
                         ids=["cancelling", "observing", "other-bandwidths"])
def test_a_constant_force_is_estimated_with_the_designed_time_constant(gains):
    wind = (3.0, -2.0, -4.0)
    scen = hover(wind=wind, wind_on=(1.0, 1.0))
    t, est, _, _, task = fly(scen, default_observer(gains=gains), params=DESIGN_PLANT)
    force = external_force(task.loop.dist, np.array([0.5, 3.5]))[0]
    assert np.allclose(force[0], 0.0) and np.allclose(force[1], wind)
    assert np.abs(est[-1, 0, :3] - force[1]).max() < 0.03
    # τ_xy on x and y, τ_z on z. The first sample with the wind comes one period after it
    # starts (t = 1.02 s). Cancelling, each step of ΔFz lands on U1 at the start of a period
    # and the trapezoid of the end-of-period samples counts half of it: z settles ≈ 6 %
    # slower (docs/model.md).
    rel = 0.1 if gains.gain_z > 0 else 0.05
    for axis, tau in ((0, gains.tau_xy), (1, gains.tau_xy), (2, gains.tau_z)):
        assert fitted_time_constant(t, est[:, 0, axis], 1.02) == pytest.approx(tau, rel=rel)


def test_on_the_full_plant_the_estimate_converges_to_the_wind_force():
    wind = (3.0, -2.0, -4.0)
    t, est, _, _, task = fly(hover(wind=wind, wind_on=(1.0, 1.0)), default_observer())
    force = external_force(task.loop.dist, np.array([3.5]))[0, 0]
    # Within the full plant's aerodynamic mismatch to the nominal model at hover.
    assert np.abs(est[-1, 0, :3] - force).max() < 0.05
    assert abs(est[-1, 0, 3]) < 1e-3


def test_a_payload_step_is_estimated_as_its_added_weight():
    scen = hover(mass_scale=(1.3, 1.3), inertia_scale=(1.0, 1.0), mass_time=(1.0, 1.0))
    t, est, _, _, task = fly(scen, default_observer())
    added = (task.loop.dist[0, D.MASS_SCALE] - 1.0) * DEFAULT_PARAMS.vehicle.mass * 9.81
    assert added == pytest.approx(2.943)
    # In hover p̈ ≈ 0, so d = −Δm (p̈ + g e_z) is the added weight, pointing down.
    assert est[-1, 0, 2] == pytest.approx(-added, rel=0.02)
    assert np.abs(est[-1, 0, :2]).max() < 0.05
    assert np.abs(est[t < 1.0, 0, 2]).max() < 0.05


def analytic_noise_gain(tau: float) -> float:
    """σ(d̂)/σ(ė) by scipy: the impulse response of m/Δt (1 − z⁻¹) · α/(1 − (1 − α) z⁻¹)."""
    alpha = 1.0 - math.exp(-DT / tau)
    impulse = np.zeros(4000)
    impulse[0] = 1.0
    h = signal.lfilter([alpha, -alpha], [1.0, -(1.0 - alpha)], impulse)
    return DEFAULT_PARAMS.vehicle.mass / DT * float(np.sqrt(np.sum(h * h)))


def test_under_sensor_noise_the_estimate_spread_matches_the_filter_noise_gain():
    noise = 0.01  # velocity estimate [m/s], white at the control rate (quad_env.physics.sensing)
    scen = hover(duration=8.0, velocity_noise=(noise, noise))
    comp = default_observer()
    t, est, _, _, _ = fly(scen, comp, n=16)
    late = est[t > 2.0]  # after the start-up transient
    spread = late.std(axis=0).mean(axis=0)  # per channel, over time, averaged over rows
    for axis, tau in ((0, comp.gains.tau_xy), (1, comp.gains.tau_xy), (2, comp.gains.tau_z)):
        expected = analytic_noise_gain(tau) * noise
        assert comp.noise_gain(tau) == pytest.approx(analytic_noise_gain(tau), rel=1e-9)
        assert spread[axis] == pytest.approx(expected, rel=0.15)
    # The yaw channel reads ψ̇ (the gyro), which this scenario does not perturb.
    assert spread[3] < 1e-3


@pytest.mark.parametrize("params", [DESIGN_PLANT, DEFAULT_PARAMS], ids=["design", "full"])
def test_at_rotor_saturation_the_estimate_stays_the_true_force_and_recovers(params):
    # 30 N down for 0.6 s: holding would need ≈ 40 N of thrust, the rotors give 34.7 N.
    scen = hover(wind=(0.0, 0.0, -30.0), wind_on=(1.0, 1.0), wind_duration=(0.6, 0.6),
                 max_error=10.0)
    gains = replace(DEFAULT_DOB_GAINS, gain_psi=0.0) if params is DESIGN_PLANT else None
    t, est, act, sat, task = fly(scen, default_observer(gains=gains), params=params)
    assert np.all(np.isfinite(est)) and np.abs(act).max() <= 1.0
    window = (t > 1.5) & (t <= 1.6)  # 5 τ_z after the wind started, a rotor at its limit
    assert sat[(t > 1.3) & (t <= 1.6)].min() == 1.0
    # No wind-up: the estimate is the force the plant meets, not a growing integral. On the
    # full plant that is the wind and the extra thrust of rotors in a 4–5 m/s descent.
    design = params is DESIGN_PLANT
    assert np.abs(est[window, 0, 2] + 30.0).max() < (0.3 if design else 4.0)
    assert np.abs(est[:, 0, :3]).max() < 31.0
    assert act[window, 0, 2].min() == 1.0  # the slot at the end of its range
    # Back after the wind: 5 τ_z later on the design plant; on the full plant once the climb
    # back (whose inflow costs thrust, a real force) has slowed.
    after = est[t > 1.6 + 5 * 0.1, 0, 2] if design else est[-1:, 0, 2]
    assert np.abs(after).max() < 0.3
    assert task.code[0] == 0


def test_a_yaw_manoeuvre_is_no_disturbance():
    # A 0.5 rad yaw step accelerates the rotors differentially: their momentum J_TP Ω_r must
    # not be read as a disturbance moment.
    comp = default_observer()
    t, est, _, _, task = fly(hover(), comp, yaw_start=-0.5)
    obs = task.observations[:, 0].astype(np.float64)
    u4 = obs[:, 19]
    assert abs(task.error[0, 3]) < 0.01 and np.abs(u4).max() > 0.015  # it turned
    assert np.abs(est[:, 0, 3]).max() < 4e-3
    # The same filter on the body's momentum alone reads the rotors' kick as a disturbance.
    izz = DEFAULT_PARAMS.vehicle.inertia_zz
    raw = izz * np.diff(obs[:, 12]) / DT - 0.5 * (u4[1:] + u4[:-1])
    alpha = comp.filter_weight(comp.gains.tau_psi)
    body_only = signal.lfilter([alpha], [1.0, -(1.0 - alpha)], raw)
    assert np.abs(body_only).max() > 5 * np.abs(est[:, 0, 3]).max()


def test_the_thrust_floor_limits_only_a_downward_force():
    comp = default_observer(gains=replace(DEFAULT_DOB_GAINS, tau_z=1e-4, thrust_floor=0.4))
    weight = 9.81
    obs = np.zeros((2, OBS_EXTENDED))
    obs[:, 16] = 6.0 - weight  # the IBS applies 6 N, straight up
    obs[:, 27] = 6.0
    comp(obs)
    # One period later ż has changed as a +5 N (row 0, an updraft) or −5 N force would make.
    obs[:, 6] = (np.array([5.0, -5.0]) + 6.0 - weight) * DT / 1.0
    action = comp(obs)
    assert comp.estimate[:, 2] == pytest.approx([5.0, -5.0], rel=1e-3)
    # Up-draught: ΔFz = −5 N would leave 1 N; the floor keeps 0.4 m g = 3.924 N.
    assert action[0, 2] * 5.0 == pytest.approx(0.4 * weight - 6.0, rel=1e-6)
    assert action[1, 2] == 1.0  # pushing up is never limited


def test_batch_rows_are_independent_of_each_other():
    seeds = [SEED + 3, SEED + 4, SEED + 5]
    batch = rollout(default_observer(), "train", seeds, max_episode_steps=150)
    for i, s in enumerate(seeds):
        alone = rollout(default_observer(), "train", [s], max_episode_steps=150)
        assert np.array_equal(batch.compensation[i], alone.compensation[0])


def test_bad_input_is_refused_with_the_valid_shapes_named():
    comp = default_observer()
    with pytest.raises(ValueError, match="extended observation.*28"):
        comp(np.zeros((2, 24)))
    with pytest.raises(ValueError, match="extended observation"):
        comp(np.zeros((2, 3, 28)))
    bad = np.zeros((2, 28))
    bad[1, 5] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite.*row 1"):
        comp(bad)
    comp(np.zeros((2, 28)))
    with pytest.raises(ValueError, match="call reset"):
        comp(np.zeros((3, 28)))
    comp.reset()
    assert comp(np.zeros(28)).shape == (4,)
    with pytest.raises(ValueError, match="needs the extended"):
        rollout(comp, "hover", [SEED], observation="full")


@pytest.mark.parametrize("field, value, valid", [
    ("tau_xy", 0.0, r"\(0, 10\]"), ("tau_z", math.nan, r"\(0, 10\]"),
    ("gain_psi", -0.1, r"\[0, 2\]"), ("thrust_floor", 1.5, r"\[0, 1\]"),
    ("estimate_bound", -0.1, r"\[0, 10\]"), ("noise_reference", math.inf, r"\[0, 1000\]"),
])
def test_gains_outside_their_range_are_refused(field, value, valid):
    with pytest.raises(ValueError, match=f"DOBGains.{field}.*valid: {valid}"):
        DOBGains(**{field: value})


def test_the_observer_needs_a_scale_and_a_model():
    with pytest.raises(ValueError, match="action scale"):
        DisturbanceObserver()
    with pytest.raises(ValueError, match="nominal model"):
        DisturbanceObserver(action_scale=(5, 5, 5, 0.1))
    model = asdict(NominalModel.of(DEFAULT_PARAMS.vehicle, DT))
    with pytest.raises(ValueError, match=r"NominalModel.mass = -1.0 is invalid; valid: \(0"):
        NominalModel(**{**model, "mass": -1.0})


def test_an_env_gives_the_observer_its_scale_and_model():
    import gymnasium as gym

    env = gym.make("QuadFIBS-v0", scenario="hover", observation="extended")
    comp = DisturbanceObserver(env)
    assert comp.model == NominalModel.of(DEFAULT_PARAMS.vehicle, 0.02)
    obs, _ = env.reset(seed=SEED)
    for _ in range(5):
        obs, *_ = env.step(comp(obs))
    assert comp.estimate.shape == (1, 4)


def test_the_observer_state_refuses_arrays_it_would_read_past():
    """The compiled kernel reads without bounds checks: a too-narrow observation for the
    accelerometer source, or a wrong output, is an error before it runs."""
    from quad_env.envs.observer import ObserverState

    model = NominalModel.of(DEFAULT_PARAMS.vehicle, DT)
    state = ObserverState(2, model, DOBGains(), np.array([5.0, 5.0, 5.0, 0.1]),
                          source="accelerometer")
    with pytest.raises(ValueError, match=r"obs must be a float64 array \(n, ≥ 31\)"):
        state.update(np.zeros((2, 28)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"out must be a float64 array \(n, 4\)"):
        state.update(np.zeros((2, 31)), np.zeros((3, 4)))
    assert state.update(np.zeros((2, 31)), np.zeros((2, 4))) == -1
    with pytest.raises(ValueError, match="observer source 'gps' is unknown"):
        ObserverState(2, model, DOBGains(), np.ones(4), source="gps")
    from quad_env.envs.observer import accelerometer_force
    with pytest.raises(ValueError, match=r"accelerometer_force needs float64 imu rows \(n, ≥ 31\)"):
        accelerometer_force(np.zeros((2, 28)), model)
    assert accelerometer_force(np.zeros((2, 31)), model).shape == (2, 3)


def test_the_noise_gain_is_the_velocity_sources_only():
    assert default_observer().noise_gain(0.2) > 0
    with pytest.raises(ValueError, match="velocity source"):
        default_observer(source="accelerometer").noise_gain(0.2)


def test_the_noise_guard_lowers_the_bandwidth_as_the_measured_noise_rises():
    """Under velocity noise the guard's estimate spreads less, the more so the lower its
    reference; without noise it is the fixed filter's (a constant force: the same estimate)."""
    noise = 0.01  # m/s on the velocity estimate: a raw sample's noise m/Δt·√2·noise
    innovation = DEFAULT_PARAMS.vehicle.mass / DT * math.sqrt(2.0) * noise  # ≈ 0.71 N RMS
    noisy = hover(duration=8.0, velocity_noise=(noise, noise))
    spread = {}
    for ref in (0.0, innovation / 2, innovation / 4):  # off; the bandwidth halved; quartered
        comp = default_observer(gains=DOBGains(noise_reference=ref))
        t, est, _, _, _ = fly(noisy, comp, n=8)
        spread[ref] = est[t > 2.0].std(axis=0).mean(axis=0)[:3].mean()
    assert spread[innovation / 4] < spread[innovation / 2] < 0.9 * spread[0.0], spread
    calm = hover(wind=(1.0, -0.5, 0.0))
    _, fixed, _, _, _ = fly(calm, default_observer())
    _, guarded, _, _, _ = fly(calm, default_observer(gains=DOBGains(noise_reference=1.0)))
    np.testing.assert_allclose(guarded[-1], fixed[-1], atol=2e-3)


def test_the_estimate_bound_guard_caps_every_force_channel():
    """A force beyond the bound is estimated at the bound (a fraction of m g), no further."""
    windy = hover(wind=(4.0, 0.0, 0.0))
    _, free, _, _, _ = fly(windy, default_observer())
    comp = default_observer(gains=DOBGains(estimate_bound=0.2))
    _, capped, _, _, _ = fly(windy, comp)
    bound = 0.2 * comp.model.weight
    assert free[-1, 0, 0] > 1.2 * bound  # the wind is beyond the bound
    assert np.abs(capped[..., :3]).max() <= bound + 1e-12
    assert capped[-1, 0, 0] == pytest.approx(bound)


def test_with_the_guards_off_the_observer_is_unchanged_bit_for_bit():
    scen = hover(duration=3.0, wind=(1.0, 0.5, -0.5), velocity_noise=(0.01, 0.01))
    _, base, actions, _, _ = fly(scen, default_observer(), n=4)
    _, off, actions_off, _, _ = fly(scen, default_observer(
        gains=DOBGains(estimate_bound=0.0, noise_reference=0.0)), n=4)
    np.testing.assert_array_equal(base, off)
    np.testing.assert_array_equal(actions, actions_off)
