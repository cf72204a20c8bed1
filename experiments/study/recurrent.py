"""RecurrentPPO (sb3-contrib) as the residual on the observer: one study (issue 34).

``python -m experiments.study.recurrent --out results/recurrent --runs runs/recurrent`` trains,
for each seed, sb3-contrib's ``RecurrentPPO`` (``MlpLstmPolicy``: an LSTM of 64 and one layer
of 64) on the training family ``train-air`` with the observer inside the env (observation
``base``, the action-rate penalty and sweep-dob's learning rate and exploration), validates
every ``--every`` steps on 256 validation episodes through the slot's ``sb3:`` path, and keeps
the checkpoint the one selection rule picks (:func:`agents.selection.select`).
It writes each run's ``eval.csv`` and ``study.json``/``study.md``: the curves, the chosen
checkpoints, and the crossed-bootstrap interval of the runs' chosen checkpoints against the
observer on the validation episodes. Run folders (zips) stay under ``--runs``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.config import TrainConfig
from agents.sb3_policy import load_sb3
from agents.vec_env import make_env
from experiments.arguments import positive_int
from experiments.compensators import make_compensator
from experiments.evaluation.stats import run_level_iqm_difference
from experiments.study.tune import guarded_best
from quad_env.episodes.seeds import VALIDATION_SEED
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.runs.metrics import PAPER_T_SKIP
from quad_env.runs.rollout import rollout_many


def config(seed: int, n_envs: int = 64) -> TrainConfig:
    """The run's environment options (the recurrent residual on the observer)."""
    return TrainConfig(scenario="train-air", observation="base", base="dob", seed=seed,
                       n_envs=n_envs, action_rate_weight=10.0, learning_rate=5e-5,
                       log_std_init=-3.0)


def _save(model, venv, folder: Path, cfg: TrainConfig) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    venv.save(str(folder / "model_vecnormalize.pkl"))
    task = cfg.task_kwargs()
    base = ({"base": task["base"], "base_gains": task["base_gains"].to_dict()}
            if task else {})
    meta = {"config": {"observation": cfg.observation, "scenario": cfg.scenario,
                       "action_scale": [float(x) for x in venv.venv.action_scale], **base}}
    atomic_write_text(folder / "manifest.json", json.dumps(meta) + "\n")
    return folder / "model.zip"


def train_run(seed: int, steps: int, every: int, runs: Path, val_seeds, reference: dict,
              n_envs: int = 64, n_steps: int = 128, log=print) -> list[dict[str, Any]]:
    """One seed: train, validate at each checkpoint; the rows of its ``eval.csv``."""
    import torch
    from sb3_contrib import RecurrentPPO

    torch.set_num_threads(1)
    cfg = config(seed, n_envs)
    venv = make_env(cfg)
    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=n_steps,
                         batch_size=min(2048, n_steps * n_envs), n_epochs=5,
                         learning_rate=cfg.learning_rate, gamma=cfg.gamma, seed=seed,
                         device="cpu", verbose=0,
                         policy_kwargs=dict(lstm_hidden_size=64, net_arch=[64],
                                            log_std_init=cfg.log_std_init))
    rows, t0 = [], time.perf_counter()
    for done in range(every, steps + 1, every):
        model.learn(every, reset_num_timesteps=False)
        zip_path = _save(model, venv, runs / f"seed-{seed}" / f"step-{done}", cfg)
        roll = rollout_many({"rppo": load_sb3(zip_path)}, cfg.scenario, val_seeds)["rppo"]
        rows.append({"seed": seed, "steps": done, "score_3d": roll.mean_score(PAPER_T_SKIP),
                     "success_rate": roll.success_rate,
                     "scores": roll.score(PAPER_T_SKIP).tolist(),
                     "wall_s": time.perf_counter() - t0,
                     "dob_score_3d": reference["dob"]["score_3d"]})
        log(f"seed {seed} at {done}: {rows[-1]['score_3d']:.4f} m, success "
            f"{100 * rows[-1]['success_rate']:.1f} % (dob {reference['dob']['score_3d']:.4f})"
            f", {rows[-1]['wall_s']:.0f} s")
    return rows


def run(out: Path, runs: Path, seeds=range(5), steps: int = 1_572_864, every: int = 262_144,
        episodes: int = 256, n_envs: int = 64, n_steps: int = 128,
        log=print) -> dict[str, Any]:
    """The study; writes ``study.json``, ``study.md`` and ``seed-N/eval.csv`` under ``out``."""
    val = range(VALIDATION_SEED, VALIDATION_SEED + episodes)
    refs = rollout_many({"zero": make_compensator("zero"), "dob": make_compensator("dob")},
                        "train-air", val)
    reference = {k: {"score_3d": v.mean_score(PAPER_T_SKIP),
                     "success_rate": v.success_rate,
                     "scores": v.score(PAPER_T_SKIP).tolist()} for k, v in refs.items()}
    out = Path(out)
    chosen, curves = [], {}
    for seed in seeds:
        rows = train_run(seed, steps, every, Path(runs), val, reference, n_envs, n_steps, log)
        curves[seed] = rows
        best = guarded_best(rows, reference["zero"]["success_rate"], score="score_3d")
        chosen.append(best)
        path = out / f"seed-{seed}" / "eval.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        fields = ["seed", "steps", "score_3d", "success_rate", "dob_score_3d", "wall_s"]
        tmp = path.with_suffix(".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        tmp.replace(path)
    interval = run_level_iqm_difference(np.array([c["scores"] for c in chosen]),
                                        np.array([reference["dob"]["scores"]]))
    result = {"scenario": "train-air", "validation_seeds": [val[0], val[-1]],
              "budget": {"steps_per_run": steps, "every": every, "n_envs": n_envs,
                         "seeds": list(seeds),
                         "wall_s": [curves[s][-1]["wall_s"] for s in seeds]},
              "reference": {k: {kk: vv for kk, vv in v.items() if kk != "scores"}
                            for k, v in reference.items()},
              "chosen": [{k: v for k, v in c.items() if k != "scores"} for c in chosen],
              "curves": {str(s): [{k: v for k, v in r.items() if k != "scores"} for r in rows]
                         for s, rows in curves.items()},
              "chosen_minus_dob": interval}
    atomic_write_json(out / "study.json", result)
    atomic_write_text(out / "study.md", markdown(result))
    return result


def markdown(result: dict[str, Any]) -> str:
    b, ref, d = result["budget"], result["reference"], result["chosen_minus_dob"]
    lines = ["# RecurrentPPO, the residual on the observer (`train-air` validation)", "",
             f"Budget per run: {b['steps_per_run']:,} steps ({b['n_envs']} envs), validated "
             f"every {b['every']:,} on 256 episodes (seeds {result['validation_seeds'][0]}–"
             f"{result['validation_seeds'][1]}); wall "
             f"{min(b['wall_s']):.0f}–{max(b['wall_s']):.0f} s per run. Bare IBS "
             f"{ref['zero']['score_3d']:.4f} m, the observer {ref['dob']['score_3d']:.4f} m.", "",
             f"Chosen checkpoints minus `dob` (IQM over runs, crossed bootstrap): "
             f"{d['estimate']:+.4f} m [{d['ci95'][0]:+.4f}, {d['ci95'][1]:+.4f}].", "",
             "| seed | steps | score [m] | success [%] | chosen |", "|---|---|---|---|---|"]
    chosen = {(c["seed"], c["steps"]) for c in result["chosen"]}
    for s, rows in result["curves"].items():
        for r in rows:
            mark = "**yes**" if (r["seed"], r["steps"]) in chosen else ""
            lines.append(f"| {s} | {r['steps']:,} | {r['score_3d']:.4f} | "
                         f"{100 * r['success_rate']:.1f} | {mark} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.study.recurrent",
                                description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("results/recurrent"))
    p.add_argument("--runs", type=Path, default=Path("runs/recurrent"))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--steps", type=positive_int, default=1_572_864)
    p.add_argument("--every", type=positive_int, default=262_144)
    p.add_argument("--episodes", type=positive_int, default=256)
    p.add_argument("--n-envs", type=positive_int, default=64)
    args = p.parse_args(argv)
    if args.every > args.steps:
        p.error(f"--every {args.every} is above --steps {args.steps}; valid: every <= steps")
    run(args.out, args.runs, args.seeds, args.steps, args.every, args.episodes, args.n_envs,
        log=lambda s: print(s, file=sys.stderr, flush=True))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
