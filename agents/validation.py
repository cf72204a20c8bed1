"""Validation during training: scores on validation seeds, ``eval.csv``, the selected policy.

Validation seeds (``TrainConfig.eval_seed``…) are neither test seeds nor training streams
(quad_env.episodes.seeds): choosing a checkpoint by them never selects on the test set.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from agents.checkpoints import SELECTED, list_checkpoints, vecnormalize_path
from agents.config import TrainConfig
from agents.contenders import REFERENCES as CONTENDER_REFERENCES
from agents.contenders import REGISTRY
from agents.policy import PPOCompensator, export_config, policy_layers, save_weights
from agents.selection import RULE, common_reference, select
from agents.vec_env import make_env
from quad_env.envs.task import DEFAULT_ACTION_SCALE
from quad_env.io import atomic_write_text
from quad_env.runs.metrics import PAPER_T_SKIP
from quad_env.runs.rollout import rollout

__all__ = ["PHASES", "PHASE_COLUMNS", "REFERENCES", "SELECTED", "SELECTION_RULE", "append_eval_row",
           "evaluate_during_training", "export_selected", "read_eval_rows", "reference_scores",
           "select_checkpoint", "validate_missing"]


def _compensator_from(model, norm, cfg: TrainConfig):
    config = export_config(model, norm, cfg.observation, norm.venv.action_scale.tolist(),
                           cfg.action_filter_tau, norm.venv.dt, history=cfg.history,
                           base=cfg.base_spec())
    return PPOCompensator(policy_layers(model), config)


def evaluate_during_training(model, norm, cfg: TrainConfig) -> dict[str, float]:
    """Deterministic policy on the validation seeds of the training scenario.

    Validation seeds (``eval_seed``…) differ from the test seeds of ``quadfibs compare``
    and from the training streams (quad_env.episodes.seeds), so picking a checkpoint by ``eval.csv``
    selects on neither. ``score_3d``: mean failure-aware 3-D RMSE over all episodes.
    """
    seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    roll = rollout(_compensator_from(model, norm, cfg), cfg.scenario, seeds)
    return {"score_3d": roll.mean_score(PAPER_T_SKIP), "success_rate": roll.success_rate}


PHASES = ("collect", "update", "validate")
"""Where a run's wall time goes (:class:`agents.train.BatchedPPO` times them): SB3's rollout
collection without the validation and checkpoint writing inside it, PPO's update, validation
(a resume's late validations included); set-up and checkpoint writing are ``wall_s`` minus
their sum."""
PHASE_COLUMNS = tuple(f"{p}_s" for p in PHASES)
"""eval.csv's phase columns (seconds so far, resumes included; absent in older runs)."""

REFERENCES = CONTENDER_REFERENCES
"""The hand-designed lines of a learning curve (the registry's ``reference`` entries: bare IBS,
the paper's fuzzy, the observers, whose score a residual on either starts at)."""


def reference_scores(cfg: TrainConfig) -> dict[str, float]:
    """The :data:`REFERENCES` on the same validation seeds (the learning curve's lines)."""
    seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    out = {}
    for name in REFERENCES:
        roll = rollout(REGISTRY[name].build(DEFAULT_ACTION_SCALE), cfg.scenario, seeds)
        out[f"{name}_score_3d"] = roll.mean_score(PAPER_T_SKIP)
        out[f"{name}_success_rate"] = roll.success_rate
    return out


def read_eval_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of a run's ``eval.csv`` (none if it does not exist yet)."""
    p = Path(path)
    if not p.exists():
        return []
    with open(p, newline="") as f:
        return list(csv.DictReader(f))


def append_eval_row(path: Path, row: dict[str, float], references: dict[str, float]) -> None:
    """Add a checkpoint's validation row to ``eval.csv`` (rows kept in step order)."""
    rows = read_eval_rows(path)
    keys = (*(f"{n}_score_3d" for n in REFERENCES), *(f"{n}_success_rate" for n in REFERENCES))
    rows.append({"steps": row["steps"], "score_3d": row["score_3d"],
                 "success_rate": row["success_rate"],
                 **{k: references.get(k, float("nan")) for k in keys},
                 "wall_s": row.get("wall_s", float("nan")),
                 **{k: row[k] for k in PHASE_COLUMNS if k in row}})
    rows.sort(key=lambda r: int(r["steps"]))  # stable: a step evaluated twice keeps its order
    text = io.StringIO()
    fields = list(dict.fromkeys(k for r in rows for k in r))  # an older file lacks wall_s
    writer = csv.DictWriter(text, fieldnames=fields, restval="nan")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, text.getvalue())


def validate_missing(out: Path, cfg: TrainConfig, references: dict[str, float]) -> list[int]:
    """Validate every checkpoint in ``out`` that has no ``eval.csv`` row; returns their steps.

    A run stopped between writing a checkpoint and its validation row (a kill, a lost node)
    would otherwise leave that checkpoint out of selection for good.
    """
    done = {int(r["steps"]) for r in read_eval_rows(out / "eval.csv")}
    missing = [(s, p) for s, p in list_checkpoints(out) if s not in done]
    if not missing:
        return []
    base = make_env(cfg).venv
    for steps, zip_path in missing:
        norm = VecNormalize.load(str(vecnormalize_path(zip_path)), base)
        row = evaluate_during_training(PPO.load(zip_path, device="cpu"), norm, cfg)
        row["steps"] = steps
        append_eval_row(out / "eval.csv", row, references)
    base.close()
    return [s for s, _ in missing]


SELECTION_RULE = RULE
"""The rule that picks a run's checkpoint (:data:`agents.selection.RULE`)."""


def select_checkpoint(out: str | Path) -> tuple[int, dict[str, str]]:
    """The checkpoint :func:`agents.selection.select` picks from ``eval.csv``.

    Validation seeds only; bare IBS's success on the same episodes is the guard's reference.
    Returns its step count and its eval row (its ``success_rate`` shows whether it passed).
    """
    rows = read_eval_rows(Path(out) / "eval.csv")
    if not rows:
        raise ValueError(f"{out}/eval.csv has no evaluation rows")
    ref = common_reference((r.get("zero_success_rate", "nan") for r in rows),
                           f"{out}/eval.csv")
    best = select(rows, ref, score=lambda r: r["score_3d"], success=lambda r: r["success_rate"])
    return int(best["steps"]), best


def export_selected(out: str | Path, cfg: TrainConfig) -> Path:
    """Export the validation-selected checkpoint as ``out/selected_policy.pt`` (+ .json)."""
    out = Path(out)
    steps, row = select_checkpoint(out)
    zip_path = out / f"{cfg.prefix}_{steps}_steps.zip"
    model = PPO.load(zip_path, device="cpu")

    norm = VecNormalize.load(str(vecnormalize_path(zip_path)), make_env(cfg).venv)
    ibs = float(row.get("zero_success_rate", "nan"))
    reason = (f"{SELECTION_RULE}, on the {cfg.eval_episodes} validation episodes "
              f"(seeds {cfg.eval_seed}…) of {cfg.scenario}: {float(row['score_3d']):.4f} m, "
              f"success {float(row['success_rate']):.3f} (bare IBS {ibs:.3f})"
              + ("" if not float(row["success_rate"]) < ibs else
                 "; no checkpoint reached bare IBS's success"))
    path, _ = save_weights(model, norm, out / SELECTED, cfg.observation,
                           norm.venv.action_scale.tolist(),
                           extra={"steps": steps, "config": cfg.to_dict(), "selected_by": reason,
                                  "trained_steps": int(list_checkpoints(out)[-1][0])},
                           action_filter_tau=cfg.action_filter_tau, history=cfg.history,
                           base=cfg.base_spec())
    norm.venv.close()
    return path
