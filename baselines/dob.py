"""A disturbance observer (DOB) in the compensation slot (docs/model.md, Disturbance observer).

The observer itself — its model, gains and compiled update — is :mod:`quad_env.envs.observer`
(the env also runs it inside the loop, as the base of a residual); this is the compensator
that fills the slot with it. It needs nothing the learned residual cannot have: the
``extended`` observation is offered to every contender.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from baselines.compensator import ACTION_DIM, observation_rows, resolve_action_scale
from quad_env.envs.observer import (
    DEFAULT_DOB_GAINS,
    MODEL,
    SOURCES,
    DOBGains,
    NominalModel,
    ObserverState,
)
from quad_env.physics import ieee

__all__ = ["DEFAULT_DOB_GAINS", "MODEL", "DOBGains", "DisturbanceObserver", "NominalModel",
           "default_observer"]


def _model_of_env(env: Any) -> NominalModel | None:
    base = getattr(env, "unwrapped", env)
    task = getattr(base, "task", None)
    params = getattr(task, "params", None)
    dt = getattr(task, "dt", None)
    if params is None or dt is None:
        return None
    return NominalModel.of(params.vehicle, dt)


class DisturbanceObserver:
    """A disturbance observer as a :class:`~baselines.compensator.Compensator`.

    Reads the ``extended`` observation (28 entries; ``observation`` attribute) — the ``imu``
    observation (31) with ``source="accelerometer"`` — and keeps one estimate per row between
    calls: call :meth:`reset` at the start of every batch of episodes
    (``quad_env.runs.rollout.rollout`` does). The first call of an episode returns 0.

    Args:
        env_or_scale: An env with ``action_scale`` (its nominal model is read from it too), or
            the action scale itself.
        gains: The observer's gains (default :data:`DEFAULT_DOB_GAINS`).
        model: The nominal model; required unless ``env_or_scale`` is an env.
        action_scale: Explicit scale (4,) [N, N, N, N·m], instead of ``env_or_scale``.
        source: the force sample's source: ``"velocity"`` (the differenced velocity; name
            ``dob``) or ``"accelerometer"`` (the observer's filter on the accelerometer; name
            ``dob-imu``), :data:`quad_env.envs.observer.SOURCES`.

    Raises:
        ValueError: for a missing or invalid scale, model or source.
        TypeError: if ``gains`` is not a :class:`DOBGains`.
    """


    def __init__(
        self,
        env_or_scale: Any = None,
        gains: DOBGains | None = None,
        *,
        model: NominalModel | None = None,
        action_scale: Sequence[float] | np.ndarray | None = None,
        source: str = "velocity",
    ) -> None:
        if source not in SOURCES:
            raise ValueError(f"observer source {source!r} is unknown; valid: "
                             f"{', '.join(SOURCES)}")
        self.source = source
        self.name = SOURCES[source].contender
        self.observation = SOURCES[source].observation
        self._width = SOURCES[source].width
        gains = DEFAULT_DOB_GAINS if gains is None else gains
        if not isinstance(gains, DOBGains):
            raise TypeError(f"gains must be a DOBGains; got {type(gains).__name__}")
        if env_or_scale is None and action_scale is None:
            raise ValueError(
                "DisturbanceObserver needs the physical action scale: pass an env with "
                "`action_scale` or action_scale=(ΔFx, ΔFy, ΔFz [N], ΔMψ [N·m])"
            )
        if env_or_scale is not None and action_scale is not None:
            raise ValueError("pass either env_or_scale or action_scale, not both")
        scale = resolve_action_scale(env_or_scale if action_scale is None else action_scale)
        scale = scale.copy()
        scale.flags.writeable = False
        if model is None and env_or_scale is not None:
            model = _model_of_env(env_or_scale)
        if not isinstance(model, NominalModel):
            raise ValueError(
                "DisturbanceObserver needs the nominal model: pass a QuadFIBS env or "
                "model=NominalModel.of(params.vehicle, control_period)"
            )
        self.gains = gains
        self.model = model
        self.action_scale = scale
        self._state: ObserverState | None = None

    def filter_weight(self, tau: float) -> float:
        """α = 1 − e^{−Δt/τ} of the first-order filter with time constant ``tau`` [s]."""
        return -ieee.expm1(-self.model.control_period / tau)

    def noise_gain(self, tau: float) -> float:
        """σ(d̂) / σ(ė) of a force estimate under white noise on ė [N per m/s].

        The raw sample differences ė, so its noise is m/Δt·(n_k − n_k−1); through the filter
        y_k = (1 − α) y_k−1 + α w_k the variance is (m/Δt)² σ² α² · 2/(2 − α).

        Raises:
            ValueError: for the accelerometer source, whose sample differences nothing.
        """
        if self.source != "velocity":
            raise ValueError("noise_gain models the velocity source's differenced ė; this "
                             f"observer's source is {self.source!r}")
        a = self.filter_weight(tau)
        return self.model.mass / self.model.control_period * a * math.sqrt(2.0 / (2.0 - a))

    @property
    def estimate(self) -> np.ndarray | None:
        """The current estimates ``(n, 4)``: d̂ (x, y, z) [N, world, z up], d̂_ψ [N·m]."""
        return None if self._state is None else self._state.estimate.copy()

    def reset(self) -> None:
        """Start new episodes: estimates and memory cleared (the batch size may change)."""
        self._state = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions for ``extended`` (or, from the accelerometer, ``imu``) observations.

        Args:
            obs: ``(n, 28)`` or ``(28,)`` in physical units (``observation="extended"``);
                ``(n, 31)`` or ``(31,)`` from the accelerometer (``observation="imu"``).

        Returns:
            float32 actions in [−1, 1], shaped ``(n, 4)`` or ``(4,)``.

        Raises:
            ValueError: for a wrong shape, NaN/inf entries, or a batch size that changed
                without :meth:`reset`.
        """
        arr, single = observation_rows(obs, self._width, "DisturbanceObserver",
                                       self.observation)
        n = arr.shape[0]
        if self._state is None:
            self._state = ObserverState(n, self.model, self.gains, self.action_scale,
                                        self.source)
        elif self._state.count.shape[0] != n:
            raise ValueError(
                f"DisturbanceObserver got {n} observation row(s) after "
                f"{self._state.count.shape[0]}; call reset() before a new batch"
            )
        out = np.empty((n, ACTION_DIM))
        bad = self._state.update(arr, out)
        if bad >= 0:
            raise ValueError(f"observations contain NaN or infinite values (row {bad})")
        action = out.astype(np.float32)
        return action[0] if single else action


def default_observer(action_scale: Sequence[float] | np.ndarray | None = None,
                     gains: DOBGains | None = None,
                     source: str = "velocity") -> DisturbanceObserver:
    """The observer on the IBS's nominal model at the default control period.

    ``action_scale`` defaults to the env's (:data:`quad_env.envs.task.DEFAULT_ACTION_SCALE`);
    ``source="accelerometer"`` is ``dob-imu``.
    """
    from quad_env.control.simulator import Rates
    from quad_env.envs.task import DEFAULT_ACTION_SCALE
    from quad_env.physics.params import DEFAULT_PARAMS

    model = NominalModel.of(DEFAULT_PARAMS.vehicle, Rates().control_dt)
    scale = DEFAULT_ACTION_SCALE if action_scale is None else action_scale
    return DisturbanceObserver(action_scale=scale, gains=gains, model=model, source=source)
