"""The asymmetric actor-critic (agents.asymmetric): the actor reads only the base prefix of
the privileged observation, the critic all of it, and the export flies the actor alone."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.utils import seeding
from stable_baselines3 import PPO

from agents.config import TrainConfig
from agents.policy import PPOCompensator
from agents.train import train
from quad_env.envs.observation import OBS_BASE, OBS_PRIVILEGED
from quad_env.envs.task import TrackingTask
from tests.conftest import TINY_TRAIN

ASYM = {**TINY_TRAIN, "total_timesteps": 1024, "checkpoint_every": 1024, "scenario": "train-air",
        "observation": "privileged", "base": "dob-imu", "asymmetric_critic": True,
        "log_std_init": -1.0, "learning_rate": 3e-3}


@pytest.fixture(scope="module")
def asym_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("asym")
    return out, PPOCompensator.load(train(TrainConfig(**ASYM), out))


def test_the_exported_actor_reads_the_base_observation_and_is_the_trained_actor(asym_run):
    out, policy = asym_run
    assert policy.observation == "base" and policy.obs_dim == OBS_BASE
    assert policy.base == "dob-imu"
    model = PPO.load(out / "rl_model_1024_steps.zip", device="cpu")
    assert model.policy.actor_inputs == OBS_BASE
    # Trained: the zero-initialised head has moved, so the comparison below is not 0 = 0.
    assert model.policy.action_net.weight.abs().max() > 0
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.checkpoints import vecnormalize_path
    from agents.vec_env import make_env
    norm = VecNormalize.load(str(vecnormalize_path(out / "rl_model_1024_steps.zip")),
                             make_env(TrainConfig(**ASYM)).venv)
    task = TrackingTask(3, "train-air", "privileged", base="dob-imu")
    task.reset_rows(np.arange(3), task.sample_many([seeding.np_random(s)[0] for s in (1, 2, 3)]))
    for _ in range(30):
        task.step(np.zeros((3, 4)))
    obs = task.obs.astype(np.float32)
    want, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    policy.reset()
    np.testing.assert_allclose(policy(obs[:, :OBS_BASE]), np.clip(want, -1, 1), atol=1e-5)


def test_the_actor_ignores_the_privileged_entries_and_the_critic_reads_them(asym_run):
    out, _ = asym_run
    model = PPO.load(out / "rl_model_1024_steps.zip", device="cpu")
    rng = np.random.default_rng(0)
    obs = torch.as_tensor(rng.normal(size=(5, OBS_PRIVILEGED)), dtype=torch.float32)
    moved = obs.clone()
    moved[:, OBS_BASE:] += 3.0
    with torch.no_grad():
        a = model.policy.get_distribution(obs).distribution.mean
        b = model.policy.get_distribution(moved).distribution.mean
        v, w = model.policy.predict_values(obs), model.policy.predict_values(moved)
        base_moved = obs.clone()
        base_moved[:, :OBS_BASE] += 3.0
        c = model.policy.get_distribution(base_moved).distribution.mean
    torch.testing.assert_close(a, b)
    assert not torch.allclose(v, w)
    assert not torch.allclose(a, c)


@pytest.mark.parametrize("kwargs", [dict(observation="base"), dict(history=2)])
def test_the_asymmetric_critic_needs_the_privileged_observation_and_no_history(kwargs):
    with pytest.raises(ValueError, match="asymmetric_critic needs observation = 'privileged'"):
        TrainConfig(**{**ASYM, **kwargs})
