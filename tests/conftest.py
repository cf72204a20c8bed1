"""Shared fixtures: one tiny PPO training run, reused by the agents and CLI tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# OpenMP threads (numba's parallel kernels) that wait at a barrier sleep instead of spinning.
# Spinning costs nothing on idle cores; with the tests in two xdist workers (and Ray trials)
# on two cores, a spinning thread holds the core its partner needs, and a parallel rollout
# took 10-20 times as long. Set before numba or torch loads libgomp; results are unchanged.
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

TINY_TRAIN = dict(total_timesteps=1024, n_envs=4, n_steps=128, batch_size=128, n_epochs=1,
                  checkpoint_every=512, eval_episodes=1, scenario="hover", progress=False)
"""Two PPO updates on the 10 s hover scenario: seconds, not minutes."""


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """Folder of a finished 1024-step training run (do not modify; copy it first)."""
    from agents.train import TrainConfig, train

    out = tmp_path_factory.mktemp("tiny_run")
    train(TrainConfig(**TINY_TRAIN), out)
    return out
