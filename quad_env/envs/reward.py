"""The step reward of the tracking task: a named function, its terms and its settings.

The reward is what RL users change first. :func:`step_reward` computes it term by term from the
tracking error, the action and :class:`RewardConfig` (packed by :func:`pack_config`), inside
the compiled observer of :mod:`quad_env.envs.task`; the envs return the terms in ``info`` as
``info["reward_tracking"]`` … (:data:`TERMS`), as MuJoCo's v5 environments do. Edit
:func:`step_reward` and :class:`RewardConfig` to change it; the v0 reward is pinned by the
regression tier.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from quad_env.jit import inline
from quad_env.layout import Field, Layout, enumeration
from quad_env.physics import ieee


@dataclass(frozen=True)
class RewardConfig:
    """r = (1 − w_f)·exp(−‖e_xyz‖/s) + w_f·exp(−‖e_xyz‖/s_f) − w_ψ|e_ψ| − w_a‖a‖².

    Minus a penalty on termination. The tracking terms lie in (0, 1]: the coarse one keeps a
    slope at metre-size errors (a clipped quadratic would go flat exactly where wind pushes the
    vehicle), the fine one rewards centimetre precision. The yaw and effort terms can make a
    step's reward slightly negative (≥ −0.35), far less than the termination penalty.
    """

    error_scale: float = 3.0
    """Position error s of the coarse exponential tracking term [m] (slope up to ≈ 10 m)."""
    fine_error_scale: float = 0.1
    """Position error s_f of the fine exponential tracking term [m]."""
    fine_weight: float = 0.5
    """Share w_f of the fine term [-]."""
    yaw_weight: float = 0.1
    """Weight w_ψ of |e_ψ| [1/rad]."""
    effort_weight: float = 0.01
    """Weight w_a of the squared action norm [-]."""
    action_rate_weight: float = 0.0
    """Weight w_Δ of the squared action change per control step ‖a_k − a_{k−1}‖² [-]
    (0: off, the v0 reward; a penalty on chattering residuals)."""
    termination_penalty: float = 10.0
    """Subtracted on a crash, excessive tilt or tracking error [-] (the limits:
    :class:`quad_env.envs.termination.TerminationConfig`)."""

    def __post_init__(self) -> None:
        for name in ("error_scale", "fine_error_scale"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"RewardConfig.{name} must be finite and > 0")
        if not 0.0 <= self.fine_weight <= 1.0:
            raise ValueError("RewardConfig.fine_weight must be in [0, 1]")
        for name in ("yaw_weight", "effort_weight", "termination_penalty",
                     "action_rate_weight"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"RewardConfig.{name} must be finite and >= 0")


TERMS = ("tracking", "yaw", "effort", "action_rate", "termination")
"""The reward's terms in order, each as added (penalties ≤ 0); ``info["reward_<term>"]``.

``tracking`` = (1 − w_f)·exp(−‖e_xyz‖/s) + w_f·exp(−‖e_xyz‖/s_f), ``yaw`` = −w_ψ|e_ψ|,
``effort`` = −w_a‖a‖², ``action_rate`` = −w_Δ‖a_k − a_{k−1}‖², ``termination`` = −penalty on
the step that terminates. Their sum, added in this order, is the reward bit for bit."""
TERM = enumeration("TERM", TERMS)
"""Index of each term in :data:`TERMS` (TERM.TRACKING …)."""
REWARD = Layout("C", tuple(Field(f.name, "-", f"RewardConfig.{f.name}")
                          for f in fields(RewardConfig)))
"""The packed :class:`RewardConfig` the compiled reward reads (:func:`pack_config`)."""
C = REWARD.index


def pack_config(reward: RewardConfig) -> np.ndarray:
    """The :data:`REWARD` vector of ``reward``."""
    return REWARD.pack(**{f.name: getattr(reward, f.name) for f in fields(RewardConfig)})


@inline
def step_reward(e, action, action_change, terminated, nonfinite, cfg, terms):
    """The reward of one step; its terms (:data:`TERMS`) into ``terms (5,)``.

    Args:
        e: tracking error ``(8,)`` (position [m], yaw [rad], then their rates).
        action: the step's action ``(4,)`` in [-1, 1].
        action_change: the action minus the previous step's ``(4,)``.
        terminated: whether the step ends the episode (crash, tilt, tracking error, NaN).
        nonfinite: whether the state is not finite (then only the termination term counts).
        cfg: :func:`pack_config`'s vector.
        terms: output ``(len(TERMS),)``.
    """
    for j in range(terms.shape[0]):
        terms[j] = 0.0
    if not nonfinite:
        dist = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        a2 = 0.0
        da2 = 0.0
        for j in range(4):
            a2 += action[j] * action[j]
            da2 += action_change[j] * action_change[j]
        w_fine = cfg[C.FINE_WEIGHT]
        terms[TERM.TRACKING] = ((1.0 - w_fine) * ieee.exp(-dist / cfg[C.ERROR_SCALE])
                             + w_fine * ieee.exp(-dist / cfg[C.FINE_ERROR_SCALE]))
        terms[TERM.YAW] = -(cfg[C.YAW_WEIGHT] * abs(e[3]))
        terms[TERM.EFFORT] = -(cfg[C.EFFORT_WEIGHT] * a2)
        if cfg[C.ACTION_RATE_WEIGHT] != 0.0:
            terms[TERM.ACTION_RATE] = -(cfg[C.ACTION_RATE_WEIGHT] * da2)
    if terminated:
        terms[TERM.TERMINATION] = -cfg[C.TERMINATION_PENALTY]
    total = 0.0
    for j in range(terms.shape[0]):
        total += terms[j]
    return total
