"""A residual on the in-loop observer (``TrackingTask(base="dob")``, and its filter on the
accelerometer, ``base="dob-imu"``): action 0 is the observer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gymnasium.utils import seeding

from baselines import ZeroCompensator
from baselines.dob import DisturbanceObserver
from quad_env.envs.observation import OB, OBS_BASE
from quad_env.envs.observer import DOBGains, NominalModel
from quad_env.envs.reward import TERMS
from quad_env.envs.task import BASE_SOURCES, TrackingTask
from quad_env.episodes.scenarios import get_scenario
from quad_env.runs.rollout import rollout_many

# Sensing, wind, gusts and a payload: the observer's estimate moves in every channel.
SCENARIO = dataclasses.replace(get_scenario("sense-onboard"), name="test-base", duration=4.0)
SEEDS = [3, 4, 5]


class ZeroResidual(ZeroCompensator):
    """A residual that adds nothing to its base."""

    base = "dob"

    def __init__(self, gains: DOBGains | None = None) -> None:
        super().__init__()
        self.base_gains = gains


def _pair(gains: DOBGains | None = None, base: str = "dob"):
    n = len(SEEDS)
    based = TrackingTask(n, SCENARIO, "base", base=base, base_gains=gains)
    dob = DisturbanceObserver(action_scale=based.action_scale, gains=gains,
                              model=NominalModel.of(based.params.vehicle, based.dt),
                              source=BASE_SOURCES[base])
    plain = TrackingTask(n, SCENARIO, dob.observation)
    spec = based.sample_many([seeding.np_random(s)[0] for s in SEEDS])
    based.reset_rows(np.arange(n), spec)
    plain.reset_rows(np.arange(n), spec)
    dob.reset()
    return based, plain, dob


@pytest.mark.parametrize("base", ["dob", "dob-imu"])
@pytest.mark.parametrize("gains", [None, DOBGains(tau_xy=0.2, tau_z=0.05, thrust_floor=0.0)])
def test_a_zero_residual_flies_exactly_as_the_observer_in_the_slot(gains, base):
    based, plain, dob = _pair(gains, base)
    assert dob.name == base
    n = len(SEEDS)
    moved = np.zeros(4, dtype=bool)
    for _ in range(based.max_episode_steps):
        action = dob(plain.obs.astype(np.float32))
        # The base's next action is the one the observer in the slot is about to take.
        np.testing.assert_array_equal(based.base_action, action.astype(np.float64))
        np.testing.assert_array_equal(based.obs[:, OB.BASE_ACTION:OB.BASE_ACTION + 4], action)
        np.testing.assert_array_equal(based.obs[:, OB.BASE_ESTIMATE:OB.BASE_ESTIMATE + 4],
                                      dob.estimate)
        plain.step(action)
        based.step(np.zeros((n, 4)))
        np.testing.assert_array_equal(based.loop.state, plain.loop.state)
        np.testing.assert_array_equal(based.obs[:, :plain.obs_dim], plain.obs)
        np.testing.assert_array_equal(based.compensation, plain.compensation)
        moved |= np.any(based.base_action != 0.0, axis=0)
        # The reward's effort and rate are the residual's (zero here), not the observer's.
        effort = TERMS.index("effort")
        assert np.all(based.reward_terms[:, effort] == 0.0)
    assert moved.all()


def test_rollout_flies_a_residual_contender_in_a_task_running_its_base():
    out = rollout_many({"dob": DisturbanceObserver(action_scale=(5.0, 5.0, 5.0, 0.1),
                                                   model=_model()),
                        "residual": (ZeroResidual(), "base"), "zero": ZeroCompensator()},
                       SCENARIO, SEEDS)
    np.testing.assert_array_equal(out["residual"].errors, out["dob"].errors)
    np.testing.assert_array_equal(out["residual"].compensation, out["dob"].compensation)
    assert not np.array_equal(out["zero"].errors, out["dob"].errors)


def _model() -> NominalModel:
    task = TrackingTask(1, SCENARIO)
    return NominalModel.of(task.params.vehicle, task.dt)


def test_the_residual_adds_to_the_base_and_the_sum_is_clipped():
    based, _, _ = _pair()
    n = len(SEEDS)
    for _ in range(60):  # let the estimate build up
        based.step(np.zeros((n, 4)))
    base = based.base_action.copy()
    residual = np.full((n, 4), 0.75)
    residual[0] = -2.0  # clipped to -1 before it is added
    based.step(residual)
    want = np.clip(base + np.clip(residual, -1.0, 1.0), -1.0, 1.0)
    np.testing.assert_array_equal(based.prev_action, want)
    np.testing.assert_array_equal(based.action, np.clip(residual, -1.0, 1.0))
    np.testing.assert_array_equal(based.compensation, want * based.action_scale)
    np.testing.assert_array_equal(based.obs[:, OB.PREV_ACTION:OB.PREV_ACTION + 4], want)


def test_a_reset_row_restarts_its_observer_and_leaves_the_others():
    based, _, _ = _pair()
    n = len(SEEDS)
    for _ in range(20):
        based.step(np.zeros((n, 4)))
    others = based.observer.estimate[1:].copy()
    based.reset_rows(np.array([0]), based.sample_many([seeding.np_random(9)[0]]))
    assert based.observer.count[0] == 1 and np.all(based.observer.estimate[0] == 0.0)
    assert np.all(based.base_action[0] == 0.0)
    np.testing.assert_array_equal(based.observer.estimate[1:], others)


def test_without_a_base_the_base_entries_stay_zero():
    task = TrackingTask(2, SCENARIO, "base")
    task.reset_rows(np.arange(2), task.sample_many([seeding.np_random(s)[0] for s in (1, 2)]))
    for _ in range(5):
        task.step(np.full((2, 4), 0.3))
    assert task.obs.shape == (2, OBS_BASE)
    assert np.all(task.obs[:, OBS_BASE - 8:] == 0.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(base="pid"), "base 'pid' is unknown; valid: None or one of"),
    (dict(base="dob", observation="full"), "reads 28 observation entries.*valid: 'extended'"),
    (dict(base="dob-imu", observation="extended"), "reads 31 observation entries.*valid: 'imu'"),
    (dict(base_gains=0.3, base="dob", observation="extended"), "base_gains must be a DOBGains"),
])
def test_bad_base_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TrackingTask(1, SCENARIO, **kwargs)
