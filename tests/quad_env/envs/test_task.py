"""TrackingTask: observation, reward, clipping, termination and the fuzzy compensator's slot."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from gymnasium.utils import seeding

from baselines.fuzzy import PAPER_FUZZY_GAINS, RETUNED_FUZZY_GAINS, FuzzyCompensator, fuzzy_output
from quad_env import DEFAULT_PARAMS, SCENARIOS, RewardConfig, Scenario, TrackingTask
from quad_env.control import references
from quad_env.envs.env import QuadFIBSEnv
from quad_env.envs.task import OBS_NAMES, OBS_UNITS, OBSERVATION_MODES, TERMINATION_REASONS
from quad_env.envs.termination import TerminationConfig
from quad_env.episodes.scenarios import get_scenario
from quad_env.physics.dynamics import S

TIGHT = Scenario("test-tight", duration=2.0, trajectories=("circle", "hover"), max_error=0.05)
WEIGHT = DEFAULT_PARAMS.vehicle.mass * DEFAULT_PARAMS.vehicle.gravity


def _ideal(name: str) -> Scenario:
    """Family ``name`` with perfect sensors: its observation is of the true state."""
    from quad_env.physics.sensing import FIELDS

    return dataclasses.replace(get_scenario(name), name=f"{name}-ideal",
                               **{f: (0.0, 0.0) for f in FIELDS})


def _task(n: int, scenario="train", seed: int = 0, **kwargs) -> TrackingTask:
    task = TrackingTask(n, scenario, **kwargs)
    rngs = [seeding.np_random(seed + i)[0] for i in range(n)]
    task.reset_rows(np.arange(n), [task.sample(r) for r in rngs])
    return task


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _expected_obs(task: TrackingTask) -> np.ndarray:
    """The 24-entry observation table of the env docstring, from the state and the reference."""
    s = task.loop.state
    ref = references.evaluate(task.loop.ref, task.loop.time)  # (n, 3, 4): pos, vel, acc
    pos = np.stack([s[:, 8], s[:, 10], s[:, 6], s[:, 4]], axis=1)
    vel = np.stack([s[:, 9], s[:, 11], s[:, 7], s[:, 5]], axis=1)
    e = pos - ref[:, 0]
    e[:, 3] = _wrap(e[:, 3])
    de = vel - ref[:, 1]
    u = task.loop.u_applied
    return np.concatenate([
        e, de,
        s[:, [0, 2]],                      # φ, θ
        s[:, [1, 3, 5]],                   # φ̇, θ̇, ψ̇
        ref[:, 2, :3],                     # ẍ_d, ÿ_d, z̈_d
        (u[:, 0] - WEIGHT)[:, None],       # U1 − mg
        u[:, 1:4],                         # U2, U3, U4
        task.prev_action,                  # previous action
    ], axis=1)


def _expected_reward(err: np.ndarray, action: np.ndarray, scale=3.0, w_psi=0.1, w_a=0.01,
                     fine=0.1, w_f=0.5):
    """r = (1−w_f)exp(−‖e‖/s) + w_f exp(−‖e‖/s_f) − w_ψ|e_ψ| − w_a‖a‖² (RewardConfig, docs)."""
    dist = np.linalg.norm(err[:, :3], axis=1)
    return ((1 - w_f) * np.exp(-dist / scale) + w_f * np.exp(-dist / fine)
            - w_psi * np.abs(err[:, 3]) - w_a * np.sum(action**2, axis=1))


# --------------------------------------------------------------------------- observation


def test_observation_tables_are_consistent():
    assert len(OBS_NAMES) == len(OBS_UNITS) == 61
    assert OBS_UNITS[16:20] == ("N", "N·m", "N·m", "N·m")
    assert OBSERVATION_MODES == {"full": 24, "errors": 8, "extended": 28, "imu": 31, "base": 39,
                                 "privileged": 57, "oracle": 61}
    assert OBS_NAMES[:8] == ("e_x", "e_y", "e_z", "e_psi", "de_x", "de_y", "de_z", "de_psi")
    assert TrackingTask(1, observation="errors").obs_dim == 8
    assert TrackingTask(1, observation="full").obs_dim == 24


@pytest.mark.parametrize("scenario", ["train", "paper-wind"])
def test_observation_matches_state_and_reference(scenario):
    n = 3
    task = _task(n, _ideal(scenario), seed=20)
    np.testing.assert_allclose(task.obs, _expected_obs(task), rtol=0, atol=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(40):
        task.step(rng.uniform(-1, 1, (n, 4)))
        expected = _expected_obs(task)
        np.testing.assert_allclose(task.obs[:, :8], expected[:, :8], rtol=0, atol=1e-12)
        np.testing.assert_allclose(task.obs, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(task.error, task.obs[:, :8])
        # The closed loop's own error helper agrees too (same sign: q − q_d).
        np.testing.assert_allclose(task.loop.tracking_error(), task.error, rtol=0, atol=1e-12)
    assert np.abs(task.error[:, :3]).max() > 1e-3  # the check is not trivially 0 == 0


def test_errors_mode_observation_is_the_first_eight():
    full = _task(2, "train", seed=4)
    err = _task(2, "train", seed=4, observation="errors")
    a = np.full((2, 4), 0.2)
    for _ in range(5):
        full.step(a)
        err.step(a)
    assert err.obs.shape == (2, 8)
    np.testing.assert_array_equal(err.obs, full.obs[:, :8])


def test_extended_observation_adds_yaw_and_the_world_rotor_force():
    """Entries 24–27 against scipy's rotation (Rz(ψ)Ry(θ)Rx(φ) applied to U1·e_z)."""
    from scipy.spatial.transform import Rotation

    from quad_env.physics.dynamics import S

    full = _task(3, _ideal("train"), seed=9)
    ext = _task(3, _ideal("train"), seed=9, observation="extended")
    rng = np.random.default_rng(3)
    for _ in range(30):
        a = rng.uniform(-1, 1, (3, 4))
        full.step(a)
        ext.step(a)
    assert ext.obs.shape == (3, 28)
    np.testing.assert_array_equal(ext.obs[:, :24], full.obs)
    s = ext.loop.state
    np.testing.assert_array_equal(ext.obs[:, 24], s[:, S.PSI])
    rot = Rotation.from_euler("ZYX", np.stack([s[:, S.PSI], s[:, S.THETA], s[:, S.PHI]], axis=1))
    thrust = ext.loop.u_applied[:, 0]
    want = rot.apply(np.stack([np.zeros(3), np.zeros(3), thrust], axis=1))
    np.testing.assert_allclose(ext.obs[:, 25:28], want, rtol=1e-12, atol=1e-12)
    assert np.abs(want[:, :2]).max() > 0.05   # tilted: the check is not only the z axis


def test_the_imu_observation_adds_the_accelerometers_specific_force():
    """Entries 28–30: Rᵀ(a + g e_z), a the true acceleration (the plant's derivative)."""
    from scipy.spatial.transform import Rotation

    from quad_env.physics import dynamics
    from quad_env.physics.dynamics import S

    imu = _task(3, _ideal("train"), seed=9, observation="imu")
    for _ in range(30):
        imu.step(np.full((3, 4), 0.3))  # held: the acceleration changes little in 2 ms
    assert imu.obs.shape == (3, 31)
    s = imu.loop.state
    cmd = s[:, S.OMEGA:S.OMEGA + 4]  # held: the derivative's acceleration at this state
    acc = dynamics.derivative(s, cmd, imu.loop.plant)[:, [S.DX, S.DY, S.DZ]]
    rot = Rotation.from_euler("ZYX", np.stack([s[:, S.PSI], s[:, S.THETA], s[:, S.PHI]], axis=1))
    want = rot.inv().apply(acc + [0.0, 0.0, 9.81])
    # The accelerometer reads the mean acceleration of the last 2 ms physics step.
    np.testing.assert_allclose(imu.obs[:, 28:31], want, atol=0.02)
    assert np.abs(want[:, 2] - 9.81).max() > 0.01  # the check sees more than gravity


@pytest.mark.parametrize("yaw_shift", [2 * math.pi - 0.1, -2 * math.pi + 0.3, math.pi + 0.2,
                                       -math.pi - 0.2, 4 * math.pi + 0.05])
def test_yaw_error_is_wrapped(yaw_shift):
    task = TrackingTask(1, "hover")
    spec = task.sample(seeding.np_random(0)[0])
    spec.state0[0, 4] += yaw_shift
    task.reset_rows(np.zeros(1, np.int64), [spec])
    expected = (yaw_shift + math.pi) % (2 * math.pi) - math.pi
    assert task.obs[0, 3] == pytest.approx(expected, abs=1e-12)
    assert -math.pi <= task.obs[0, 3] < math.pi


def test_with_sensing_the_observation_is_of_the_measured_state_the_reward_of_the_true():
    sc = Scenario("test-sensed", duration=2.0, trajectories=("circle",),
                  position_noise=(0.01, 0.01), velocity_noise=(0.05, 0.05),
                  attitude_noise=(0.002, 0.002), rate_noise=(0.002, 0.002))
    task = _task(2, sc, observation="imu")
    ideal = _task(2, Scenario("test-ideal", duration=2.0, trajectories=("circle",)),
                  observation="imu")
    for _ in range(5):
        task.step(np.zeros((2, 4)))
    # The true error is tiny on the reference; the measured one is of the noise's size.
    assert np.abs(task.error[:, :3]).max() < 1e-3
    assert 0.002 < np.abs(task.obs[:, :3] - task.error[:, :3]).max() < 0.05
    assert np.abs(task.obs[:, 4:7] - task.error[:, 4:7]).max() > 0.01
    np.testing.assert_allclose(task.reward, _expected_reward(task.error, np.zeros((2, 4))),
                               rtol=0, atol=1e-12)
    # Without sensing the observation is the true state's.
    ideal.step(np.zeros((2, 4)))
    np.testing.assert_array_equal(ideal.obs[:, :8], ideal.error)


# --------------------------------------------------------------------------- reward


def test_reward_formula_by_hand():
    n = 4
    task = _task(n, "train", seed=30)
    rng = np.random.default_rng(2)
    for _ in range(60):
        # ±1 white noise at 50 Hz tilts some draws out within ~1 s; a third of it does not.
        a = rng.uniform(-0.3, 0.3, (n, 4))
        task.step(a)
        assert not task.terminated.any()
        np.testing.assert_allclose(task.reward, _expected_reward(task.error, a), rtol=0,
                                   atol=1e-12)
        # Bounds of a running step: tracking term in (0, 1], |e_ψ| ≤ π, ‖a‖² ≤ 4.
        assert np.all(task.reward <= 1.0)
        assert np.all(task.reward > -0.1 * math.pi - 0.04)
    assert np.abs(task.error[:, :3]).max() > 1e-3
    # Perfect tracking with no action earns exactly 1; the start only has position error.
    task = _task(1, "hover", seed=0)
    dist = np.linalg.norm(task.error[0, :3])
    assert task.reward[0] == pytest.approx(0.5 * math.exp(-dist / 3) + 0.5 * math.exp(-dist / 0.1),
                                           abs=1e-12)


def test_reward_defaults():
    cfg = RewardConfig()
    assert (cfg.error_scale, cfg.yaw_weight, cfg.effort_weight, cfg.termination_penalty) == \
        (3.0, 0.1, 0.01, 10.0)
    assert (cfg.fine_error_scale, cfg.fine_weight) == (0.1, 0.5)
    assert TerminationConfig().max_tilt == pytest.approx(math.radians(80.0))


def test_reward_formula_with_custom_weights():
    cfg = RewardConfig(error_scale=0.02, yaw_weight=2.0, effort_weight=0.5,
                       termination_penalty=3.0, fine_error_scale=0.3, fine_weight=0.2)
    n = 3
    task = _task(n, "train", seed=40, reward=cfg)
    rng = np.random.default_rng(3)
    for _ in range(30):
        a = rng.uniform(-1, 1, (n, 4)) * rng.uniform(0, 1)
        task.step(a)
        expected = _expected_reward(task.error, a, 0.02, 2.0, 0.5, fine=0.3, w_f=0.2)
        np.testing.assert_allclose(task.reward, expected, rtol=0, atol=1e-12)
    # The weights matter: the default config gives a different reward on the same flight.
    assert not np.allclose(expected, _expected_reward(task.error, a))


@pytest.mark.parametrize("kwargs", [dict(error_scale=0.0), dict(error_scale=-1.0),
                                    dict(error_scale=math.inf), dict(yaw_weight=-0.1),
                                    dict(effort_weight=math.nan),
                                    dict(termination_penalty=-1.0),
                                    dict(fine_error_scale=0.0), dict(fine_weight=1.5)])
def test_bad_reward_config(kwargs):
    with pytest.raises(ValueError, match=f"RewardConfig.{next(iter(kwargs))}"):
        RewardConfig(**kwargs)


@pytest.mark.parametrize("max_tilt", [0.0, 4.0, math.nan, -1.0])
def test_bad_termination_config(max_tilt):
    with pytest.raises(ValueError, match="TerminationConfig.max_tilt .* valid range is"):
        TerminationConfig(max_tilt=max_tilt)


def test_the_tilt_limit_is_the_termination_configs():
    task = _task(1, "hover", seed=3, termination=TerminationConfig(max_tilt=math.radians(10.0)))
    task.loop.state[0, S.PHI] = math.radians(12.0)
    task._evaluate()
    assert TERMINATION_REASONS[task.code[0]] == "tilt"
    task.loop.state[0, S.PHI] = math.radians(8.0)
    task._evaluate()
    assert task.code[0] == 0


def test_reward_through_the_env_equals_the_formula():
    env = QuadFIBSEnv(scenario="train")
    env.reset(seed=8)
    rng = np.random.default_rng(8)
    for _ in range(50):
        a = rng.uniform(-0.5, 0.5, 4).astype(np.float32)
        _, r, te, _, info = env.step(a)
        assert not te
        expected = _expected_reward(info["tracking_error"][None], a.astype(np.float64)[None])
        assert r == pytest.approx(float(expected[0]), abs=1e-12)


def test_termination_subtracts_the_penalty():
    env = QuadFIBSEnv(scenario=TIGHT, max_episode_steps=30)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(30):
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        _, r, te, tr, info = env.step(a)
        base = float(_expected_reward(info["tracking_error"][None], a.astype(np.float64)[None])[0])
        if te:
            assert r == pytest.approx(base - 10.0, abs=1e-12)
            assert info["termination_reason"] == "tracking_error"
            break
        assert r == pytest.approx(base, abs=1e-12)
    else:
        pytest.fail("no termination under a 5 cm error limit")


# --------------------------------------------------------------------------- termination codes


def test_termination_codes_and_reasons():
    task = TrackingTask(4, "hover")
    spec = SCENARIOS["hover"].sample(np.random.default_rng(0), 4)
    spec.state0[0, 0] = 2.0                                # rolled 115°: tilt
    spec.state0[1, 6], spec.state0[1, 7] = 0.1, -8.0       # falling at 8 m/s, 10 cm up: crash
    spec.state0[2, 12] = np.nan                            # a rotor speed is NaN: nonfinite
    task.reset_rows(np.arange(4), [spec.row(i) for i in range(4)])
    task.step(np.zeros((4, 4)))
    reasons = [TERMINATION_REASONS[c] for c in task.code]
    assert reasons == ["tilt", "crash", "nonfinite", ""]
    np.testing.assert_array_equal(task.terminated, [True, True, True, False])
    np.testing.assert_array_equal(task.truncated, [False] * 4)
    assert np.all(task.reward[:3] <= 1.0 - 10.0)
    # A NaN state never reaches the observation; its reward is just the penalty.
    np.testing.assert_array_equal(task.obs[2], np.zeros(24))
    assert task.reward[2] == -10.0
    assert task.info_row(1)["termination_reason"] == "crash"
    assert "termination_reason" not in task.info_row(3)


def test_truncation_after_max_episode_steps():
    task = _task(2, "hover", max_episode_steps=5)
    for _ in range(5):
        assert not task.truncated.any()
        task.step(np.zeros((2, 4)))
    np.testing.assert_array_equal(task.truncated, [True, True])
    assert task.max_episode_steps == 5
    # Default: the scenario's duration over the control period.
    assert TrackingTask(1, "train").max_episode_steps == 1500
    assert TrackingTask(1, "paper-nominal").max_episode_steps == 2500


# --------------------------------------------------------------------------- action clipping


def test_out_of_range_finite_actions_are_clipped():
    """Documented behaviour: finite actions outside [-1, 1] are clipped, not rejected."""
    wild = np.array([[3.0, -7.0, 1.5, -1.0001], [0.5, 1e9, -1e9, 0.0]])
    clipped = np.clip(wild, -1.0, 1.0)
    a, b = _task(2, "train", seed=50), _task(2, "train", seed=50)
    np.testing.assert_array_equal(a.check_action(wild), clipped)
    wild_copy = wild.copy()
    for _ in range(10):
        a.step(wild)
        b.step(clipped)
        np.testing.assert_array_equal(a.loop.state, b.loop.state)
        np.testing.assert_array_equal(a.obs, b.obs)
        np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(wild, wild_copy)  # the caller's array is left alone
    np.testing.assert_array_equal(a.prev_action, clipped)
    np.testing.assert_array_equal(a.info_row(0)["compensation"], clipped[0] * a.action_scale)


def test_clipping_through_the_env():
    env, ref = QuadFIBSEnv(), QuadFIBSEnv()
    env.reset(seed=2)
    ref.reset(seed=2)
    for _ in range(5):
        o1, r1, *_, i1 = env.step(np.array([2.0, -3.0, 0.5, 10.0]))
        o2, r2, *_, i2 = ref.step(np.array([1.0, -1.0, 0.5, 1.0]))
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
        np.testing.assert_array_equal(i1["compensation"], [5.0, -5.0, 2.5, 0.1])


def test_integer_actions_are_accepted_and_bool_rejected():
    task = _task(1, "hover")
    clipped = task.check_action(np.array([1, 0, -2, 0]), single=True)
    np.testing.assert_array_equal(clipped, [[1, 0, -1, 0]])
    with pytest.raises(ValueError, match="numeric"):
        task.check_action(np.array([True, False, True, False]), single=True)


# --------------------------------------------------------------------------- fuzzy in the slot


@pytest.mark.parametrize("observation", ["full", "errors"])
def test_fuzzy_compensator_fills_the_slot_in_action_units(observation):
    env = QuadFIBSEnv(scenario="paper-wind", observation=observation)
    comp = FuzzyCompensator(env)
    scale = env.action_scale
    np.testing.assert_array_equal(comp.action_scale, scale)
    obs, _ = env.reset(seed=0)
    comp.reset()
    for _ in range(40):
        a = comp(obs)
        assert a.shape == (4,) and a.dtype == np.float32
        assert np.all(np.abs(a) <= 1.0)
        o = obs.astype(np.float64)
        physical = np.clip(-fuzzy_output(o[:4], o[4:8], RETUNED_FUZZY_GAINS), -scale, scale)
        np.testing.assert_allclose(a.astype(np.float64) * scale, physical, rtol=1e-6,
                                   atol=1e-6 * scale.max())
        obs, _, te, _, info = env.step(a)
        assert not te
        np.testing.assert_allclose(info["compensation"], a.astype(np.float64) * scale,
                                   rtol=1e-12)
    assert np.abs(a).max() > 1e-3  # the compensator was actually doing something


def test_fuzzy_physical_output_does_not_depend_on_the_env_scale():
    """Same force in the slot whatever the scale, until the scale clips it."""
    obs = np.array([[0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2, -0.3],
                    [0.01, 0.02, -0.03, 0.0, 0.05, -0.01, 0.0, 0.02]])
    wide = FuzzyCompensator(QuadFIBSEnv(action_scale=(10, 10, 10, 0.2)))
    default = FuzzyCompensator(QuadFIBSEnv())
    narrow_scale = np.array([1.0, 1.0, 1.0, 0.001])
    narrow = FuzzyCompensator(QuadFIBSEnv(action_scale=narrow_scale))
    u = -fuzzy_output(obs[:, :4], obs[:, 4:], RETUNED_FUZZY_GAINS)
    np.testing.assert_allclose(wide(obs) * wide.action_scale, u, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(default(obs) * default.action_scale, u, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(narrow(obs) * narrow_scale,
                               np.clip(u, -narrow_scale, narrow_scale), rtol=1e-6, atol=1e-9)
    assert np.any(np.abs(u) > narrow_scale)  # the narrow scale really clips something


def test_fuzzy_with_paper_gains_uses_the_same_units():
    env = QuadFIBSEnv(scenario="paper-nominal")
    comp = FuzzyCompensator(env, PAPER_FUZZY_GAINS)
    obs, _ = env.reset(seed=0)
    o = obs.astype(np.float64)
    expected = np.clip(-fuzzy_output(o[:4], o[4:8], PAPER_FUZZY_GAINS) / env.action_scale, -1, 1)
    np.testing.assert_allclose(comp(obs), expected, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("kwargs", [dict(params={"mass": 1.0}), dict(gains=(10, 2)),
                                    dict(rates=0.002), dict(reward={"error_scale": 1.0})])
def test_wrong_config_types_raise_a_clear_error(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=rf"^{name} must be a "):
        TrackingTask(1, "hover", **kwargs)


def test_the_error_limit_is_strict_exactly_at_the_limit():
    """Error exactly at max_error does not terminate; a hair beyond does (`>` not `>=`)."""
    from quad_env.envs.task import END
    from quad_env.physics.dynamics import S

    scen = Scenario("limit", duration=1.0, trajectories=("hover",), max_error=5.0)
    task = TrackingTask(1, scen)
    task.reset_rows(np.arange(1), [task.sample(np.random.default_rng(0))])
    ref = references.evaluate(task.loop.ref, 0.0)[0, 0]
    for dx, code in ((3.0, END.NONE), (3.0 + 1e-9, END.TRACKING_ERROR)):
        # |e| = 5 m exactly, then more
        task.loop.state[0, [S.X, S.Y, S.Z]] = ref[:3] + [dx, 4.0, 0.0]
        task._evaluate()
        assert task.code[0] == code


def test_action_rate_penalty_charges_the_change_of_action():
    scen = Scenario("rate", duration=1.0, trajectories=("hover",))
    plain = TrackingTask(1, scen)
    rated = TrackingTask(1, scen, reward=RewardConfig(action_rate_weight=0.5))
    for task in (plain, rated):
        task.reset_rows(np.arange(1), [task.sample(np.random.default_rng(0))])
    actions = [np.array([[0.2, -0.1, 0.0, 0.3]]), np.array([[-0.4, 0.1, 0.2, 0.3]])]
    previous = np.zeros((1, 4))
    for a in actions:
        plain.step(a)
        rated.step(a)
        expected = plain.reward[0] - 0.5 * float(((a - previous) ** 2).sum())
        assert rated.reward[0] == pytest.approx(expected, abs=1e-12)
        previous = a
    with pytest.raises(ValueError, match="action_rate_weight"):
        RewardConfig(action_rate_weight=-1.0)


def test_reward_terms_in_info_sum_to_the_reward_and_follow_the_formula():
    """info["reward_<term>"] (MuJoCo v5's convention) add up to the reward bit for bit."""
    import gymnasium as gym

    from quad_env.envs.reward import TERMS
    from quad_env.physics.dynamics import S

    env = gym.make("QuadFIBS-v0", scenario="train",
                   reward=RewardConfig(action_rate_weight=0.3)).unwrapped
    _, info = env.reset(seed=3)
    assert [k for k in info if k.startswith("reward_")] == [f"reward_{t}" for t in TERMS]
    rng = np.random.default_rng(0)
    previous = np.zeros(4)
    for _ in range(60):
        a = rng.uniform(-1.2, 1.2, 4)
        _, reward, terminated, _, info = env.step(a)
        clipped = np.clip(a, -1, 1)
        e = info["tracking_error"]
        total = 0.0
        for t in TERMS:
            total += info[f"reward_{t}"]
        assert total == reward
        expected = _expected_reward(e[None], clipped[None], w_a=0.0)[0] + 0.1 * abs(e[3])
        assert info["reward_tracking"] == pytest.approx(expected, abs=1e-12)
        assert info["reward_yaw"] == pytest.approx(-0.1 * abs(e[3]), abs=1e-15)
        assert info["reward_effort"] == pytest.approx(-0.01 * np.sum(clipped**2), abs=1e-15)
        assert info["reward_action_rate"] == pytest.approx(
            -0.3 * np.sum((clipped - previous) ** 2), abs=1e-14)
        assert info["reward_termination"] == (-10.0 if terminated else 0.0)
        previous = clipped
    env.task.loop.state[0, S.X] += 50.0  # far off the reference: the next step terminates
    _, reward, terminated, _, info = env.step(np.zeros(4))
    assert terminated and info["termination_reason"] == "tracking_error"
    assert info["reward_termination"] == -10.0
    assert sum(info[f"reward_{t}"] for t in TERMS) == pytest.approx(reward, abs=0)


def test_the_privileged_entries_are_the_true_state_and_what_the_episode_drew():
    from gymnasium.utils import seeding

    from quad_env.envs.observation import OBS_INDEX
    from quad_env.physics.disturbance import D, external_force
    from quad_env.physics.params import P

    task = TrackingTask(3, "train-air", "privileged", base="dob")
    task.reset_rows(np.arange(3), task.sample_many([seeding.np_random(s)[0] for s in (1, 2, 3)]))
    for _ in range(400):  # past the wind's onset and most payload times
        task.step(np.zeros((3, 4)))
    o, i = task.obs, OBS_INDEX
    t = task.loop.step_count * task.rates.physics_dt
    np.testing.assert_array_equal(o[:, i["true_e_x"]:i["true_e_x"] + 8], task.error)
    force = np.stack([external_force(task.loop.dist[r:r + 1], t[r:r + 1])[0, 0]
                      for r in range(3)])
    np.testing.assert_allclose(o[:, i["true_force_x"]:i["true_force_x"] + 3], force, atol=1e-12)
    dist, plant = task.loop.dist, task.loop.plant
    late = t >= dist[:, D.MASS_TIME]
    np.testing.assert_array_equal(o[:, i["true_mass_scale"]],
                                  np.where(late, dist[:, D.MASS_SCALE], 1.0))
    np.testing.assert_array_equal(o[:, i["true_thrust_scale"]], plant[:, P.THRUST_SCALE])
    # The measured part is what the base mode shows, on the same episodes.
    base = TrackingTask(3, "train-air", "base", base="dob")
    base.reset_rows(np.arange(3), base.sample_many([seeding.np_random(s)[0] for s in (1, 2, 3)]))
    for _ in range(400):
        base.step(np.zeros((3, 4)))
    np.testing.assert_array_equal(o[:, :39], base.obs)


def test_an_observer_base_has_one_serialised_form():
    from types import SimpleNamespace

    from quad_env.envs.observer import DEFAULT_DOB_GAINS, DOBGains
    from quad_env.envs.task import ObserverBase

    base = ObserverBase("dob-imu", DOBGains(tau_xy=0.3))
    assert ObserverBase.from_dict(base.to_dict()) == base
    assert base.to_dict() == {"name": "dob-imu", "gains": DOBGains(tau_xy=0.3).to_dict()}
    assert ObserverBase.from_dict({"name": "dob"}).gains == DEFAULT_DOB_GAINS
    assert ObserverBase.of(SimpleNamespace(base="dob", base_gains=None)) == ObserverBase("dob")
    assert ObserverBase.of(object()) is None
    for bad, match in (({"name": "pid"}, "unknown; valid: dob"), ("dob", "is invalid; valid"),
                       ({"name": "dob", "gains": {"tau": 1}}, "unknown observer gains"),
                       ({"name": "dob", "extra": 1}, "is invalid; valid")):
        with pytest.raises(ValueError, match=match):
            ObserverBase.from_dict(bad)
