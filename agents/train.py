"""PPO training of the residual compensator (README, The learned residual).

Reads top to bottom: a :class:`TrainConfig`, the batched env behind the SB3 adapter and
VecNormalize, PPO with a residual-friendly start (zero action mean, low log-std: an untrained
policy is the bare IBS), a callback that checkpoints, writes the manifest and evaluates on
held-out seeds beside the zero and fuzzy compensators, and resume from the last checkpoint.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.io import (
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    git_commit,
    package_versions,
    sha256,
)
from quad_env.seeds import VALIDATION_SEED


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on; each field is a ``quadfibs train`` flag."""

    scenario: str = "train"
    """Training scenario (see quad_env.scenarios.SCENARIOS)."""
    observation: str = "full"
    """Observation mode: full (24 entries) or errors (the fuzzy compensator's 8)."""
    total_timesteps: int = 3_000_000
    """Environment steps to train for."""
    n_envs: int = 32
    """Parallel sub-envs in the native batched env."""
    seed: int = 0
    """Seed of PPO, torch and the sub-envs (sub-env i gets seed + i)."""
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
    log_std_init: float = -2.0
    """Initial log standard deviation of the action noise."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the actor and of the critic."""
    checkpoint_every: int = 250_000
    """Steps between checkpoints (and evaluations)."""
    eval_episodes: int = 16
    """Held-out episodes per evaluation."""
    eval_seed: int = VALIDATION_SEED
    """First validation seed (training sub-envs draw from their own stream, quad_env.seeds)."""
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
                    "checkpoint_every", "eval_episodes", "torch_threads")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"TrainConfig.{name} = {value!r} is invalid; valid: integer >= 1")
        for name in ("learning_rate", "gamma", "gae_lambda", "clip_range", "max_grad_norm"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"TrainConfig.{name} = {value!r} is invalid; valid: finite > 0")
        if self.gamma > 1 or self.gae_lambda > 1:
            raise ValueError("TrainConfig.gamma and gae_lambda must be in (0, 1]")
        if self.observation not in ("full", "errors"):
            raise ValueError(
                f"TrainConfig.observation = {self.observation!r}; valid: full, errors"
            )
        if not self.net_arch or any(int(h) < 1 for h in self.net_arch):
            raise ValueError(f"TrainConfig.net_arch = {self.net_arch!r}; valid: positive sizes")
        rollout = self.n_steps * self.n_envs
        if self.total_timesteps < rollout:
            raise ValueError(
                f"TrainConfig.total_timesteps = {self.total_timesteps:,} is below one rollout "
                f"(n_steps × n_envs = {rollout:,}); valid: >= {rollout:,}"
            )
        from quad_env.scenarios import get_scenario

        get_scenario(self.scenario)  # an unknown name lists the valid ones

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


_CKPT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


def list_checkpoints(folder: str | Path) -> list[tuple[int, Path]]:
    """``(steps, path)`` of every complete SB3 checkpoint in ``folder``, in step order.

    A zip without its VecNormalize statistics beside it is incomplete and skipped.
    """
    from agents.policy import vecnormalize_path

    out = []
    for p in Path(folder).glob("*_steps.zip"):
        m = _CKPT.match(p.name)
        if m and "_vecnormalize" not in m["prefix"] and vecnormalize_path(p).exists():
            out.append((int(m["steps"]), p))
    return sorted(out)


def linear_schedule(initial: float):
    """Learning rate decaying linearly from ``initial`` to 0 over the run."""

    def schedule(progress_remaining: float) -> float:
        return initial * progress_remaining

    return schedule


def make_env(cfg: TrainConfig):
    """The training env: native batched QuadFIBS behind the SB3 adapter and VecNormalize."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.vec_env import QuadFIBSSB3VecEnv

    venv = QuadFIBSSB3VecEnv(cfg.n_envs, scenario=cfg.scenario, observation=cfg.observation)
    return VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0,
                        gamma=cfg.gamma)


def make_model(cfg: TrainConfig, env, tensorboard_log: str | None):
    """PPO with the residual-friendly start: zero action mean head, low initial log-std."""
    import torch
    from stable_baselines3 import PPO

    arch = list(cfg.net_arch)
    model = PPO(
        "MlpPolicy",
        env,
        learning_rate=linear_schedule(cfg.learning_rate),
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        n_epochs=cfg.n_epochs,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef,
        max_grad_norm=cfg.max_grad_norm,
        policy_kwargs=dict(net_arch=dict(pi=arch, vf=arch), log_std_init=cfg.log_std_init),
        tensorboard_log=tensorboard_log,
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    return model


def _compensator_from(model, norm, cfg: TrainConfig):
    from agents.policy import PPOCompensator, export_config, policy_layers

    config = export_config(model, norm, cfg.observation, norm.venv.action_scale.tolist())
    return PPOCompensator(policy_layers(model), config)


def _make_callback(cfg: TrainConfig, out: Path, references: dict[str, float]):
    """The SB3 callback, built here so that importing this module needs no SB3."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CheckpointEvalCallback(BaseCallback):
        """Every ``checkpoint_every`` steps: checkpoint, manifest, held-out evaluation."""

        def __init__(self) -> None:
            super().__init__()
            self.last = 0

        def _on_training_start(self) -> None:
            self.last = (self.num_timesteps // cfg.checkpoint_every) * cfg.checkpoint_every

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= cfg.checkpoint_every:
                self.last = self.num_timesteps
                self.save()
            return True

        def save(self) -> None:
            norm = self.model.get_vec_normalize_env()
            steps = self.num_timesteps
            save_checkpoint(self.model, norm, out, cfg, steps)
            row = evaluate_during_training(self.model, norm, cfg)
            row["steps"] = steps
            append_eval_row(out / "eval.csv", row, references)
            for k, v in row.items():
                if k != "steps":
                    self.logger.record(f"eval/{k}", v)

    return CheckpointEvalCallback()


def save_checkpoint(model, norm, out: Path, cfg: TrainConfig, steps: int) -> Path:
    """``{prefix}_{steps}_steps.zip`` + its VecNormalize stats, atomically; updates the manifest."""
    from agents.policy import vecnormalize_path

    zip_path = out / f"{cfg.prefix}_{steps}_steps.zip"
    pkl_path = vecnormalize_path(zip_path)
    buf = io.BytesIO()
    model.save(buf)
    # Statistics first, the zip last: a zip only ever exists with its statistics beside it.
    with atomic_path(pkl_path) as tmp:
        norm.save(str(tmp))
    with atomic_path(zip_path) as tmp:
        tmp.write_bytes(buf.getvalue())
    write_manifest(out, cfg)
    return zip_path


def write_manifest(out: Path, cfg: TrainConfig, extra: dict | None = None) -> None:
    """``manifest.json``: config, seed, versions, commit and the sha256 of every file."""
    files = {
        p.name: sha256(p)
        for p in sorted(out.iterdir())
        if p.is_file() and p.suffix in (".zip", ".pkl", ".pt", ".json")
        and p.name != "manifest.json"
    }
    from quad_env.params import DEFAULT_PARAMS, describe
    from quad_env.task import DEFAULT_ACTION_SCALE  # the training env's scale

    manifest = {
        "config": {**cfg.to_dict(), "action_scale": list(DEFAULT_ACTION_SCALE)},
        "nominal_params": describe(DEFAULT_PARAMS),
        "seed": cfg.seed,
        "versions": package_versions(),
        "commit": git_commit(),
        "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "files": files,
    }
    previous = out / "manifest.json"
    if extra is None and previous.exists():
        # Later saves of a resumed run keep what it was resumed with.
        kept = json.loads(previous.read_text()).get("resume_overrides")
        extra = {"resume_overrides": kept} if kept else None
    if extra:
        manifest.update(extra)
    atomic_write_json(out / "manifest.json", manifest)


def evaluate_during_training(model, norm, cfg: TrainConfig) -> dict[str, float]:
    """Deterministic policy on the validation seeds of the training scenario.

    Validation seeds (``eval_seed``…) differ from the test seeds of ``quadfibs compare``
    and from the training streams (quad_env.seeds), so picking a checkpoint by ``eval.csv``
    selects on neither. ``score_3d``: mean failure-aware 3-D RMSE over all episodes.
    """
    from quad_env.metrics import PAPER_T_SKIP
    from quad_env.rollout import rollout

    seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    roll = rollout(_compensator_from(model, norm, cfg), cfg.scenario, seeds)
    return {"score_3d": roll.mean_score(PAPER_T_SKIP), "success_rate": float(roll.completed.mean())}


def reference_scores(cfg: TrainConfig) -> dict[str, float]:
    """Zero and fuzzy compensators on the same validation seeds (the learning curve's lines)."""
    from baselines import FuzzyCompensator, ZeroCompensator
    from quad_env.metrics import PAPER_T_SKIP
    from quad_env.rollout import rollout
    from quad_env.task import DEFAULT_ACTION_SCALE

    seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    out = {}
    for name, comp in (("zero", ZeroCompensator()),
                       ("fuzzy", FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE))):
        roll = rollout(comp, cfg.scenario, seeds, observation=cfg.observation)
        out[f"{name}_score_3d"] = roll.mean_score(PAPER_T_SKIP)
        out[f"{name}_success_rate"] = float(roll.completed.mean())
    return out


def append_eval_row(path: Path, row: dict[str, float], references: dict[str, float]) -> None:
    rows = []
    if path.exists():
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    keys = ("zero_score_3d", "fuzzy_score_3d", "zero_success_rate", "fuzzy_success_rate")
    rows.append({"steps": row["steps"], "score_3d": row["score_3d"],
                 "success_rate": row["success_rate"],
                 **{k: references.get(k, float("nan")) for k in keys}})
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, text.getvalue())


RESUME_OVERRIDABLE = ("total_timesteps", "progress", "checkpoint_every", "eval_episodes",
                      "torch_threads")
"""Settings a resumed run may change; the others define the run and stay as saved."""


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
    base = TrainConfig.from_dict(saved)
    changed = {k: v for k, v in (overrides or {}).items()
               if k in saved and getattr(base, k) != (tuple(v) if k == "net_arch" else v)}
    fixed = sorted(k for k in changed if k not in RESUME_OVERRIDABLE)
    if fixed:
        raise ValueError(f"a resumed run keeps its own {fixed} (saved: "
                         f"{ {k: saved[k] for k in fixed} }); valid overrides on --resume: "
                         f"{', '.join(RESUME_OVERRIDABLE)}")
    return dataclasses.replace(base, **changed), changed


def check_run_dir(out: str | Path) -> Path:
    """Fail before any work unless ``out`` can hold a training run (a folder, writable)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file; valid: a folder for the run")
    parent = out
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    import os

    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--out {str(out)!r}: cannot write in {str(parent)!r}")
    return out


def train(cfg: TrainConfig, out: str | Path, resume: bool = False,
          overrides: dict[str, Any] | None = None) -> Path:
    """Train (or resume) and return the exported weights-only policy path ``out/policy.pt``.

    With ``resume`` and a checkpoint in ``out`` the run continues with its *saved* config;
    ``overrides`` (only :data:`RESUME_OVERRIDABLE` fields) are applied, printed and recorded
    in the manifest under ``resume_overrides``; ``cfg`` is used only when there is nothing to
    resume. A run interrupted by Ctrl-C writes a checkpoint at its current step first.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policy import save_weights

    out = check_run_dir(out)
    checkpoints = list_checkpoints(out) if out.exists() else []
    changed: dict[str, Any] = {}
    if resume and checkpoints:
        cfg, changed = resumed_config(out, overrides)
        print(f"resuming {out} at {checkpoints[-1][0]:,} steps with its saved config"
              + (f"; overridden: {changed}" if changed else ""), file=sys.stderr)
    elif overrides:
        cfg = dataclasses.replace(cfg, **overrides)
    rollout = cfg.n_steps * cfg.n_envs
    if cfg.total_timesteps % rollout:
        print(f"PPO trains in whole rollouts of {rollout:,} steps: {cfg.total_timesteps:,} "
              f"becomes {-(-cfg.total_timesteps // rollout) * rollout:,}", file=sys.stderr)
    torch.set_num_threads(cfg.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    tb = str(out / "tb")
    if resume and checkpoints:
        steps, zip_path = checkpoints[-1]
        from agents.policy import vecnormalize_path

        base = make_env(cfg).venv
        env = VecNormalize.load(str(vecnormalize_path(zip_path)), base)
        model = PPO.load(zip_path, env=env, device="cpu", tensorboard_log=tb)
        model.set_random_seed(cfg.seed + steps)  # mapped to the training stream (seeds.py)
        remaining = cfg.total_timesteps - model.num_timesteps
        reset = False
    else:
        if resume:
            print(f"no checkpoint in {out}; starting a new run", file=sys.stderr)
        env = make_env(cfg)
        model = make_model(cfg, env, tb)
        remaining = cfg.total_timesteps
        reset = True
    refs_path = out / "references.json"
    if refs_path.exists():
        references = json.loads(refs_path.read_text())
    else:
        references = reference_scores(cfg)
        atomic_write_json(refs_path, references)
    extra = {"resume_overrides": changed} if changed else None
    write_manifest(out, cfg, extra)
    callback = _make_callback(cfg, out, references)
    if remaining > 0:
        try:
            model.learn(remaining, callback=callback, reset_num_timesteps=reset,
                        progress_bar=cfg.progress, tb_log_name="PPO")
        except KeyboardInterrupt:
            norm = model.get_vec_normalize_env()
            if not list_checkpoints(out) or list_checkpoints(out)[-1][0] != model.num_timesteps:
                save_checkpoint(model, norm, out, cfg, model.num_timesteps)
            print(f"interrupted: checkpoint at {model.num_timesteps:,} steps in {out}; "
                  "continue with --resume", file=sys.stderr)
            raise
    norm = model.get_vec_normalize_env()
    saved = list_checkpoints(out)
    if not saved or saved[-1][0] != model.num_timesteps:
        save_checkpoint(model, norm, out, cfg, model.num_timesteps)
        row = evaluate_during_training(model, norm, cfg)
        row["steps"] = model.num_timesteps
        append_eval_row(out / "eval.csv", row, references)
    policy, _ = save_weights(model, norm, out / "policy.pt", cfg.observation,
                             norm.venv.action_scale.tolist(),
                             extra={"steps": int(model.num_timesteps), "config": cfg.to_dict()})
    export_selected(out, cfg)
    write_manifest(out, cfg)
    env.close()
    return policy


SELECTED = "selected_policy.pt"
"""The checkpoint chosen on validation seeds, exported weights-only (what gets shipped)."""


def select_checkpoint(out: str | Path) -> tuple[int, dict[str, str]]:
    """The checkpoint with the lowest mean failure-aware score on the validation seeds.

    Read from ``eval.csv`` (validation seeds only, never test seeds); ties go to the later
    checkpoint. Returns its step count and its eval row.
    """
    with open(Path(out) / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{out}/eval.csv has no evaluation rows")
    best = min(reversed(rows), key=lambda r: float(r["score_3d"]))
    return int(best["steps"]), best


def export_selected(out: str | Path, cfg: TrainConfig) -> Path:
    """Export the validation-selected checkpoint as ``out/selected_policy.pt`` (+ .json)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policy import save_weights, vecnormalize_path

    out = Path(out)
    steps, row = select_checkpoint(out)
    zip_path = out / f"{cfg.prefix}_{steps}_steps.zip"
    model = PPO.load(zip_path, device="cpu")
    norm = VecNormalize.load(str(vecnormalize_path(zip_path)), make_env(cfg).venv)
    reason = (f"lowest mean failure-aware score on the {cfg.eval_episodes} validation episodes "
              f"(seeds {cfg.eval_seed}…) of {cfg.scenario}: {float(row['score_3d']):.4f} m, "
              f"success {float(row['success_rate']):.3f}")
    path, _ = save_weights(model, norm, out / SELECTED, cfg.observation,
                           norm.venv.action_scale.tolist(),
                           extra={"steps": steps, "config": cfg.to_dict(), "selected_by": reason,
                                  "trained_steps": int(list_checkpoints(out)[-1][0])})
    norm.venv.close()
    return path
