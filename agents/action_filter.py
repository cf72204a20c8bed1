"""A first-order low-pass filter on the residual: the learned compensator's own dynamics.

The policy's action ``a_k`` (clipped to [-1, 1]) reaches the env as
``y_k = y_{k−1} + α (a_k − y_{k−1})`` with ``α = 1 − exp(−Δt/τ)`` (the exact discretisation of
``τ ẏ + y = a`` with ``a`` held over the control period Δt). ``y`` starts at 0 with each
episode, as the env's previous action does, so in the ``full`` observation the filter state is
the ``prev_action`` entries. The training adapter and :class:`agents.policy.PPOCompensator` both
filter with :func:`filter_step`, so the policy is evaluated with the dynamics it was trained on.
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.physics import ieee


def filter_alpha(tau: float, dt: float) -> float:
    """Blend ``α`` of a filter with time constant ``tau`` [s] at control period ``dt`` [s].

    ``tau = 0`` is no filter (α = 1).

    Raises:
        ValueError: for a negative or non-finite ``tau`` or a non-positive ``dt``.
    """
    if not (isinstance(tau, int | float) and math.isfinite(tau) and tau >= 0):
        raise ValueError(f"action filter time constant {tau!r} is invalid; valid: finite >= 0 s "
                         "(0: no filter)")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"control period {dt!r} is invalid; valid: finite > 0 s")
    return 1.0 if tau == 0 else 1.0 - ieee.exp(-dt / tau)


def filter_step(state: np.ndarray, action: np.ndarray, alpha: float) -> np.ndarray:
    """Advance the filter ``state (n, 4)`` in place by one control step; returns it.

    ``action (n, 4)`` is clipped to [-1, 1] first, so the state stays inside the action box.
    """
    state += alpha * (np.clip(action, -1.0, 1.0) - state)
    return state
