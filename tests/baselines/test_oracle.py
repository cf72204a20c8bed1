"""The oracle's disturbance against the design model's closed form, and the oracle in flight."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from agents.contenders import REGISTRY, lists
from baselines import ZeroCompensator
from baselines.dob import default_observer
from baselines.oracle import OracleCompensator
from experiments.compensators import is_privileged
from experiments.evaluation import report
from quad_env.envs.observation import OB, OBS_ORACLE, OBSERVATION_MODES
from quad_env.envs.privileged import fill_privileged, fill_true_disturbance
from quad_env.envs.task import DEFAULT_ACTION_SCALE
from quad_env.episodes.scenarios import Scenario
from quad_env.physics import turbulence
from quad_env.physics.disturbance import pack_disturbance, turbulence_coef
from quad_env.physics.dynamics import STATE_SIZE, S, rotation_row
from quad_env.physics.params import DESIGN_PARAMS, N, P, pack_nominal, pack_plant
from quad_env.runs.rollout import rollout

N_ROWS = 6


def _disturbance(state, plant, wind, mass_scale=1.0, u_applied=None):
    """``fill_true_disturbance`` of ``N_ROWS`` design-model vehicles in a constant wind.

    Without ``u_applied`` at an episode's start (step 0: U from the rotor speeds), else one
    step in, with the IBS's last applied command ``u_applied (n, 4)``.
    """
    n = state.shape[0]
    zeros = np.zeros((n, 3, 4))
    dist = pack_disturbance(wind=wind, wind_on=np.zeros(n), wind_off=np.full(n, np.inf),
                            gust_amplitude=zeros, gust_frequency=zeros, gust_phase=zeros,
                            mass_time=np.zeros(n), mass_scale=np.full(n, mass_scale),
                            inertia_scale=np.ones(n))
    obs = np.zeros((n, OBS_ORACLE))
    rows, code = np.arange(n, dtype=np.int64), np.zeros(n, np.int64)
    step = np.zeros(n, np.int64) if u_applied is None else np.ones(n, np.int64)
    fill_privileged(rows, obs, np.zeros((n, 8)), code, dist, turbulence_coef(dist, 0.02),
                    np.zeros((n, turbulence.STATE_SIZE)), plant, step, 0.002)
    fill_true_disturbance(rows, obs, state, code, plant, pack_nominal(DESIGN_PARAMS),
                          np.zeros((n, 4)) if u_applied is None else u_applied, step)
    return obs[:, OB.TRUE_DISTURBANCE:OB.TRUE_DISTURBANCE + 4]


def _states(rng):
    x = np.zeros((N_ROWS, STATE_SIZE))
    x[:, S.Z] = 5.0
    for angle, rate in ((S.PHI, S.DPHI), (S.THETA, S.DTHETA), (S.PSI, S.DPSI)):
        x[:, angle] = rng.uniform(-0.3, 0.3, N_ROWS)
        x[:, rate] = rng.uniform(-1.0, 1.0, N_ROWS)
    x[:, S.OMEGA:S.OMEGA + 4] = rng.uniform(200.0, 260.0, (N_ROWS, 4))
    return x


def _nominal_force(x):
    nom = pack_nominal(DESIGN_PARAMS)
    w2 = x[:, S.OMEGA:S.OMEGA + 4] ** 2
    u1 = nom[N.B] * w2.sum(axis=1)
    u4 = nom[N.D] * (-w2[:, 0] + w2[:, 1] - w2[:, 2] + w2[:, 3])
    ez = np.empty((x.shape[0], 3))
    r = np.empty((3, 3))
    for k in range(x.shape[0]):
        rotation_row(x[k, S.PHI], x[k, S.THETA], x[k, S.PSI], r)
        ez[k] = r[:, 2]
    return u1[:, None] * ez, u4


def test_on_the_design_model_the_disturbance_is_the_wind_itself():
    rng = np.random.default_rng(3)
    x = _states(rng)
    wind = rng.uniform(-4.0, 4.0, (N_ROWS, 3))
    plant = np.tile(pack_plant(DESIGN_PARAMS), (N_ROWS, 1))
    d = _disturbance(x, plant, wind)
    np.testing.assert_allclose(d[:, :3], wind, atol=1e-9)
    np.testing.assert_allclose(d[:, 3], 0.0, atol=1e-9)
    # One step in, U is the IBS's applied (clipped) command: what the rotors give beyond it
    # (their lag behind it) is part of the disturbance.
    rotor, u4 = _nominal_force(x)
    u1 = np.linalg.norm(rotor, axis=1)
    applied = np.stack([0.9 * u1, np.zeros(N_ROWS), np.zeros(N_ROWS), u4], axis=1)
    d = _disturbance(x, plant, wind, u_applied=applied)
    np.testing.assert_allclose(d[:, :3], wind + 0.1 * rotor, atol=1e-8)
    np.testing.assert_allclose(d[:, 3], 0.0, atol=1e-9)


def test_coefficient_errors_and_a_payload_enter_as_the_closed_form_says():
    rng = np.random.default_rng(4)
    x = _states(rng)
    wind = rng.uniform(-4.0, 4.0, (N_ROWS, 3))
    plant = np.tile(pack_plant(DESIGN_PARAMS), (N_ROWS, 1))
    plant[:, P.THRUST_SCALE] = 0.9
    plant[:, P.TORQUE_SCALE] = 1.2
    rotor, u4 = _nominal_force(x)
    d = _disturbance(x, plant, wind)
    np.testing.assert_allclose(d[:, :3], wind + (0.9 - 1.0) * rotor, atol=1e-8)
    np.testing.assert_allclose(d[:, 3], (1.2 - 1.0) * u4, rtol=1e-9, atol=1e-12)
    plant[:, P.THRUST_SCALE] = plant[:, P.TORQUE_SCALE] = 1.0
    d = _disturbance(x, plant, wind, mass_scale=1.25)  # m a = (rotor + wind)/1.25 − m g
    np.testing.assert_allclose(d[:, :3], (rotor + wind) / 1.25 - rotor, atol=1e-8)


HOVER = Scenario("oracle-hover", duration=4.0, trajectories=("hover", "circle"),
                 wind=(3.0, -2.0, 1.0), thrust_scale=(0.95, 0.95), mass_scale=(1.1, 1.1),
                 mass_time=(1.0, 1.0))


def test_the_oracle_tracks_better_than_the_observer_and_bare_ibs():
    seeds = list(range(6))
    scale = DEFAULT_ACTION_SCALE
    score = {c.name: float(rollout(c, HOVER, seeds).score().mean())
             for c in (ZeroCompensator(), default_observer(scale), OracleCompensator(scale))}
    assert score["oracle"] < 0.6 * score["dob"] < 0.6 * score["zero"]


def test_the_oracle_is_privileged_everywhere_and_never_a_best():
    assert OBSERVATION_MODES["oracle"] == OBS_ORACLE == OBSERVATION_MODES["privileged"] + 4
    entry = REGISTRY["oracle"]
    assert entry.privileged and not entry.default and is_privileged("oracle")
    assert "oracle" in lists().privileged and "oracle" not in lists().hand_designed_defaults
    recs = [dict(compensator=c, scenario="train", score_3d_mean=v, success_rate=1.0,
                 episodes=8, deterministic=False)
            for c, v in (("zero", 1.0), ("dob", 0.5), ("oracle", 0.1))]
    assert [r["compensator"] for r in report._candidates(recs)] == ["zero", "dob"]
    with pytest.raises(ValueError):
        OracleCompensator(scale := DEFAULT_ACTION_SCALE)(np.zeros((2, OBS_ORACLE - 1)))
    obs = np.zeros((2, OBS_ORACLE))
    obs[:, OB.TRUE_DISTURBANCE:OB.TRUE_DISTURBANCE + 4] = [[2.5, -10.0, 0.0, 0.05]] * 2
    np.testing.assert_allclose(OracleCompensator(scale)(obs)[0],
                               [-2.5 / scale[0], 1.0, 0.0, -0.05 / scale[3]], rtol=1e-6)
    assert dataclasses.is_dataclass(entry)
