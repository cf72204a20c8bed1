"""PPO training of the residual compensator (README, The learned residual).

Reads top to bottom: the batched env behind the SB3 adapter and VecNormalize, PPO with a
residual-friendly start (zero action mean, low log-std: an untrained policy is the bare IBS),
a callback that checkpoints and evaluates on validation seeds beside the zero and fuzzy
compensators, resume from the last checkpoint. The config is in :mod:`agents.config`, the run
folder in :mod:`agents.checkpoints`, validation and selection in :mod:`agents.validation`.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common import callbacks  # also tqdm.rich, with SB3's warning filter
from stable_baselines3.common.vec_env import VecNormalize

from agents.asymmetric import AsymmetricPolicy
from agents.checkpoints import (
    check_run_dir,
    list_checkpoints,
    previous_resumes,
    save_checkpoint,
    vecnormalize_path,
    write_manifest,
)
from agents.config import RESUME_OVERRIDABLE, TrainConfig, load_toml, resumed_config
from agents.policy import save_weights
from agents.validation import (
    PHASE_COLUMNS,
    append_eval_row,
    evaluate_during_training,
    export_selected,
    read_eval_rows,
    reference_scores,
    select_checkpoint,
    validate_missing,
)
from agents.vec_env import make_env
from quad_env.envs.observation import OBS_BASE
from quad_env.io import atomic_write_json

__all__ = ["RESUME_OVERRIDABLE", "TrainConfig", "list_checkpoints", "load_toml", "make_env",
           "make_model", "resumed_config", "select_checkpoint", "train"]


def linear_schedule(initial: float):
    """Learning rate decaying linearly from ``initial`` to 0 over the run."""

    def schedule(progress_remaining: float) -> float:
        return initial * progress_remaining

    return schedule


class BatchedPPO(PPO):
    """SB3's PPO with its per-step bookkeeping over the sub-envs that ended only.

    SB3 scans every sub-env's info dict each step for episode statistics; with a thousand
    sub-envs that scan costs about as much as the policy's forward pass, and only the ended
    ones carry any (the adapter's ``info["episode"]``). The learning is SB3's, bit for bit.

    Building or loading one also turns torch's argument checks of its distributions off in
    this process (they check every Gaussian the policy builds, twice per sample; the values
    are the same). It times its rollout collection and updates (:meth:`phase_seconds`).
    """

    def _setup_model(self) -> None:
        torch.distributions.Distribution.set_default_validate_args(False)
        super()._setup_model()
        self._phase_reset()

    def _phase_reset(self) -> None:
        # _paused: seconds inside a collection spent validating or writing checkpoints.
        self._collect_wall = self._update_wall = self._paused = self._validate = 0.0
        self._collecting_since: float | None = None

    def collect_rollouts(self, *args, **kwargs):
        # Timed for eval.csv's phase columns; the callback's validation runs inside it.
        self._collecting_since = time.perf_counter()
        try:
            return super().collect_rollouts(*args, **kwargs)
        finally:
            self._collect_wall += time.perf_counter() - self._collecting_since
            self._collecting_since = None

    def train(self) -> None:
        t0 = time.perf_counter()
        try:
            super().train()
        finally:
            self._update_wall += time.perf_counter() - t0

    def add_validation(self, seconds: float) -> None:
        """Count ``seconds`` of validation (inside a rollout's collection or outside it)."""
        self._validate += seconds
        self.add_pause(seconds)

    def add_pause(self, seconds: float) -> None:
        """Take ``seconds`` spent on something else (a checkpoint) out of the collection."""
        if self._collecting_since is not None:
            self._paused += seconds

    def phase_seconds(self) -> dict[str, float]:
        """:data:`agents.validation.PHASES` seconds of this process so far."""
        collect = self._collect_wall - self._paused
        if self._collecting_since is not None:
            collect += time.perf_counter() - self._collecting_since
        return {"collect": collect, "update": self._update_wall, "validate": self._validate}

    def _update_info_buffer(self, infos, dones=None) -> None:
        if dones is None:
            return super()._update_info_buffer(infos, dones)
        ended = np.flatnonzero(dones)
        return super()._update_info_buffer([infos[i] for i in ended], np.asarray(dones)[ended])


def make_model(cfg: TrainConfig, env, tensorboard_log: str | None):
    """PPO with the residual-friendly start: zero action mean head, low initial log-std."""
    arch = list(cfg.net_arch)
    policy_kwargs = dict(net_arch=dict(pi=arch, vf=arch), log_std_init=cfg.log_std_init)
    if cfg.asymmetric_critic:
        policy_kwargs["actor_inputs"] = OBS_BASE
    model = BatchedPPO(
        AsymmetricPolicy if cfg.asymmetric_critic else "MlpPolicy",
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
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_log,
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    return model


def run_end(cfg: TrainConfig, start: int) -> int:
    """The step count a run from ``start`` ends at: PPO trains in whole rollouts."""
    rollout = cfg.n_steps * cfg.n_envs
    return start + max(0, -(-(cfg.total_timesteps - start) // rollout)) * rollout


def _progress_bar(end: int):
    """SB3's progress bar, counting to the step the run really ends at, not the budget."""
    class Bar(callbacks.ProgressBarCallback):
        def _on_training_start(self) -> None:
            self.pbar = callbacks.tqdm(total=end - self.model.num_timesteps)

    return Bar()


def _seconds_before(out: Path) -> dict[str, float]:
    """Seconds of this run's earlier processes (resumes), by eval.csv column.

    ``wall_s`` and the phase columns, each its largest value so far (0 for a new run, or for
    a column an older file lacks).
    """
    rows = read_eval_rows(out / "eval.csv")
    before = {}
    for column in ("wall_s", *PHASE_COLUMNS):
        seen = [float(r.get(column) or "nan") for r in rows]
        before[column] = max((v for v in seen if v == v), default=0.0)
    return before


def _wall_clock(before: float):
    """Seconds of training so far, ``before`` (earlier processes) included: ``wall_s``."""
    t0 = time.perf_counter()
    return lambda: before + time.perf_counter() - t0


def _validated(model, norm, cfg: TrainConfig, clock, before: dict[str, float]) -> dict:
    """The validation row of the model now, with ``wall_s`` and the phase columns."""
    t0 = time.perf_counter()
    row = evaluate_during_training(model, norm, cfg)
    model.add_validation(time.perf_counter() - t0)
    row["wall_s"] = round(clock(), 3)
    for k, v in model.phase_seconds().items():
        row[f"{k}_s"] = round(before[f"{k}_s"] + v, 3)
    return row


def _make_callback(cfg: TrainConfig, out: Path, references: dict[str, float], clock, before):
    """The SB3 callback that checkpoints and validates (a closure over the run's config)."""
    class CheckpointEvalCallback(callbacks.BaseCallback):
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
            t0 = time.perf_counter()
            save_checkpoint(self.model, norm, out, cfg, steps)
            self.model.add_pause(time.perf_counter() - t0)  # checkpoint writing: "other"
            row = _validated(self.model, norm, cfg, clock, before)
            row["steps"] = steps
            t0 = time.perf_counter()
            append_eval_row(out / "eval.csv", row, references)
            self.model.add_pause(time.perf_counter() - t0)
            for k, v in row.items():
                if k != "steps":
                    self.logger.record(f"eval/{k}", v)

    return CheckpointEvalCallback()


def train(cfg: TrainConfig, out: str | Path, resume: bool = False,
          overrides: dict[str, Any] | None = None) -> Path:
    """Train (or resume) and return the exported weights-only policy path ``out/policy.pt``.

    With ``resume`` and a checkpoint in ``out`` the run continues with its *saved* config;
    ``overrides`` (only :data:`RESUME_OVERRIDABLE` fields) are applied, printed and recorded
    in the manifest under ``resume_overrides``; ``cfg`` is used only when there is nothing to
    resume. A run interrupted by Ctrl-C writes a checkpoint at its current step first.
    """
    out = check_run_dir(out)
    checkpoints = list_checkpoints(out) if out.exists() else []
    if resume and not checkpoints:
        raise ValueError(f"--resume: no checkpoint in {str(out)!r} (a run folder holds "
                         "rl_model_<steps>_steps.zip); to start a new run, leave out --resume")
    changed: dict[str, Any] = {}
    if resume and checkpoints:
        cfg, changed = resumed_config(out, overrides)
        print(f"resuming {out} at {checkpoints[-1][0]:,} steps with its saved config"
              + (f"; overridden: {changed}" if changed else ""), file=sys.stderr)
    elif overrides:
        cfg = dataclasses.replace(cfg, **overrides)
    if not resume and checkpoints:
        raise ValueError(f"--out {str(out)!r} already holds a training run "
                         f"({checkpoints[-1][0]:,} steps); continue it with --resume or "
                         "choose a new folder")
    torch.set_num_threads(cfg.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    before = _seconds_before(out)
    clock = _wall_clock(before["wall_s"])
    tb = str(out / "tb")
    if resume and checkpoints:
        steps, zip_path = checkpoints[-1]
        base = make_env(cfg).venv
        env = VecNormalize.load(str(vecnormalize_path(zip_path)), base)
        model = BatchedPPO.load(zip_path, env=env, device="cpu", tensorboard_log=tb)
        model.set_random_seed(cfg.seed + steps)  # mapped to the training stream (seeds.py)
        remaining = cfg.total_timesteps - model.num_timesteps
        reset = False
    else:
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
    extra: dict[str, Any] = {"resume_overrides": changed} if changed else {}
    if resume and checkpoints:
        # Every resume point stays on record (a sweep's driver reports the same number).
        extra["resumed_at_steps"] = [*previous_resumes(out), int(checkpoints[-1][0])]
    write_manifest(out, cfg, extra or None)
    start = int(model.num_timesteps)
    end = run_end(cfg, start)
    if end != max(cfg.total_timesteps, start):
        print(f"PPO trains in whole rollouts of {cfg.n_steps * cfg.n_envs:,} steps: this run "
              f"ends at {end:,} steps (budget {cfg.total_timesteps:,})", file=sys.stderr)
    if resume and checkpoints:
        t0 = time.perf_counter()
        late = validate_missing(out, cfg, references)
        model.add_validation(time.perf_counter() - t0)
        if late:
            print(f"validated checkpoint(s) at {', '.join(f'{s:,}' for s in late)} steps, "
                  "which had no eval.csv row (the run stopped before writing it)",
                  file=sys.stderr)
    callback = _make_callback(cfg, out, references, clock, before)
    if remaining > 0:
        try:
            callbacks = [callback, _progress_bar(end)] if cfg.progress else [callback]
            model.learn(remaining, callback=callbacks, reset_num_timesteps=reset,
                        progress_bar=False, tb_log_name="PPO")
        except KeyboardInterrupt:
            norm = model.get_vec_normalize_env()
            saved = list_checkpoints(out)
            if not saved or saved[-1][0] != model.num_timesteps:
                save_checkpoint(model, norm, out, cfg, model.num_timesteps)
            print(f"interrupted: checkpoint at {model.num_timesteps:,} steps in {out}; "
                  "continue with --resume", file=sys.stderr)
            raise
    norm = model.get_vec_normalize_env()
    saved = list_checkpoints(out)
    if not saved or saved[-1][0] != model.num_timesteps:
        save_checkpoint(model, norm, out, cfg, model.num_timesteps)
        row = _validated(model, norm, cfg, clock, before)
        row["steps"] = model.num_timesteps
        append_eval_row(out / "eval.csv", row, references)
    policy, _ = save_weights(model, norm, out / "policy.pt", cfg.observation,
                             norm.venv.action_scale.tolist(),
                             extra={"steps": int(model.num_timesteps), "config": cfg.to_dict()},
                             action_filter_tau=cfg.action_filter_tau, history=cfg.history,
                             base=cfg.base_spec())
    export_selected(out, cfg)
    write_manifest(out, cfg)
    env.close()
    return policy
