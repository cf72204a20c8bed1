"""The tracking task shared by the single env, the vector env and the evaluator.

:class:`TrackingTask` wraps a batched :class:`~quad_env.control.simulator.ClosedLoop` with what
turns it into an MDP: the action → compensation map, the observation
(:mod:`quad_env.envs.observation`), the termination check (:mod:`quad_env.envs.termination`)
and the reward (:mod:`quad_env.envs.reward`), each its own function with its own settings.
The Gymnasium envs are thin shells around it; the evaluator drives it directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np
from numba.experimental import structref

from quad_env.control.ibs import PAPER_GAINS, IBSGains
from quad_env.control.references import reference_row
from quad_env.control.simulator import ClosedLoop, EpisodeSpec, Rates, advance_serial
from quad_env.envs.observation import (
    OB,
    OBS_BASE,
    OBS_ERRORS,
    OBS_EXTENDED,
    OBS_FULL,
    OBS_INDEX,
    OBS_NAMES,
    OBS_PRIVILEGED,
    OBS_UNITS,
    OBSERVATION_MODES,
    ObservationConfig,
    measured_state,
    modes_with,
    observe_row,
    tracking_error,
)
from quad_env.envs.observer import (
    DEFAULT_DOB_GAINS,
    SOURCES,
    DOBGains,
    NominalModel,
    ObserverState,
)
from quad_env.envs.observer import _observe as observer_step
from quad_env.envs.privileged import fill_privileged, fill_true_disturbance
from quad_env.envs.reward import TERMS, RewardConfig, pack_config, step_reward
from quad_env.envs.termination import (
    END,
    TERMINATION_REASONS,
    TerminationConfig,
    pack_limits,
    termination_code,
)
from quad_env.episodes.scenarios import Generators, Scenario, get_scenario
from quad_env.jit import RecordType, define_record, kernel, serial_and_parallel
from quad_env.physics.dynamics import PARALLEL_MIN_BATCH
from quad_env.physics.params import DEFAULT_PARAMS, N, QuadParams
from quad_env.physics.sensing import MS, SE, SENSING

__all__ = ["BASES", "BASE_SOURCES", "DEFAULT_ACTION_SCALE", "END", "OBSERVATION_MODES",
           "ObserverBase",
           "OBS_ERRORS", "OBS_EXTENDED", "OBS_FULL", "OBS_INDEX", "OBS_NAMES", "OBS_UNITS", "OB",
           "TERMINATION_REASONS", "TERM_KEYS", "TrackingTask"]

BASE_SOURCES = {s.contender: name for name, s in SOURCES.items()}
"""Model-based compensators the task can run inside the loop as the base of a residual, and
the observer's force sample each uses (quad_env.envs.observer.SOURCES): the differenced
velocity (``dob``) or the accelerometer (``dob-imu``)."""
BASES = tuple(BASE_SOURCES)


@dataclass(frozen=True)
class ObserverBase:
    """A residual's base: the observer the task runs inside the loop, and its gains.

    Its one serialised form is :meth:`to_dict`, ``{"name": ..., "gains": {DOBGains
    fields}}``: the exported policy, the student and the evaluator's grouping all use it.
    A compensator names its base by the slot's optional attributes ``base`` (a name of
    :data:`BASES`) and ``base_gains`` (:meth:`of` reads them).
    """

    name: str
    gains: DOBGains = DEFAULT_DOB_GAINS

    def __post_init__(self) -> None:
        if self.name not in BASES:
            raise ValueError(f"observer base {self.name!r} is unknown; valid: "
                             f"{', '.join(BASES)}")
        if not isinstance(self.gains, DOBGains):
            raise ValueError(f"observer base gains must be DOBGains, got {self.gains!r}")

    def to_dict(self) -> dict:
        return {"name": self.name, "gains": self.gains.to_dict()}

    @classmethod
    def from_dict(cls, data) -> ObserverBase:
        """The base :meth:`to_dict` wrote (missing gains keep their defaults).

        Raises:
            ValueError: for anything but ``{"name": one of BASES, "gains": {fields}}``.
        """
        if not (isinstance(data, dict) and set(data) <= {"name", "gains"} and "name" in data):
            raise ValueError(f"observer base {data!r} is invalid; valid: "
                             f'{{"name": one of {BASES}, "gains": {{DOBGains fields}}}}')
        return cls(data["name"], DOBGains.from_dict(data.get("gains", {})))

    @classmethod
    def of(cls, compensator) -> ObserverBase | None:
        """The base a compensator flies on (its ``base``/``base_gains``), or None."""
        name = getattr(compensator, "base", None)
        if name is None:
            return None
        return cls(name, getattr(compensator, "base_gains", None) or DEFAULT_DOB_GAINS)

DEFAULT_ACTION_SCALE = (5.0, 5.0, 5.0, 0.1)
"""Physical compensation at action ±1: ΔFx, ΔFy, ΔFz [N, world frame], ΔMψ [N·m]."""
TERM_KEYS = tuple(f"reward_{term}" for term in TERMS)
"""``info`` keys of the reward's terms (:data:`quad_env.envs.reward.TERMS`)."""

TASK_FIELDS = ("scale", "act", "change", "base", "base_on", "prev", "comp", "elapsed", "weight",
               "reward_cfg", "limits", "obs", "err", "reward", "terms", "code")
"""The task's arrays around the closed loop, as one record (:class:`TaskRecord`)."""


@structref.register
class TaskRecordType(RecordType):
    """numba type of :class:`TaskRecord`."""


class TaskRecord(structref.StructRefProxy):
    """The task's arrays (:data:`TASK_FIELDS`) as one kernel argument, built once per task."""


define_record(TaskRecord, TaskRecordType, TASK_FIELDS)


@kernel
def _evaluate_row(r, tk, lp):
    """Observation, termination code and reward of row ``r`` after a step or a reset.

    The observation is of the measured state (``lp.meas``, quad_env.physics.sensing) where
    the episode has sensing; the reward and the termination are of the true state.
    """
    ref_buf = np.empty((3, 4))
    x = lp.state[r]
    reference_row(lp.ref[r], lp.step[r] * lp.dt, ref_buf)
    e = tk.err[r]
    tracking_error(x, ref_buf, e)
    o = tk.obs[r]
    prev = tk.prev[r]
    meas = lp.meas[r]
    if lp.sense[r, SE.ON] != 0.0:
        xm = np.empty(x.shape[0])
        measured_state(x, meas, xm)
        em = np.empty(8)
        tracking_error(xm, ref_buf, em)
        observe_row(xm, ref_buf, em, lp.u_out[r], prev, tk.weight, meas[MS.ACCEL:], o)
    else:
        observe_row(x, ref_buf, e, lp.u_out[r], prev, tk.weight, meas[MS.ACCEL:], o)
    c = termination_code(lp.status[r], x, e, tk.limits)
    if c == END.NONFINITE:
        # Never let a NaN state travel into an observation.
        for j in range(o.shape[0]):
            o[j] = 0.0
    # Effort and rate are the agent's own action's (the residual's, where a base runs).
    tk.reward[r] = step_reward(e, tk.act[r], tk.change[r], c != END.NONE, c == END.NONFINITE,
                               tk.reward_cfg, tk.terms[r])
    tk.code[r] = c


def _evaluate(tk, lp):
    # Each row in a call of its own: inside a parallel loop's body, numba (0.68) drops the
    # writes to arrays taken from a record; a called function's writes land.
    for r in nb.prange(lp.state.shape[0]):
        _evaluate_row(np.int64(r), tk, lp)


_evaluate_serial, _evaluate_parallel = serial_and_parallel(_evaluate)


@kernel
def _evaluate_rows(rows, tk, lp):
    """:func:`_evaluate` of ``rows`` only (after a partial reset)."""
    for k in range(rows.shape[0]):
        _evaluate_row(rows[k], tk, lp)


@kernel
def _clip_finite(a, out):
    """``a (n, k)`` clipped to [-1, 1] into ``out``; False, ``out`` untouched, on a NaN/inf."""
    for r in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[r, j]):
                return False
    for r in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[r, j] = min(max(a[r, j], -1.0), 1.0)
    return True


@kernel
def _take_action(raw, tk):
    """Take ``raw (n, 4)``, clipped to [-1, 1], as the step's action (the task updated in place).

    The clipped action goes into ``tk.act`` and its change into ``tk.change``. On a row that
    runs a base (``tk.base_on``) the applied action is the base's plus it, clipped to [-1, 1];
    elsewhere it is the action itself. The applied action goes into ``tk.prev`` and its
    physical compensation into ``tk.comp``; ``tk.elapsed`` counts the step. Changes nothing
    and returns False if an entry of ``raw`` is not finite.
    """
    act, change, prev, comp, elapsed, scale = tk.act, tk.change, tk.prev, tk.comp, tk.elapsed, \
        tk.scale
    if not _clip_finite(raw, comp):
        return False
    for r in range(raw.shape[0]):
        on = tk.base_on[r]
        for j in range(4):
            a = comp[r, j]
            change[r, j] = a - act[r, j]
            act[r, j] = a
            if on:
                a = min(max(a + tk.base[r, j], -1.0), 1.0)
            prev[r, j] = a
            comp[r, j] = a * scale[j]
        elapsed[r] += 1
    return True


@kernel
def _run_base(rows, tk, memory, estimate, count, packed, scratch):
    """The base observer's step on ``rows``: its action into ``tk.base``, its entries in obs.

    It reads each row's observation rounded to float32 — what a compensator in the slot
    reads — so that a zero residual flies exactly as :class:`baselines.dob.DisturbanceObserver`
    does, and its action is rounded to float32 as that compensator's is. Returns the first
    row whose observation is not finite in float32 (nothing updated then), else −1.
    """
    obs = tk.obs
    for k in range(rows.shape[0]):
        r = rows[k]
        for j in range(scratch.shape[1]):
            scratch[r, j] = np.float64(np.float32(obs[r, j]))
    bad = observer_step(scratch, rows, memory, estimate, count, packed, tk.base)
    if bad >= 0:
        return bad
    wide = obs.shape[1] >= OBS_BASE
    for k in range(rows.shape[0]):
        r = rows[k]
        for c in range(4):
            tk.base[r, c] = np.float64(np.float32(tk.base[r, c]))
            if wide:
                obs[r, OB.BASE_ESTIMATE + c] = estimate[r, c]
                obs[r, OB.BASE_ACTION + c] = tk.base[r, c]
    return -1


@kernel
def _step_serial(raw, tk, lp):
    """One control step of a batch on one core, in one call from Python.

    Takes the action, advances the closed loop and evaluates with the same compiled functions
    as the three calls of the parallel path (:func:`_take_action`, the closed loop's kernel,
    :func:`_evaluate`), saving two dispatches. False (and nothing changed) for a non-finite
    action.
    """
    if not _take_action(raw, tk):
        return False
    advance_serial(lp)
    _evaluate_serial(tk, lp)
    return True


class TrackingTask:
    """``n`` episodes of the tracking task, advanced in lock step.

    Args:
        n: batch size.
        scenario: scenario name or :class:`Scenario`.
        observation: ``"full"`` (24 entries), ``"errors"`` (8), ``"extended"`` (28), ``"imu"``
            (31) or ``"base"`` (39): :data:`quad_env.envs.observation.OBSERVATION_MODES`.
        action_scale: physical compensation at action ±1 ``(4,)`` (N, N, N, N·m).
        params: nominal parameters (the IBS's model and the plant before randomisation).
        gains: IBS gains.
        rates: physics and control rates.
        reward: reward settings (:class:`~quad_env.envs.reward.RewardConfig`).
        max_episode_steps: truncation length in control steps (default: scenario duration).
        termination: termination limits (:class:`~quad_env.envs.termination.TerminationConfig`;
            the position limit is the scenario's ``max_error``).
        base: ``None`` (the action is the compensation), ``"dob"`` or ``"dob-imu"``: the
            disturbance observer (:mod:`quad_env.envs.observer`; ``dob-imu``: its filter on
            the accelerometer) runs inside the loop and the action is a residual on it — the
            applied action is the observer's plus the residual, clipped to [-1, 1]; the
            reward's effort and rate terms are the residual's. A zero residual flies exactly
            as the observer in the slot. Needs an observation mode of at least ``extended``
            (``imu`` for ``dob-imu``); ``base`` (39) adds the observer's estimate and action.
        base_gains: the base observer's gains (default
            :data:`~quad_env.envs.observer.DEFAULT_DOB_GAINS`).
    """

    def __init__(
        self,
        n: int = 1,
        scenario: str | Scenario = "train",
        observation: str = "full",
        action_scale=DEFAULT_ACTION_SCALE,
        *,
        params: QuadParams = DEFAULT_PARAMS,
        gains: IBSGains = PAPER_GAINS,
        rates: Rates | None = None,
        reward: RewardConfig | None = None,
        max_episode_steps: int | None = None,
        termination: TerminationConfig | None = None,
        base: str | None = None,
        base_gains: DOBGains | None = None,
    ) -> None:
        for name, value, kinds in (("params", params, (QuadParams,)), ("gains", gains, (IBSGains,)),
                                   ("rates", rates, (Rates, type(None))),
                                   ("reward", reward, (RewardConfig, type(None))),
                                   ("termination", termination,
                                    (TerminationConfig, type(None))),
                                   ("base_gains", base_gains, (DOBGains, type(None)))):
            if not isinstance(value, kinds):
                raise ValueError(
                    f"{name} must be a {kinds[0].__name__}; got {type(value).__name__}"
                )
        self.scenario = get_scenario(scenario)
        self.observation_config = ObservationConfig(observation)
        self.observation = observation
        self.obs_dim = self.observation_config.size
        scale = np.asarray(action_scale, dtype=np.float64)
        if scale.shape != (4,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise ValueError(
                "action_scale must be four positive finite numbers (ΔFx, ΔFy, ΔFz in N, ΔMψ in "
                f"N·m); got {action_scale!r}"
            )
        self.action_scale = scale
        self.params = params
        self.loop = ClosedLoop(n, params, gains, rates, sensing=SENSING.active(self.scenario))
        self.rates = self.loop.rates
        self.dt = self.rates.control_dt
        self.reward_config = reward or RewardConfig()
        self.termination_config = termination or TerminationConfig()
        default_steps = int(round(self.scenario.duration / self.dt))
        if max_episode_steps is None:
            max_episode_steps = default_steps
        if not isinstance(max_episode_steps, int | np.integer) or max_episode_steps < 1:
            raise ValueError(
                f"max_episode_steps = {max_episode_steps!r} is invalid; valid: an integer >= 1 "
                f"(default {default_steps} = scenario duration / control period)"
            )
        self.max_episode_steps = int(max_episode_steps)
        self.n = n
        self._weight = float(self.loop.nominal[N.MASS] * self.loop.nominal[N.G])
        self.action = np.zeros((n, 4))
        """The last step's action ``(n, 4)`` as taken (clipped; the residual where a base
        runs)."""
        self.action_change = np.zeros((n, 4))
        """:attr:`action` minus the step before's (what the reward's rate term weighs)."""
        self.base_action = np.zeros((n, 4))
        """The base's action for the next step ``(n, 4)`` (zero on rows without a base)."""
        if base is not None and base not in BASES:
            raise ValueError(f"base {base!r} is unknown; valid: None or one of {BASES}")
        self.base_on = np.full(n, base is not None)
        """Which rows run the base ``(n,)`` (all or none)."""
        self._base_rows = np.flatnonzero(self.base_on).astype(np.int64)
        self.base = base
        self.base_gains = (base_gains or DEFAULT_DOB_GAINS) if base is not None else None
        self.prev_action = np.zeros((n, 4))
        """The applied action ``(n, 4)``: base's plus residual, clipped (the observation's
        ``prev_action``)."""
        self.compensation = self.loop.compensation
        """The last step's physical compensation ``(n, 4)``: action × ``action_scale`` (the
        closed loop's own array)."""
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, self.obs_dim), dtype=np.float64)
        self.error = np.zeros((n, 8))
        self.reward = np.zeros(n)
        self.reward_terms = np.zeros((n, len(TERMS)))
        """The reward's terms per row (quad_env.envs.reward.TERMS), summing to ``reward``."""
        self.code = np.zeros(n, dtype=np.int64)
        self._serial = n < PARALLEL_MIN_BATCH
        self.record = TaskRecord(
            self.action_scale, self.action, self.action_change, self.base_action, self.base_on,
            self.prev_action, self.compensation,
            self.elapsed, self._weight, pack_config(self.reward_config),
            pack_limits(self.termination_config, self.scenario.max_error), self.obs,
            self.error, self.reward, self.reward_terms, self.code)
        """The task's arrays as one kernel argument (only ever updated in place)."""
        self._privileged = self.obs_dim > OBS_BASE
        self.observer = None
        """The base observer's rows (:class:`~quad_env.envs.observer.ObserverState`), if any."""
        if base is not None:
            width = SOURCES[BASE_SOURCES[base]].width
            if self.obs_dim < width:
                raise ValueError(
                    f"base={base!r} reads {width} observation entries; observation="
                    f"{observation!r} has {self.obs_dim} — valid: "
                    f"{', '.join(map(repr, modes_with(width)))}")
            self.observer = ObserverState(n, NominalModel.of(params.vehicle, self.dt),
                                          self.base_gains, self.action_scale,
                                          BASE_SOURCES[base])
            self._scratch = np.zeros((n, width))

    def _step_base(self, rows: np.ndarray) -> None:
        if rows.size == 0:
            return
        ob = self.observer
        bad = _run_base(rows, self.record, ob.memory, ob.estimate, ob.count, ob.packed,
                        self._scratch)
        if bad >= 0:
            raise RuntimeError(f"the base observer read a non-finite observation (row {bad})")

    def reset_rows(self, rows: np.ndarray, specs: EpisodeSpec | list[EpisodeSpec]) -> None:
        """Start new episodes on ``rows``: one spec of ``len(rows)`` rows, or one spec each."""
        rows = np.asarray(rows, dtype=np.int64)
        if isinstance(specs, EpisodeSpec):
            spec = specs
        elif len(specs) == 1:
            spec = specs[0]
        else:
            spec = EpisodeSpec(*(np.concatenate([getattr(s, f) for s in specs])
                                 for f in EpisodeSpec.FIELDS))
        self.loop.reset(spec, rows)
        self.prev_action[rows] = 0.0
        self.action[rows] = 0.0
        self.base_action[rows] = 0.0
        self.action_change[rows] = 0.0
        self.compensation[rows] = 0.0
        self.elapsed[rows] = 0
        if rows.size == self.n:
            self._evaluate()
        else:
            _evaluate_rows(rows, self.record, self.loop.record)
        # A reset never terminates: limits are judged from the first step on.
        self.code[rows] = END.NONE
        if self.observer is not None:
            based = rows[self.base_on[rows]]
            self.observer.reset(based)
            self._step_base(based)
        if self._privileged:
            self._fill_privileged(rows)

    def sample(self, rng: np.random.Generator) -> EpisodeSpec:
        """One episode of the scenario drawn from ``rng``, inside this IBS's tilt authority."""
        return self.scenario.sample(rng, 1, self.params, self.loop.gains.max_tilt)

    def sample_many(self, rngs: Sequence[np.random.Generator] | Generators,
                    rows: np.ndarray | None = None) -> EpisodeSpec:
        """One episode from each generator (row ``k`` is ``sample(rngs[k])``), as one batch.

        With ``rows``, from the generators ``rngs[rows]`` (a :class:`Generators` kept across
        calls saves preparing them again).
        """
        return self.scenario.sample_many(rngs, self.params, self.loop.gains.max_tilt, rows)

    def _as_action(self, action, single: bool) -> np.ndarray:
        """``action`` checked for shape and type, as float64 ``(n, 4)`` (a view if it can)."""
        a = np.asarray(action)
        expected = (4,) if single else (self.n, 4)
        if a.shape != expected:
            raise ValueError(
                f"action must be shaped {expected} (ΔFx, ΔFy, ΔFz, ΔMψ in [-1, 1]); got {a.shape}"
            )
        if a.dtype.kind not in "fiu":
            raise ValueError(f"action must be numeric; got dtype {a.dtype}")
        if single:
            a = a.reshape(1, 4)
        return a.astype(np.float64, copy=False)

    def check_action(self, action: np.ndarray, single: bool = False) -> np.ndarray:
        """Validate ``action`` — ``(4,)`` if ``single`` else ``(n, 4)``; clip it to [-1, 1].

        Raises:
            ValueError: for a wrong shape or NaN/inf entries.
        """
        a = self._as_action(action, single)
        out = np.empty((self.n, 4))
        if not _clip_finite(a, out):
            raise ValueError(f"action contains NaN or infinite values: {a.tolist()}")
        return out

    def step(self, action: np.ndarray, single: bool = False) -> None:
        """Advance every row by one control period under ``action (n, 4)`` in [-1, 1].

        ``single``: ``action`` is one row's ``(4,)`` (``n`` = 1). Finite entries outside
        [-1, 1] are clipped; a wrong shape or NaN/inf raises ``ValueError`` before any change.
        """
        a = self._as_action(action, single)
        if self._serial:
            # One call: the action, the closed loop, the evaluation (the single env's path).
            ok = _step_serial(a, self.record, self.loop.record)
        else:
            ok = _take_action(a, self.record)
            if ok:
                self.loop.advance()
                self._evaluate()
        if not ok:
            raise ValueError(f"action contains NaN or infinite values: {a.tolist()}")
        if self.observer is not None:
            self._step_base(self._base_rows)
        if self._privileged:
            self._fill_privileged(np.arange(self.n, dtype=np.int64))

    def _fill_privileged(self, rows: np.ndarray) -> None:
        lp = self.loop
        fill_privileged(rows, self.obs, self.error, self.code, lp.dist, lp.turb_coef, lp.turb,
                        lp.plant, lp.step_count, self.rates.physics_dt)
        if self.obs_dim > OBS_PRIVILEGED:
            fill_true_disturbance(rows, self.obs, lp.state, self.code, lp.plant, lp.nominal,
                                  lp.u_applied, lp.step_count)

    def _evaluate(self) -> None:
        evaluate = _evaluate_serial if self._serial else _evaluate_parallel
        evaluate(self.record, self.loop.record)

    @property
    def terminated(self) -> np.ndarray:
        return self.code != END.NONE

    @property
    def truncated(self) -> np.ndarray:
        return (self.elapsed >= self.max_episode_steps) & ~self.terminated

    def ended(self, r: int) -> tuple[bool, bool]:
        """(:attr:`terminated`, :attr:`truncated`) of row ``r`` as Python bools."""
        terminated = self.code.item(r) != END.NONE
        return terminated, not terminated and self.elapsed.item(r) >= self.max_episode_steps

    def info(self, rows) -> dict[str, np.ndarray]:
        """Per-step diagnostics of ``rows`` (an index or index array) for the metrics.

        ``tracking_error`` (8,) as the observation's first entries, ``ibs_command`` U applied
        (N, N·m), ``compensation`` (N, N, N, N·m), ``saturation`` (fraction of physics steps
        with a rotor at its limit), ``time`` [s], and the reward's terms
        ``reward_tracking``, ``reward_yaw``, ``reward_effort``, ``reward_action_rate``,
        ``reward_termination`` (:data:`quad_env.envs.reward.TERMS`; they sum to the reward).
        """
        info = {
            "tracking_error": self.error[rows].copy(),
            "ibs_command": self.loop.u_applied[rows].copy(),
            "compensation": self.compensation[rows].copy(),
            "saturation": self.loop.saturation[rows].copy(),
            "time": self.loop.step_count[rows] * self.rates.physics_dt,
        }
        terms = self.reward_terms[rows]
        for k, key in enumerate(TERM_KEYS):
            info[key] = terms[..., k].copy()
        return info

    def info_row(self, r: int) -> dict:
        """:meth:`info` of one row, scalars as floats.

        Plus ``termination_reason`` when the row terminated.
        """
        loop = self.loop
        info = {
            "tracking_error": self.error[r].copy(),
            "ibs_command": loop.u_applied[r].copy(),
            "compensation": self.compensation[r].copy(),
            "saturation": loop.saturation.item(r),
            "time": loop.step_count.item(r) * self.rates.physics_dt,
        }
        info.update(zip(TERM_KEYS, self.reward_terms[r].tolist(), strict=True))
        code = self.code.item(r)
        if code != END.NONE:
            info["termination_reason"] = TERMINATION_REASONS[code]
        return info
