"""Batched, paired evaluation of compensators (docs/evaluation.md).

Episode ``i`` of a run with seeds ``s`` is drawn exactly as ``env.reset(seed=s[i])`` draws it,
so every compensator meets the same episodes (common random numbers) and a single
``QuadFIBS-v0`` env can replay any of them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from quad_env.envs.task import (
    DEFAULT_ACTION_SCALE,
    END,
    OBSERVATION_MODES,
    TERMINATION_REASONS,
    ObserverBase,
    TrackingTask,
)
from quad_env.episodes.scenarios import Scenario, get_scenario
from quad_env.episodes.seeds import check_evaluation_seeds
from quad_env.physics.dynamics import S
from quad_env.runs.metrics import action_smoothness, episode_metrics, failure_aware_rmse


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
    def success_rate(self) -> float:
        """Share of the episodes that ran to their end (a float in [0, 1])."""
        return float(self.completed.mean())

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
        """Per-episode action smoothness (:func:`quad_env.runs.metrics.action_smoothness`)."""
        if self.action_scale is None:
            raise ValueError("this rollout has no action_scale: smoothness is in action units")
        return action_smoothness(self.compensation, self.action_scale, self.dt, self.valid)

    def metrics(self, t_skip: float = 0.0) -> dict[str, np.ndarray]:
        """Per-episode metrics, the failure-aware ``score_3d`` and ``crashed`` (1.0: failed).

        See :func:`quad_env.runs.metrics.episode_metrics` and :func:`failure_aware_rmse`.
        """
        m = episode_metrics(self.errors, self.dt, valid=self.valid,
                            compensation=self.compensation, saturation=self.saturation,
                            t_skip=t_skip)
        m["score_3d"] = self.score(t_skip)
        m["crashed"] = self.failed.astype(np.float64)
        return m


def _check_scale(compensator, action_scale) -> None:
    own = getattr(compensator, "action_scale", None)
    if own is not None and not np.allclose(np.asarray(own, dtype=np.float64), action_scale):
        raise ValueError(
            f"compensator {getattr(compensator, 'name', type(compensator).__name__)!r} was built "
            f"for action scale {np.asarray(own).tolist()}, the env uses {list(action_scale)}; "
            "build it for the env's scale or pass action_scale to match"
        )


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
    if observation is None:
        observation = getattr(compensator, "observation", "full")
    label = name or getattr(compensator, "name", type(compensator).__name__)
    return rollout_many({label: (compensator, observation)}, scenario, seeds,
                        action_scale=action_scale, record=record, batch_size=batch_size,
                        progress=progress, **task_kwargs)[label]


def rollout_many(
    compensators: dict[str, Any],
    scenario: str | Scenario,
    seeds: Sequence[int],
    *,
    action_scale=None,
    record: bool = False,
    batch_size: int = 2048,
    progress: Callable[[int], None] | None = None,
    **task_kwargs,
) -> dict[str, Rollout]:
    """Several compensators on the same episodes, flown side by side in one batch.

    ``compensators`` maps a name to a compensator, or to ``(compensator, observation)``.
    Every contender's rows are the episodes ``seeds`` drawn once; the closed loop runs them
    in one batch (rows are independent, so each :class:`Rollout` equals what :func:`rollout`
    returns for that compensator alone, bit for bit) and each compensator sees the first
    ``obs_dim`` entries of its mode (``errors`` ⊂ ``full`` ⊂ ``extended`` ⊂ ``imu`` ⊂
    ``base``); a compensator with a ``base`` attribute (e.g. ``"dob"``, and ``base_gains``)
    is a residual, flown in a task that runs that base (:class:`TrackingTask`). ``progress`` is
    called after every control step with the (fractional) number of episodes completed,
    counted over all contenders. At most ``batch_size`` rows (episodes × contenders) fly at
    once.
    """
    scen = get_scenario(scenario)
    seeds = np.asarray(list(seeds), dtype=np.int64)
    if seeds.size < 1:
        raise ValueError("need at least one seed (episodes >= 1)")
    check_evaluation_seeds(seeds)
    if action_scale is None:
        action_scale = DEFAULT_ACTION_SCALE
    comps: dict[str, tuple[Any, str]] = {}
    for label, entry in compensators.items():
        comp, mode = entry if isinstance(entry, tuple) else (
            entry, getattr(entry, "observation", "full"))
        if mode not in OBSERVATION_MODES:
            raise ValueError(f"unknown observation mode {mode!r} of compensator {label!r}; "
                             f"valid: {', '.join(OBSERVATION_MODES)}")
        _check_scale(comp, action_scale)
        comps[label] = (comp, mode)
    parts: dict[str, list] = {c: [] for c in comps}
    # Contenders that are residuals on a base (their ``base`` attribute, quad_env.envs.task)
    # fly in a task running that base; rows are independent, so grouping changes nothing.
    groups: dict[tuple, dict[str, tuple[Any, str]]] = {}
    for label, (comp, mode) in comps.items():
        groups.setdefault(ObserverBase.of(comp), {})[label] = (comp, mode)
    for base, group in groups.items():
        kwargs = dict(task_kwargs)
        if base is not None:
            kwargs.update(base=base.name, base_gains=base.gains)
        per_chunk = max(1, batch_size // len(group))
        for start in range(0, seeds.size, per_chunk):
            chunk = seeds[start:start + per_chunk]
            for label, part in _rollout_batch(group, scen, chunk, action_scale, record, kwargs,
                                              progress).items():
                parts[label].append(part)
    out = {}
    for label, chunks in parts.items():
        cat = {k: np.concatenate([p[k] for p in chunks]) if chunks[0][k] is not None else None
               for k in chunks[0] if k != "dt"}
        out[label] = Rollout(
            scenario=scen.name, compensator=label, seeds=seeds, dt=chunks[0]["dt"],
            error_limit=scen.max_error, deterministic=scen.deterministic,
            action_scale=np.asarray(action_scale, dtype=np.float64), **cat)
    return out


def _rollout_batch(comps, scen, seeds, action_scale, record, task_kwargs, progress):
    n, k_comps = seeds.size, len(comps)
    widest = max((mode for _, mode in comps.values()), key=OBSERVATION_MODES.get)
    task = TrackingTask(n * k_comps, scen, widest, action_scale, **task_kwargs)
    spec = task.sample_many([seeding.np_random(int(s))[0] for s in seeds])
    task.reset_rows(np.arange(n * k_comps), spec.tiled(k_comps))
    steps = task.max_episode_steps
    slices = [slice(i * n, (i + 1) * n) for i in range(k_comps)]
    dims = [OBSERVATION_MODES[mode] for _, mode in comps.values()]
    out = {}
    for label in comps:
        out[label] = dict(
            errors=np.zeros((n, steps, 4)), valid=np.zeros((n, steps), dtype=bool),
            compensation=np.zeros((n, steps, 4)), saturation=np.zeros((n, steps)),
            code=np.zeros(n, dtype=np.int64),
            position=np.zeros((n, steps, 3)) if record else None,
            reference=np.zeros((n, steps, 3)) if record else None, dt=task.dt)
    alive = np.ones(n * k_comps, dtype=bool)
    running = [True] * k_comps
    for comp, _ in comps.values():
        if hasattr(comp, "reset"):
            comp.reset()
    action = np.zeros((n * k_comps, 4), dtype=np.float32)
    for k in range(steps):
        obs = task.obs.astype(np.float32)
        for (comp, _), sl, dim, on in zip(comps.values(), slices, dims, running, strict=True):
            # A contender whose episodes all ended stops being asked, as it would alone.
            action[sl] = comp(obs[sl, :dim]) if on else 0.0
        task.step(action)
        # A non-finite state is never a sample: its error would poison every metric.
        valid = alive & (task.code != END.NONFINITE)
        ended = alive & task.terminated
        for i, (label, sl) in enumerate(zip(comps, slices, strict=True)):
            if not running[i]:
                continue
            o = out[label]
            o["errors"][:, k] = task.error[sl, :4]
            o["valid"][:, k] = valid[sl]
            o["compensation"][:, k] = task.compensation[sl]
            o["saturation"][:, k] = task.loop.saturation[sl]
            if record:
                s = task.loop.state[sl]
                o["position"][:, k] = s[:, [S.X, S.Y, S.Z]]
                o["reference"][:, k] = o["position"][:, k] - task.error[sl, :3]
            o["code"][ended[sl]] = task.code[sl][ended[sl]]
        alive &= ~task.terminated
        for i, sl in enumerate(slices):
            if running[i] and not alive[sl].any():
                running[i] = False
                if progress is not None:
                    progress(n * (steps - k) / steps)   # the rest of its episodes at once
            elif running[i] and progress is not None:
                progress(n / steps)
        if not any(running):
            break
    return out


def fly(task: TrackingTask, seeds: Sequence[int],
        act: Callable[[int, np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """Fly the episodes ``seeds`` (one per row of ``task``) with a per-step callback.

    Resets every row to its episode, then at each control step ``k`` calls ``act(k, obs,
    alive)`` with the observation rounded to float32 ``(n, obs_dim)`` — what a compensator
    in the slot reads — and the rows still flying ``(n,)`` (a copy), and steps the task with
    the action it returns ``(n, 4)``. Stops at the episode length or when every row has ended.
    What to log is the callback's (it can read ``task``'s arrays before the step). Returns
    the rows that never terminated ``(n,)``. The evaluator's own loop is
    :func:`rollout_many` (it records and scores).
    """
    seeds = [int(s) for s in seeds]
    n = len(seeds)
    if n != task.n:
        raise ValueError(f"{n} seeds for a task of {task.n} rows; valid: one seed per row")
    task.reset_rows(np.arange(n), task.sample_many([seeding.np_random(s)[0] for s in seeds]))
    alive = np.ones(n, dtype=bool)
    for k in range(task.max_episode_steps):
        task.step(act(k, task.obs.astype(np.float32), alive.copy()))
        alive &= ~task.terminated
        if not alive.any():
            break
    return alive
