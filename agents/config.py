"""The training config: every option a run depends on, its TOML form, and resuming it."""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.action_filter import filter_alpha
from quad_env.envs.observation import modes_with
from quad_env.envs.observer import SOURCES, DOBGains
from quad_env.envs.task import BASE_SOURCES, BASES, OBSERVATION_MODES, ObserverBase
from quad_env.episodes.scenarios import get_scenario
from quad_env.episodes.seeds import STREAM_SIZE, TEST_SEED, TRAIN_SEED_BASE, VALIDATION_SEED


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on; each field is a ``quadfibs train`` flag."""

    scenario: str = "train"
    """Training scenario (see quad_env.episodes.scenarios.SCENARIOS)."""
    observation: str = "full"
    """Observation mode: errors (the fuzzy compensator's 8), full (24), extended (28: full +
    ψ + the world-frame rotor force, what the disturbance observer reads), imu (31: + the
    accelerometer) or base (39: + the base observer's estimate and action)."""
    base: str = "none"
    """``none``: the policy's action is the compensation; ``dob`` (``dob-imu``): it is a
    residual on the disturbance observer (its filter on the accelerometer) run inside the env
    (``TrackingTask(base="dob")``, at :attr:`base_gains`, which the manifest and the exported
    policy record). Needs observation ``extended`` or wider (``imu`` for ``dob-imu``);
    ``base`` (39) shows the observer's estimate and action."""
    base_gains: dict[str, float] = field(default_factory=dict)
    """The base observer's gains (``DOBGains`` fields, e.g. ``{tau_xy = 0.3}`` in TOML); the
    fields not given keep the observer's shipped defaults. Stored whole once checked; empty
    without a base."""
    asymmetric_critic: bool = False
    """An asymmetric actor-critic (agents.asymmetric): with observation ``privileged`` the
    critic reads all of it and the actor only its ``base`` prefix (39 entries), so the
    exported policy reads what every contender reads. False: both read the observation."""
    history: int = 1
    """Observations the policy sees at once: the last ``history`` control steps' observations,
    oldest first (SB3's VecFrameStack; zeros before the episode's first). 1: memoryless."""
    total_timesteps: int = 3_000_000
    """Environment steps to train for."""
    n_envs: int = 32
    """Parallel sub-envs in the native batched env."""
    seed: int = 0
    """Seed of PPO and torch; the sub-envs draw from the training stream
    (quad_env.episodes.seeds)."""
    learning_rate: float = 3e-4
    """Initial learning rate; decays linearly to 0 over total_timesteps."""
    n_steps: int = 256
    """Rollout length per sub-env per update."""
    batch_size: int = 2048
    """Minibatch size."""
    n_epochs: int = 5
    """Optimisation epochs per update."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE λ."""
    clip_range: float = 0.2
    """PPO clip range."""
    ent_coef: float = 0.0
    """Entropy bonus."""
    max_grad_norm: float = 0.5
    """Gradient clipping norm."""
    action_rate_weight: float = 0.0
    """Reward penalty w_Δ on the squared action change per step (RewardConfig; 0: off)."""
    action_filter_tau: float = 0.0
    """Time constant [s] of the low-pass filter between the policy and the env
    (agents.action_filter; 0: none). Part of the learned compensator: evaluation applies it."""
    log_std_init: float = -2.0
    """Initial log standard deviation of the action noise."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the actor and of the critic."""
    checkpoint_every: int = 250_000
    """Steps between checkpoints (and evaluations)."""
    eval_episodes: int = 16
    """Validation episodes per evaluation (at least 256 let selection see 1 % failure rates)."""
    eval_seed: int = VALIDATION_SEED
    """First validation seed (training sub-envs draw from their own stream,
    quad_env.episodes.seeds)."""
    torch_threads: int = 1
    """torch intra-op threads (1 is fastest for small MLPs on small machines)."""
    prefix: str = "rl_model"
    """Checkpoint file prefix ({prefix}_{steps}_steps.zip, as SB3 names them)."""
    progress: bool = True
    """Show a progress bar."""
    extra: dict = field(default_factory=dict, compare=False)
    """Free-form notes stored in the manifest."""

    def __post_init__(self) -> None:
        positive = ("total_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs",
                    "checkpoint_every", "eval_episodes", "torch_threads", "history")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"TrainConfig.{name} = {value!r} is invalid; valid: integer >= 1")
        if not (isinstance(self.action_rate_weight, int | float)
                and np.isfinite(self.action_rate_weight) and self.action_rate_weight >= 0):
            raise ValueError(f"TrainConfig.action_rate_weight = {self.action_rate_weight!r} is "
                             "invalid; valid: finite >= 0")
        filter_alpha(self.action_filter_tau, 1.0)  # a bad time constant names itself
        for name in ("learning_rate", "gamma", "gae_lambda", "clip_range", "max_grad_norm"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"TrainConfig.{name} = {value!r} is invalid; valid: finite > 0")
        if self.gamma > 1 or self.gae_lambda > 1:
            raise ValueError("TrainConfig.gamma and gae_lambda must be in (0, 1]")
        if self.observation not in OBSERVATION_MODES:
            raise ValueError(
                f"TrainConfig.observation = {self.observation!r}; valid: "
                f"{', '.join(OBSERVATION_MODES)}"
            )
        if self.base not in ("none", *BASES):
            raise ValueError(f"TrainConfig.base = {self.base!r}; valid: none, {', '.join(BASES)}")
        if self.base == "none" and self.base_gains:
            raise ValueError(f"TrainConfig.base_gains = {self.base_gains!r} needs a base; valid: "
                             f"base = one of {', '.join(BASES)}, or no base_gains")
        if self.base != "none":
            try:
                gains = DOBGains.from_dict(dict(self.base_gains))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"TrainConfig.base_gains: {exc}") from None
            object.__setattr__(self, "base_gains", gains.to_dict())
        if self.base != "none":
            width = SOURCES[BASE_SOURCES[self.base]].width
            if OBSERVATION_MODES[self.observation] < width:
                raise ValueError(f"TrainConfig.base = {self.base!r} reads {width} observation "
                                 f"entries; observation = {self.observation!r} is narrower — "
                                 f"valid: {', '.join(modes_with(width))}")
        if not isinstance(self.asymmetric_critic, bool):
            raise ValueError(f"TrainConfig.asymmetric_critic = {self.asymmetric_critic!r}; "
                             "valid: true or false")
        if self.asymmetric_critic and (self.observation != "privileged" or self.history != 1):
            raise ValueError("TrainConfig.asymmetric_critic needs observation = 'privileged' "
                             f"and history = 1 (the critic's extra entries); got observation = "
                             f"{self.observation!r}, history = {self.history}")
        if not self.net_arch or any(int(h) < 1 for h in self.net_arch):
            raise ValueError(f"TrainConfig.net_arch = {self.net_arch!r}; valid: positive sizes")
        rollout = self.n_steps * self.n_envs
        if self.total_timesteps < rollout:
            raise ValueError(
                f"TrainConfig.total_timesteps = {self.total_timesteps:,} is below one rollout "
                f"(n_steps × n_envs = {rollout:,}); valid: >= {rollout:,}"
            )
        if (self.eval_seed < TEST_SEED + STREAM_SIZE and self.eval_seed + self.eval_episodes
                > TEST_SEED) or not 0 <= self.eval_seed < TRAIN_SEED_BASE:
            raise ValueError(
                f"TrainConfig.eval_seed = {self.eval_seed} would validate on test or training "
                f"episodes; valid: outside [{TEST_SEED}, {TEST_SEED + STREAM_SIZE}) and below "
                "2**40 (default: the validation stream)"
            )
        get_scenario(self.scenario)  # an unknown name lists the valid ones

    def base_spec(self) -> dict[str, Any] | None:
        """The base as the exported policy records it: ``{"name", "gains"}``, or None."""
        if self.base == "none":
            return None
        return ObserverBase(self.base, DOBGains.from_dict(self.base_gains)).to_dict()

    def task_kwargs(self) -> dict[str, Any]:
        """The env's ``base``/``base_gains`` arguments for this run (empty without a base)."""
        return {} if self.base == "none" else {
            "base": self.base, "base_gains": DOBGains.from_dict(self.base_gains)}

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown training option(s) {unknown}; valid: {sorted(names)}")
        d = dict(d)
        if "net_arch" in d:
            arch = d["net_arch"]
            if not isinstance(arch, list | tuple) or not all(
                    isinstance(h, int) and not isinstance(h, bool) for h in arch):
                raise ValueError(
                    f"TrainConfig.net_arch = {arch!r} is invalid; valid: a list of layer sizes, "
                    "e.g. [64, 64]"
                )
            d["net_arch"] = tuple(arch)
        return cls(**d)


def load_toml(path: str | Path) -> dict[str, Any]:
    """Training options from a TOML file (top level or a ``[train]`` table)."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    p = Path(path)
    if not p.exists():
        raise ValueError(f"config file {str(p)!r} not found")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config file {str(p)!r} is not valid TOML: {exc}") from exc
    return data.get("train", data)


RESUME_OVERRIDABLE = ("total_timesteps", "progress", "checkpoint_every", "torch_threads")
"""Settings a resumed run may change; the others define the run and stay as saved (the
validation set, ``eval_seed`` and ``eval_episodes``, too: its rows must stay comparable)."""


def resumed_config(out: str | Path, overrides: dict[str, Any] | None = None
                   ) -> tuple[TrainConfig, dict[str, Any]]:
    """The saved config of the run in ``out`` with ``overrides`` applied, and what changed.

    Raises:
        ValueError: if the run has no manifest, or an override would change what the run is.
    """
    manifest = Path(out) / "manifest.json"
    if not manifest.exists():
        raise ValueError(f"cannot resume {str(out)!r}: no manifest.json (not a training run)")
    saved = json.loads(manifest.read_text())["config"]
    saved.pop("action_scale", None)
    if saved.get("base", "none") == "none":
        saved.pop("base_gains", None)  # older manifests wrote it beside a base only
    base = TrainConfig.from_dict(saved)
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(overrides or {}) - names)
    if unknown:
        raise ValueError(f"unknown training option(s) {unknown}; valid: {sorted(names)}")
    changed = {k: v for k, v in (overrides or {}).items()
               if getattr(base, k) != (tuple(v) if k == "net_arch" else v)}
    eval_csv = Path(out) / "eval.csv"
    if eval_csv.exists() and "score_3d" not in eval_csv.read_text().split("\n", 1)[0]:
        raise ValueError(f"cannot resume {str(out)!r}: its eval.csv predates the failure-aware "
                         "score (made by an older quadfibs); start a new run")
    fixed = sorted(k for k in changed if k not in RESUME_OVERRIDABLE)
    if fixed:
        raise ValueError(f"a resumed run keeps its own {fixed} (saved: "
                         f"{ {k: getattr(base, k) for k in fixed} }); valid overrides on "
                         "--resume: "
                         f"{', '.join(RESUME_OVERRIDABLE)}")
    return dataclasses.replace(base, **changed), changed
