"""Batched, paired evaluation of compensators (docs/evaluation.md).

Episode ``i`` of a run with seeds ``s`` is drawn exactly as ``env.reset(seed=s[i])`` draws it,
so every compensator meets the same episodes (common random numbers) and a single
``QuadFIBS-v0`` env can replay any of them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium.utils import seeding

from quad_env.dynamics import X, Y, Z
from quad_env.metrics import action_smoothness, episode_metrics, failure_aware_rmse
from quad_env.scenarios import Scenario, get_scenario
from quad_env.seeds import check_evaluation_seeds
from quad_env.task import (
    DEFAULT_ACTION_SCALE,
    T_NONFINITE,
    TERMINATION_REASONS,
    TrackingTask,
)


@dataclass
class Rollout:
    """Time series of a batch of episodes, samples at the end of each control period.

    Attributes:
        errors: e = q − q_ref for (x, y, z, ψ) ``(n, T, 4)`` [m, m, m, rad].
        valid: sample taken before the episode ended ``(n, T)``.
        compensation: physical compensation ``(n, T, 4)`` [N, N, N, N·m].
        saturation: fraction of physics steps with a rotor at its limit ``(n, T)``.
        code: termination code per episode ``(n,)`` (index into TERMINATION_REASONS).
        error_limit: the scenario's termination limit on the position error [m].
        position, reference: ``(n, T, 3)`` [m] when recorded, else None.
    """

    scenario: str
    compensator: str
    seeds: np.ndarray
    dt: float
    errors: np.ndarray
    valid: np.ndarray
    compensation: np.ndarray
    saturation: np.ndarray
    code: np.ndarray
    error_limit: float
    position: np.ndarray | None = None
    reference: np.ndarray | None = None
    deterministic: bool = False
    """The scenario holds no randomness (every seed is the same episode)."""
    action_scale: np.ndarray | None = None
    """Compensation at action ±1 ``(4,)`` (the env's), for action smoothness."""

    @property
    def time(self) -> np.ndarray:
        """Sample times ``(T,)`` [s]."""
        return (np.arange(self.errors.shape[1]) + 1) * self.dt

    @property
    def failed(self) -> np.ndarray:
        """Episode ended early (crash, non-finite state, tilt or divergence) ``(n,)``."""
        return self.code != 0

    @property
    def completed(self) -> np.ndarray:
        """Episode ran to its full length ``(n,)``; tracking metrics are compared on these."""
        return self.code == 0

    @property
    def reasons(self) -> list[str]:
        return [TERMINATION_REASONS[c] for c in self.code]

    def score(self, t_skip: float = 0.0) -> np.ndarray:
        """Failure-aware 3-D RMSE of every episode ``(n,)`` [m] (the headline score)."""
        return failure_aware_rmse(self.errors, self.dt, self.error_limit, self.valid, t_skip)

    def mean_score(self, t_skip: float = 0.0) -> float:
        """Mean failure-aware 3-D RMSE over all episodes [m]."""
        return float(self.score(t_skip).mean())

    def smoothness(self) -> dict[str, np.ndarray]:
        """Per-episode action smoothness (:func:`quad_env.metrics.action_smoothness`)."""
        if self.action_scale is None:
            raise ValueError("this rollout has no action_scale: smoothness is in action units")
        return action_smoothness(self.compensation, self.action_scale, self.dt, self.valid)

    def metrics(self, t_skip: float = 0.0) -> dict[str, np.ndarray]:
        """Per-episode metrics, the failure-aware ``score_3d`` and ``crashed`` (1.0: failed).

        See :func:`quad_env.metrics.episode_metrics` and :func:`failure_aware_rmse`.
        """
        m = episode_metrics(self.errors, self.dt, valid=self.valid,
                            compensation=self.compensation, saturation=self.saturation,
                            t_skip=t_skip)
        m["score_3d"] = self.score(t_skip)
        m["crashed"] = self.failed.astype(np.float64)
        return m


def rollout(
    compensator: Callable[[np.ndarray], np.ndarray],
    scenario: str | Scenario,
    seeds: Sequence[int],
    *,
    name: str | None = None,
    observation: str | None = None,
    action_scale=None,
    record: bool = False,
    batch_size: int = 512,
    progress: Callable[[int], None] | None = None,
    **task_kwargs,
) -> Rollout:
    """Run ``compensator`` on the episodes ``seeds`` of ``scenario``; returns a :class:`Rollout`.

    The observation mode is the argument, else the compensator's ``observation``, else
    ``full``. The action scale belongs to the env (default :data:`DEFAULT_ACTION_SCALE`) and
    flows down: a compensator built for another scale is an error, not a silent rescale.
    ``progress`` is
    called after every control step with the (fractional) number of episodes it completed.
    """
    scen = get_scenario(scenario)
    seeds = np.asarray(list(seeds), dtype=np.int64)
    if seeds.size < 1:
        raise ValueError("need at least one seed (episodes >= 1)")
    check_evaluation_seeds(seeds)
    if observation is None:
        observation = getattr(compensator, "observation", "full")
    if action_scale is None:
        action_scale = DEFAULT_ACTION_SCALE
    own = getattr(compensator, "action_scale", None)
    if own is not None and not np.allclose(np.asarray(own, dtype=np.float64), action_scale):
        raise ValueError(
            f"compensator {getattr(compensator, 'name', type(compensator).__name__)!r} was built "
            f"for action scale {np.asarray(own).tolist()}, the env uses {list(action_scale)}; "
            "build it for the env's scale or pass action_scale to match"
        )
    parts = []
    for start in range(0, seeds.size, batch_size):
        chunk = seeds[start:start + batch_size]
        parts.append(_rollout_batch(compensator, scen, chunk, observation, action_scale, record,
                                    task_kwargs, progress))
    cat = {k: np.concatenate([p[k] for p in parts]) if parts[0][k] is not None else None
           for k in parts[0] if k != "dt"}
    return Rollout(
        scenario=scen.name,
        compensator=name or getattr(compensator, "name", type(compensator).__name__),
        seeds=seeds,
        dt=parts[0]["dt"],
        error_limit=scen.max_error,
        deterministic=scen.deterministic,
        action_scale=np.asarray(action_scale, dtype=np.float64),
        **cat,
    )


def _rollout_batch(compensator, scen, seeds, observation, action_scale, record, task_kwargs,
                   progress):
    n = seeds.size
    task = TrackingTask(n, scen, observation, action_scale, **task_kwargs)
    rngs = [seeding.np_random(int(s))[0] for s in seeds]
    task.reset_rows(np.arange(n), [task.sample(rng) for rng in rngs])
    rows = np.arange(n)
    steps = task.max_episode_steps
    errors = np.zeros((n, steps, 4))
    valid = np.zeros((n, steps), dtype=bool)
    comp = np.zeros((n, steps, 4))
    sat = np.zeros((n, steps))
    position = np.zeros((n, steps, 3)) if record else None
    reference = np.zeros((n, steps, 3)) if record else None
    alive = np.ones(n, dtype=bool)
    code = np.zeros(n, dtype=np.int64)
    if hasattr(compensator, "reset"):
        compensator.reset()
    for k in range(steps):
        obs = task.noisy_obs(rows, rngs).astype(np.float32)
        action = compensator(obs)
        task.step(action)
        errors[:, k] = task.error[:, :4]
        # A non-finite state is never a sample: its error would poison every metric.
        valid[:, k] = alive & (task.code != T_NONFINITE)
        comp[:, k] = task.prev_action * task.action_scale
        sat[:, k] = task.loop.saturation
        if record:
            s = task.loop.state
            position[:, k] = s[:, [X, Y, Z]]
            reference[:, k] = position[:, k] - task.error[:, :3]
        ended = alive & task.terminated
        code[ended] = task.code[ended]
        alive &= ~task.terminated
        if progress is not None:
            progress(n / steps if alive.any() else n * (steps - k) / steps)
        if not alive.any():
            break
    return dict(errors=errors, valid=valid, compensation=comp, saturation=sat, code=code,
                position=position, reference=reference, dt=task.dt)
