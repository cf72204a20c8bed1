"""What a residual does to its base: the residual against the base's own action, per channel.

``python -m experiments.study.residual_mechanism --out results/residual-mechanism`` flies each
residual contender (``--compensators``, default the three on an observer: ``ppo-dob``,
``ppo-asym``, ``student``) on the first 128 test episodes of each family in ``--scenarios``,
in a task running its base, and records at every step of every live episode the base's
action b and the residual r (action units). Per family × contender × channel (x, y, z, ψ) it
writes the mean |b| and |r|, their correlation and the least-squares slope of r on b — the
share of the base's action the residual takes back (−0.3: it cancels 30 % of it) — and
the effective share of the applied action, Σ(b + r)·b / Σ b² (1: the base as it is). Plus the
success rate. And a channel ablation on the same episodes: each residual flown with only its
horizontal (x, y), vertical (z) or yaw (ψ) channels kept (the others zero: the base alone
there), beside its base alone — which channels carry what it changes. Describes the shipped
policies; chooses nothing. Writes ``mechanism.json`` and ``mechanism.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from experiments.arguments import positive_int
from experiments.compensators import make_compensator
from experiments.evaluation.report import markdown_table
from quad_env.envs.task import TrackingTask
from quad_env.episodes.seeds import TEST_SEED
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.runs.metrics import PAPER_T_SKIP
from quad_env.runs.rollout import fly, rollout_many

CHANNELS = ("x", "y", "z", "psi")
"""The action's channels, in order."""
KEEP = {"all": (1, 1, 1, 1), "x, y only": (1, 1, 0, 0), "z only": (0, 0, 1, 0),
        "ψ only": (0, 0, 0, 1), "none (the base alone)": (0, 0, 0, 0)}
"""The channel ablation: which of the residual's channels are kept."""


class Kept:
    """A residual with only some of its channels kept (the others zero)."""

    def __init__(self, comp, keep) -> None:
        self.comp, self.keep = comp, np.asarray(keep, dtype=np.float32)
        for attr in ("observation", "base", "base_gains", "action_scale"):
            setattr(self, attr, getattr(comp, attr, None))

    def reset(self) -> None:
        self.comp.reset()

    def __call__(self, obs):
        return np.asarray(self.comp(obs), dtype=np.float32) * self.keep


SCENARIOS = ("train-air", "air-breeze", "air-turbulent", "sense-onboard")
"""The default families: training, moving air, onboard sensing."""
RESIDUALS = ("ppo-dob", "ppo-asym", "student")
"""The default contenders: the residuals on an observer."""


def residuals(comp, scenario: str, seeds) -> dict[str, Any]:
    """Base actions, residuals and outcomes of ``comp`` on ``seeds`` of ``scenario``."""
    task = TrackingTask(len(seeds), scenario, comp.observation, base=comp.base,
                        base_gains=getattr(comp, "base_gains", None))
    comp.reset()
    base, resid = [], []

    def act(k, obs, alive):
        r = np.clip(np.asarray(comp(obs), dtype=np.float64), -1, 1)
        base.append(task.base_action[alive].copy())
        resid.append(r[alive])
        return r

    alive = fly(task, seeds, act)
    return {"base": np.concatenate(base), "residual": np.concatenate(resid),
            "success": float(alive.mean())}


def channel_stats(base: np.ndarray, resid: np.ndarray) -> list[dict[str, float]]:
    """Per channel: mean |b|, mean |r|, corr(r, b), slope of r on b, effective share."""
    out = []
    for c, name in enumerate(CHANNELS):
        b, r = base[:, c], resid[:, c]
        bb = float(b @ b)
        corr = float(np.corrcoef(b, r)[0, 1]) if b.std() > 0 and r.std() > 0 else 0.0
        out.append({"channel": name, "mean_abs_base": float(np.abs(b).mean()),
                    "mean_abs_residual": float(np.abs(r).mean()), "corr": corr,
                    "slope": float(r @ b) / bb if bb > 0 else 0.0,
                    "effective_share": float(np.clip(b + r, -1, 1) @ b) / bb if bb > 0
                    else 1.0})
    return out


def run(scenarios=SCENARIOS, compensators=RESIDUALS, episodes: int = 128,
        seed: int = TEST_SEED) -> list[dict[str, Any]]:
    seeds = range(seed, seed + episodes)
    records = []
    for fam in scenarios:
        for name in compensators:
            comp = make_compensator(name)
            if getattr(comp, "base", None) is None:
                raise ValueError(f"{name} is not a residual on a base")
            flown = residuals(comp, fam, seeds)
            rolls = rollout_many({k: Kept(make_compensator(name), keep)
                                  for k, keep in KEEP.items()}, fam, list(seeds))
            records.append({"scenario": fam, "compensator": name, "base": comp.base,
                            "episodes": episodes, "success": flown["success"],
                            "channels": channel_stats(flown["base"], flown["residual"]),
                            "ablation": {k: {"score_3d": r.mean_score(PAPER_T_SKIP),
                                             "success_rate": r.success_rate}
                                         for k, r in rolls.items()}})
    return records


def markdown(records: list[dict[str, Any]]) -> str:
    rows = [[f"`{r['scenario']}`", f"`{r['compensator']}` on `{r['base']}`",
             f"{100 * r['success']:.1f} %",
             *(f"{c['slope']:+.2f} / {c['corr']:+.2f} / {c['effective_share']:.2f}"
               for c in r["channels"])] for r in records]
    lines = ["# What the residuals do to their base", "",
             f"First {records[0]['episodes']} test episodes per family; every step of every live "
             "episode. Per channel: the slope of the residual on the base's action / their "
             "correlation / the effective share Σ(b + r)·b / Σ b² of the applied action "
             "(1: the base as it is).", "",
             *markdown_table(["family", "residual", "success", *CHANNELS], rows), "",
             "Channel ablation: mean failure-aware score [m] (success) with only these "
             "channels of the residual kept, on the same episodes.", "",
             *markdown_table(["family", "residual", *KEEP],
                             [[f"`{r['scenario']}`", f"`{r['compensator']}`",
                               *(f"{a['score_3d']:.3f} ({100 * a['success_rate']:.1f} %)"
                                 for a in r["ablation"].values())] for r in records])]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.study.residual_mechanism",
                                description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("results/residual-mechanism"))
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--compensators", nargs="+", default=list(RESIDUALS))
    p.add_argument("--episodes", type=positive_int, default=128)
    args = p.parse_args(argv)
    records = run(args.scenarios, args.compensators, args.episodes)
    atomic_write_json(args.out / "mechanism.json", records)
    atomic_write_text(args.out / "mechanism.md", markdown(records))
    print(markdown(records))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
