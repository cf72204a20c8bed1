"""The L1 augmentation: its known behaviour, and that it flies as the observer with
τ = 1/ω_c and share e^{−aT} (the predictor discretised exactly over each period)."""

import math

import numpy as np
import pytest

from baselines.dob import DisturbanceObserver
from baselines.l1 import L1Augmentation, default_l1, equivalent_observer_gains
from quad_env.envs.observation import OBS_INDEX
from quad_env.envs.observer import NominalModel
from quad_env.physics.params import DEFAULT_PARAMS
from quad_env.runs.rollout import rollout_many

SCALE = (5.0, 5.0, 5.0, 0.1)


def _fly_point_mass(l1, sigma, steps, noise=0.0, seed=0):
    """x only: m v̇ = u + σ(t); the observation holds ė = v (a hover reference) and the
    rotor force applied over the last period. Returns u [N] and ṽ [m/s] per step."""
    m, g, t = l1.model.mass, l1.model.gravity, l1.model.control_period
    rng = np.random.default_rng(seed)
    v, u, us, errs = 0.0, 0.0, [], []
    for k in range(steps):
        obs = np.zeros((1, 28))
        obs[0, OBS_INDEX["de_x"]] = v + noise * rng.standard_normal()
        obs[0, OBS_INDEX["rotor_force_x"]] = u
        obs[0, OBS_INDEX["rotor_force_z"]] = m * g
        u = float(l1(obs)[0, 0]) * SCALE[0]
        v += t * (u + sigma(k * t)) / m
        us.append(u)
        errs.append(l1.prediction_error[0, 0])
    return np.array(us), np.array(errs)


def _l1(period=0.02, a=(1.0, 1.0), bandwidth=(5.0, 20.0)):
    return L1Augmentation(SCALE, NominalModel.of(DEFAULT_PARAMS.vehicle, period), a, bandwidth)


def test_a_constant_force_is_cancelled_up_to_the_share_e_to_the_minus_aT():
    for a in (1.0, 10.0):
        l1 = _l1(a=(a, a))
        u, _ = _fly_point_mass(l1, lambda t: 2.0, 600)
        # to the float32 action's resolution (5 N × 2**-24)
        assert u[-1] == pytest.approx(-2.0 * math.exp(-a * 0.02), abs=1e-6)


def test_the_prediction_error_is_bounded_and_shrinks_with_the_period():
    worst = {}
    for period in (0.02, 0.005):
        _, err = _fly_point_mass(_l1(period), lambda t: 2.0 * math.sin(t), int(10 / period))
        worst[period] = np.abs(err).max()
    assert worst[0.02] < 0.05 and worst[0.005] < 0.5 * worst[0.02], worst


def test_a_wider_filter_tracks_faster_and_passes_more_noise():
    rise, spread = {}, {}
    for w in (5.0, 20.0):
        u, _ = _fly_point_mass(_l1(bandwidth=(w, w)), lambda t: 2.0, 200)
        rise[w] = int(np.argmax(u < -0.63 * 2.0 * math.exp(-0.02)))
        noisy, _ = _fly_point_mass(_l1(bandwidth=(w, w)), lambda t: 0.0, 500, noise=0.01)
        spread[w] = noisy[100:].std()
    assert rise[20.0] < rise[5.0] and spread[20.0] > 1.5 * spread[5.0], (rise, spread)


def test_l1_flies_as_the_observer_with_its_equivalent_gains():
    l1 = default_l1()
    twin = DisturbanceObserver(action_scale=SCALE, gains=equivalent_observer_gains(l1),
                               model=l1.model)
    out = rollout_many({"l1": l1, "twin": twin}, "train-air", range(2_000_000, 2_000_006))
    np.testing.assert_allclose(out["l1"].compensation, out["twin"].compensation, rtol=0,
                               atol=1e-6)
    assert np.abs(out["l1"].compensation[..., :3]).max() > 0.1  # it does compensate


def test_bad_parameters_are_one_clear_error():
    for bad in ((0.0, 1.0), (1.0, math.inf), (1.0,)):
        with pytest.raises(ValueError, match=r"L1Augmentation.a = .* valid: two finite"):
            _l1(a=bad)
