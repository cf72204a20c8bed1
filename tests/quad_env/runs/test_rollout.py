"""Batched paired rollouts: seeds reproduce and episode i replays as a single env with seed i."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import quad_env  # noqa: F401  (registers QuadFIBS-v0)
from baselines import FuzzyCompensator, ZeroCompensator
from quad_env import Scenario
from quad_env.envs.task import DEFAULT_ACTION_SCALE
from quad_env.runs.rollout import Rollout, rollout

# Randomised start, wind and sensor noise: every seed is a different episode and the fuzzy
# compensator's actions depend on the noise drawn.
TINY = Scenario("tiny", duration=1.0, trajectories=("hover", "circle"), start_offset=0.2,
                wind_magnitude=(0.0, 6.0), position_noise=(0.005, 0.01),
                velocity_noise=(0.02, 0.05))
# Terminates (2 cm error limit) within the second.
TIGHT = Scenario("tiny-tight", duration=1.0, trajectories=("circle",), start_offset=0.05,
                 max_error=0.02)
FIELDS = ("errors", "valid", "compensation", "saturation", "code")


def _fuzzy():
    return FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE)


def _assert_same(a: Rollout, b: Rollout) -> None:
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def test_shapes_and_names():
    roll = rollout(_fuzzy(), TINY, [3, 4], record=True)
    assert roll.scenario == "tiny" and roll.compensator == "fuzzy"
    np.testing.assert_array_equal(roll.seeds, [3, 4])
    assert roll.errors.shape == (2, 50, 4)
    assert roll.valid.shape == (2, 50) and roll.valid[:, 0].all()
    assert roll.position.shape == roll.reference.shape == (2, 50, 3)
    assert roll.dt == pytest.approx(0.02)
    np.testing.assert_allclose(roll.time[[0, -1]], [0.02, 1.0])
    np.testing.assert_allclose(roll.position - roll.reference, roll.errors[..., :3], atol=1e-12)
    assert rollout(_fuzzy(), TINY, [3], name="custom").compensator == "custom"


def test_same_seeds_reproduce_and_other_seeds_differ():
    a = rollout(_fuzzy(), TINY, [0, 1, 2])
    b = rollout(_fuzzy(), TINY, [0, 1, 2])
    _assert_same(a, b)
    c = rollout(_fuzzy(), TINY, [5, 6, 7])
    assert not np.array_equal(a.errors, c.errors)
    # Episodes of one batch differ from one another.
    assert len({a.errors[i].tobytes() for i in range(3)}) == 3


def test_an_episode_does_not_depend_on_its_batch():
    """Episode of seed 2 is the same alone, in a batch, and split over batches."""
    whole = rollout(_fuzzy(), TINY, [0, 1, 2])
    alone = rollout(_fuzzy(), TINY, [2])
    split = rollout(_fuzzy(), TINY, [0, 1, 2], batch_size=2)
    _assert_same(whole, split)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(whole, f)[2], getattr(alone, f)[0], err_msg=f)


@pytest.mark.parametrize("scenario", [TINY, TIGHT], ids=["tiny", "terminating"])
def test_episode_i_replays_as_a_single_env_reset_with_seed_i(scenario):
    seeds = [0, 1]
    roll = rollout(_fuzzy(), scenario, seeds)
    for i, seed in enumerate(seeds):
        env = gym.make("QuadFIBS-v0", scenario=scenario)
        comp = _fuzzy()
        comp.reset()
        obs, _ = env.reset(seed=seed)
        errors = []
        reason = ""
        while True:
            obs, _, terminated, truncated, info = env.step(comp(obs))
            errors.append(info["tracking_error"][:4])
            if terminated or truncated:
                reason = info.get("termination_reason", "")
                break
        n = len(errors)
        np.testing.assert_array_equal(roll.errors[i, :n], np.array(errors))
        assert roll.valid[i, :n].all() and not roll.valid[i, n:].any()
        assert roll.reasons[i] == reason
        env.close()
    if scenario is TIGHT:
        assert roll.failed.all() and set(roll.reasons) == {"tracking_error"}


def test_zero_compensator_equals_an_all_zeros_function():
    seeds = [0, 1, 2]
    zero = rollout(ZeroCompensator(), TINY, seeds)
    fn = rollout(lambda obs: np.zeros((obs.shape[0], 4), dtype=np.float32), TINY, seeds)
    _assert_same(zero, fn)
    assert zero.compensator == "zero"
    assert np.all(zero.compensation == 0.0)
    # The fuzzy compensator acts: it must differ (a check that the comparison can fail).
    assert not np.array_equal(rollout(_fuzzy(), TINY, seeds).errors, zero.errors)


def test_metrics_and_failures():
    roll = rollout(ZeroCompensator(), TIGHT, [0, 1])
    m = roll.metrics()
    assert m["crashed"].tolist() == [1.0, 1.0]
    assert roll.failed.all() and roll.success_rate == 0.0
    ok = rollout(ZeroCompensator(), TINY, [0, 1])
    assert not ok.failed.any() and ok.reasons == ["", ""]
    assert ok.success_rate == 1.0 and isinstance(ok.success_rate, float)
    m = ok.metrics()
    # The headline score of a completed episode is its RMSE; a failed one's is held at the
    # limit after the failure (and its errors are capped there).
    np.testing.assert_allclose(m["score_3d"], m["rmse_3d"], rtol=1e-12)
    assert np.all((m["rmse_3d"] > 1e-4) & (m["rmse_3d"] < 1.0))
    failed = roll.metrics()["score_3d"]
    assert np.all((failed <= TIGHT.max_error + 1e-15) & (failed > 0.5 * TIGHT.max_error))


def test_progress_counts_the_episodes():
    done = []
    rollout(ZeroCompensator(), TINY, [0, 1, 2], progress=done.append)
    assert sum(done) == pytest.approx(3.0)
    done.clear()
    rollout(ZeroCompensator(), TIGHT, [0, 1], progress=done.append)  # ends early
    assert sum(done) == pytest.approx(2.0)


def test_no_seeds_is_an_error():
    with pytest.raises(ValueError, match="at least one seed"):
        rollout(ZeroCompensator(), TINY, [])


def test_observation_comes_from_the_compensator_and_the_scale_from_the_env():
    """The action scale flows one way, env → compensator: a mismatch is an error."""
    seen = []

    class Probe:
        observation = "errors"
        action_scale = (1.0, 1.0, 1.0, 0.05)

        def __call__(self, obs):
            seen.append(obs.shape)
            return np.full((obs.shape[0], 4), 0.5, dtype=np.float32)

    with pytest.raises(ValueError, match=r"built for action scale \[1.0, 1.0, 1.0, 0.05\]"):
        rollout(Probe(), TINY, [0])
    roll = rollout(Probe(), TINY, [0], action_scale=(1.0, 1.0, 1.0, 0.05))
    assert seen[0] == (1, 8)
    np.testing.assert_allclose(roll.compensation[0, 0], [0.5, 0.5, 0.5, 0.025])
    Probe.action_scale = None  # a compensator without a scale of its own takes the env's
    roll = rollout(Probe(), TINY, [0])
    np.testing.assert_allclose(roll.compensation[0, 0], 0.5 * np.array(DEFAULT_ACTION_SCALE))


def test_contenders_side_by_side_equal_each_rollout_alone():
    """rollout_many flies every contender in one batch; each result is bit for bit what a
    rollout of that contender alone gives — with observation noise, a contender that fails
    within a second (the paper's fuzzy gains) and modes of three widths. Split into smaller
    batches, every valid sample is still the same (an ended episode's later, invalid samples
    last as long as its batch)."""
    from baselines import PAPER_FUZZY_GAINS
    from baselines.dob import DisturbanceObserver, NominalModel
    from quad_env.control.simulator import Rates
    from quad_env.physics.params import DEFAULT_PARAMS
    from quad_env.runs.rollout import rollout_many

    scen = Scenario("noisy-storm", duration=3.0, trajectories=("circle", "figure8"),
                    wind_magnitude=(1.0, 3.0), gust_std=(0.5, 1.0), position_noise=(0.005, 0.01),
                velocity_noise=(0.02, 0.05))
    comps = {"zero": ZeroCompensator(),
             "fuzzy": FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE),
             "fuzzy-paper": FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE,
                                             gains=PAPER_FUZZY_GAINS),
             "dob": DisturbanceObserver(action_scale=DEFAULT_ACTION_SCALE, model=NominalModel.of(
                 DEFAULT_PARAMS.vehicle, Rates().control_dt))}
    comps["errors-fuzzy"] = (FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE), "errors")
    seeds = list(range(1_000_000, 1_000_005))
    done = []
    together = rollout_many(comps, scen, seeds, progress=done.append)
    chunked = rollout_many(comps, scen, seeds, batch_size=12)
    assert sum(done) == pytest.approx(len(seeds) * len(comps))
    assert together["fuzzy-paper"].failed.all() and together["zero"].completed.all()
    for name, entry in comps.items():
        comp, mode = entry if isinstance(entry, tuple) else (entry, None)
        alone = rollout(comp, scen, seeds, name=name, observation=mode)
        both = together[name]
        for field in ("errors", "valid", "compensation", "saturation", "code"):
            np.testing.assert_array_equal(getattr(both, field), getattr(alone, field),
                                          err_msg=f"{name}: {field}")
        assert both.compensator == name
        small = chunked[name]
        np.testing.assert_array_equal(small.valid, alone.valid)
        np.testing.assert_array_equal(small.errors[small.valid], alone.errors[alone.valid])
        np.testing.assert_array_equal(small.score(), alone.score())


def test_fly_steps_the_same_episodes_the_evaluator_flies():
    """The per-step loop of the studies (quad_env.runs.rollout.fly) meets the evaluator's
    episodes and actions: a fuzzy flown through it gives rollout's compensation, step by
    step, and its surviving rows are rollout's completed ones."""
    from quad_env.envs.task import TrackingTask
    from quad_env.runs.rollout import fly

    seeds = [11, 12, 13]
    scen = Scenario(name="fly-test", duration=3.0, wind_magnitude=(0.0, 9.0), gust_std=(0.5, 1.0))
    ref = rollout(FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE), scen, seeds)
    comp = FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE)
    task = TrackingTask(len(seeds), scen, "full")
    taken = []

    def act(k, obs, alive):
        assert obs.dtype == np.float32 and alive.shape == (len(seeds),)
        a = comp(obs)
        taken.append(np.where(alive[:, None], a * task.action_scale, np.nan))
        return a

    alive = fly(task, seeds, act)
    got = np.stack(taken, axis=1)
    valid = ~np.isnan(got[..., 0])
    np.testing.assert_allclose(got[valid], ref.compensation[:, :got.shape[1]][valid], rtol=1e-6)
    np.testing.assert_array_equal(alive, ref.completed)
    assert np.abs(got[valid]).max() > 0.1
    with pytest.raises(ValueError, match="2 seeds for a task of 3 rows"):
        fly(task, seeds[:2], act)
