"""An L1 adaptive augmentation of the translational dynamics in the compensation slot.

The piecewise-constant L1 scheme (Hovakimyan & Cao 2010; L1Quad, Wu et al. 2023), per axis,
with a > 0, the adaptation period T (the control period) and the filter bandwidth ω_c:

* state predictor: m dv̂/dt = F + σ̂ − m g e_z − m a (v̂ − v), F the applied rotor force;
* adaptation: with ṽ = v̂ − v at each period, σ̂ = −m · a e^{−aT} / (1 − e^{−aT}) · ṽ;
* control: u = −C(s) σ̂, C(s) = ω_c / (s + ω_c), the slot's force ΔF = u.

The velocity is not observed whole (only the tracking error's rate and the reference's
acceleration, as for the observer), so the predictor is propagated on the error ṽ itself,
exactly over each period with the period's mean force: ṽ_k = e^{−aT} ṽ_{k−1} +
Φ (σ̂_{k−1} − d_k)/m, Φ = (1 − e^{−aT})/a, with d_k the force the nominal model missed over
the period — the disturbance observer's raw sample (:mod:`quad_env.envs.observer`, its
velocity source, read here through a :class:`~baselines.dob.DisturbanceObserver` whose filter
passes every sample). Substituting the adaptation law gives σ̂_k = e^{−aT} d_k: **with the
predictor discretised exactly, this L1 augmentation is the disturbance observer with
time constant τ = 1/ω_c and cancellation share k = e^{−aT}** (tested to round-off in
``tests/baselines/test_l1.py``), without the observer's thrust floor and with the yaw channel
off. The tuned observer's search (τ ∈ [0.04, 2] s, k ∈ [0, 1.5]) therefore spans it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from baselines.compensator import ACTION_DIM, observation_rows, resolve_action_scale
from baselines.dob import DisturbanceObserver
from quad_env.envs.observation import OBS_EXTENDED
from quad_env.envs.observer import DOBGains, NominalModel
from quad_env.physics import ieee, portable

PASS_EVERY_SAMPLE = DOBGains(tau_xy=1e-5, tau_z=1e-5, tau_psi=1e-5, thrust_floor=0.0)
"""The observer as a raw-sample source: e^{−Δt/τ} underflows, so each estimate is the sample."""


class L1Augmentation:
    """The L1 augmentation as a :class:`~baselines.compensator.Compensator` (x, y, z forces).

    Reads the ``extended`` observation; keeps ṽ, σ̂ and u per row between calls (call
    :meth:`reset` at the start of every batch). The yaw channel stays 0.

    Args:
        action_scale: the slot's scale (4,) [N, N, N, N·m].
        model: the nominal model and control period T.
        a: the predictor's pole a [1/s], per channel group (xy, z).
        bandwidth: the filter's ω_c [rad/s], per channel group (xy, z).

    Raises:
        ValueError: for a non-positive or non-finite a or ω_c, or a bad scale.
    """

    observation = "extended"

    def __init__(self, action_scale: Any, model: NominalModel,
                 a: Sequence[float] = (1.0, 1.0), bandwidth: Sequence[float] = (5.0, 20.0),
                 name: str = "l1") -> None:
        self.a = self._positive("a", a)
        self.bandwidth = self._positive("bandwidth", bandwidth)
        self.model, self.name = model, name
        self.action_scale = resolve_action_scale(action_scale)
        self._samples = DisturbanceObserver(action_scale=self.action_scale,
                                            gains=PASS_EVERY_SAMPLE, model=model)
        t = model.control_period
        per_axis = np.array([0, 0, 1])  # x, y from the xy group, z from the z group
        a3, w3 = self.a[per_axis], self.bandwidth[per_axis]
        self._decay = portable.exp(-a3 * t)
        self._phi = -portable.expm1(-a3 * t) / a3
        self._beta = -portable.expm1(-w3 * t)
        self._state: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @staticmethod
    def _positive(what: str, values: Sequence[float]) -> np.ndarray:
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (2,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(f"L1Augmentation.{what} = {values!r} is invalid; valid: two "
                             "finite values > 0, for the (xy, z) channels")
        return arr

    @property
    def prediction_error(self) -> np.ndarray | None:
        """ṽ = v̂ − v of every row ``(n, 3)`` [m/s] (None before the first call)."""
        return None if self._state is None else self._state[0].copy()

    @property
    def estimate(self) -> np.ndarray | None:
        """σ̂ of every row ``(n, 3)`` [N, world frame, z up] (None before the first call)."""
        return None if self._state is None else self._state[1].copy()

    def reset(self) -> None:
        self._samples.reset()
        self._state = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        arr, single = observation_rows(obs, OBS_EXTENDED, "L1Augmentation", self.observation)
        self._samples(arr)  # raises for NaN/inf or a batch size that changed without reset
        d = self._samples.estimate[:, :3]
        if self._state is None:
            n = arr.shape[0]
            self._state = (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)))
        v_err, sigma, u = self._state
        m = self.model.mass
        v_err = self._decay * v_err + self._phi * (sigma - d) / m
        sigma = -m * self._decay * v_err / self._phi
        u = u + self._beta * (-sigma - u)
        self._state = (v_err, sigma, u)
        action = np.zeros((arr.shape[0], ACTION_DIM))
        action[:, :3] = np.clip(u / self.action_scale[:3], -1.0, 1.0)
        action = action.astype(np.float32)
        return action[0] if single else action


def default_l1(action_scale=None, a: Sequence[float] = (1.0, 1.0),
               bandwidth: Sequence[float] = (5.0, 20.0)) -> L1Augmentation:
    """The L1 augmentation on the IBS's nominal model at the default control period.

    Its defaults are ours: ω_c of the observer's bandwidths (τ_xy = 0.2 s, τ_z = 0.05 s) and
    a = 1/s (k = e^{−aT} = 0.98), before any tuning.
    """
    from quad_env.control.simulator import Rates
    from quad_env.envs.task import DEFAULT_ACTION_SCALE
    from quad_env.physics.params import DEFAULT_PARAMS

    model = NominalModel.of(DEFAULT_PARAMS.vehicle, Rates().control_dt)
    return L1Augmentation(DEFAULT_ACTION_SCALE if action_scale is None else action_scale,
                          model, a, bandwidth)


def equivalent_observer_gains(l1: L1Augmentation) -> DOBGains:
    """The observer gains that fly as ``l1`` does: τ = 1/ω_c, k = e^{−aT}, ψ off, no floor."""
    t = l1.model.control_period
    (axy, az), (wxy, wz) = l1.a, l1.bandwidth
    return DOBGains(tau_xy=1.0 / wxy, tau_z=1.0 / wz, gain_xy=ieee.exp(-axy * t),
                    gain_z=ieee.exp(-az * t), gain_psi=0.0, thrust_floor=0.0)
