"""Learning the basis: it recovers a known synthetic field; logging; the shipped basis."""

from __future__ import annotations

import numpy as np
import pytest

from agents.basis import SHIPPED, Logged, collect, shipped_basis, split_error, train_basis
from baselines.adaptive import CONSTANT, FEATURES, Basis
from baselines.compensator import Compensator
from quad_env.envs.observation import OBS_IMU, OBS_INDEX


def synthetic(episodes, seed, steps=192):
    """Episodes whose force is a_e·g(x) + b_e with per-episode a_e, b_e and a known g."""
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(0, 0.15, (episodes, steps, len(FEATURES))), axis=1)
    obs = np.zeros((episodes, steps, OBS_IMU))
    obs[..., [OBS_INDEX[f] for f in FEATURES]] = x
    field = np.tanh(2.0 * x[..., 0]) * np.cos(x[..., 1])
    a = rng.normal(0, 1, (episodes, 1, 3))
    b = rng.normal(0, 1, (episodes, 1, 3))
    labels = a * field[..., None] + b
    return Logged(obs.astype(np.float32), labels.astype(np.float32),
                  np.ones((episodes, steps), dtype=bool)), field


def test_the_basis_recovers_a_known_synthetic_disturbance_field():
    train, _ = synthetic(96, 0)
    held, field = synthetic(32, 1)
    basis = train_basis(train, seed=0, size=2, hidden=32, iterations=800, window=32)
    learned, constant = split_error(basis, held, window=32), split_error(CONSTANT, held,
                                                                         window=32)
    assert learned < 0.15 * constant, (learned, constant)
    # Its one learned function is the field, up to scale and offset.
    phi = basis.of_features(held.columns(FEATURES).astype(np.float64))[..., 0].ravel()
    assert abs(np.corrcoef(phi, field.ravel())[0, 1]) > 0.95


def test_training_refuses_what_it_cannot_learn():
    train, _ = synthetic(4, 0, steps=16)
    with pytest.raises(ValueError, match="no window of 64"):
        train_basis(train, iterations=1)
    with pytest.raises(ValueError, match="size = 1"):
        train_basis(train, size=1)


def test_logged_disturbance_is_finite_and_masked_to_flight():
    data = collect("train-air", [2_000_000, 2_000_001])
    assert data.obs.shape[2] == OBS_IMU and data.labels.shape[2] == 3
    assert data.valid[:, 1:].mean() > 0.9 and not data.valid[:, 0].any()
    assert np.isfinite(data.labels[data.valid]).all()


def test_the_shipped_basis_records_how_it_was_chosen_and_flies():
    basis = Basis.load(SHIPPED)
    assert {"seed", "iterations", "samples", "flight"} <= set(basis.meta)
    comp = shipped_basis()
    assert isinstance(comp, Compensator) and comp.observation == "imu"
    assert comp(np.zeros((2, 31))).shape == (2, 4)
