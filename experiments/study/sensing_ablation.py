"""Which part of sensing moves a contender: the families' sensing switched off group by group.

``python -m experiments.study.sensing_ablation --out results/sensing-ablation`` flies bare IBS
and the default observer (or ``--compensators``) on the first 128 test episodes of each
family in ``--scenarios`` (default: the moving-air families and ``sense-onboard``), with the
family's own sensing, with none (the true state), and with only one group of it kept —
noise, bias, latency, the estimator's position and velocity noise, the attitude and gyro
noise. Writes ``ablation.json`` (one record per family × variant × contender: mean
failure-aware score [m], success, failure reasons) and ``ablation.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from experiments.arguments import positive_int
from experiments.compensators import make_compensator
from quad_env.episodes.scenarios import get_scenario
from quad_env.episodes.seeds import TEST_SEED
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.physics.sensing import FIELDS
from quad_env.runs.rollout import rollout_many

VARIANTS: dict[str, tuple[str, ...] | None] = {
    "as drawn": None,
    "none (true state)": (),
    "noise only": tuple(f for f in FIELDS if f.endswith("_noise")),
    "bias only": tuple(f for f in FIELDS if f.endswith("_bias")),
    "latency only": ("estimator_latency", "imu_latency"),
    "position + velocity noise only": ("position_noise", "velocity_noise"),
    "attitude + gyro noise only": ("attitude_noise", "rate_noise"),
}
"""Sensing variants: the fields kept from the family (None: all of them, as the family draws)."""
SCENARIOS = ("air-breeze", "air-turbulent", "sense-onboard")


def variant(scenario, keep: tuple[str, ...] | None):
    """``scenario`` with only the sensing fields in ``keep`` (None: all) left as drawn."""
    if keep is None:
        return scenario
    return dataclasses.replace(scenario, **{f: (0.0, 0.0) for f in FIELDS if f not in keep})


def ablate(scenarios=SCENARIOS, compensators=("zero", "dob"), episodes: int = 128,
           seed: int = TEST_SEED) -> list[dict[str, Any]]:
    """One record per family × variant × contender (``VARIANTS``), on the same episodes."""
    seeds = list(range(seed, seed + episodes))
    records = []
    for fam in scenarios:
        base = get_scenario(fam)
        for label, keep in VARIANTS.items():
            scen = variant(base, keep)
            rolls = rollout_many({n: make_compensator(n) for n in compensators}, scen, seeds)
            for name, roll in rolls.items():
                failed = np.asarray(roll.reasons)[~roll.completed]
                records.append({"scenario": fam, "sensing": label, "compensator": name,
                                "episodes": episodes, "score_3d_mean": roll.mean_score(2.0),
                                "success_rate": roll.success_rate,
                                "failures": dict(Counter(str(r) for r in failed))})
                print(f"{fam:14s} {label:32s} {name:8s} {roll.mean_score(2.0):.3f} m  "
                      f"{100 * roll.success_rate:5.1f} %", flush=True)
    return records


def markdown(records: list[dict[str, Any]]) -> str:
    names = list(dict.fromkeys(r["compensator"] for r in records))
    lines = ["| family | sensing | " + " | ".join(f"`{n}` score [m] (success)" for n in names)
             + " |", "|---|---|" + "---|" * len(names)]
    by = {(r["scenario"], r["sensing"], r["compensator"]): r for r in records}
    for fam, label in dict.fromkeys((r["scenario"], r["sensing"]) for r in records):
        cells = [f"{by[fam, label, n]['score_3d_mean']:.3f} "
                 f"({100 * by[fam, label, n]['success_rate']:.1f} %)" for n in names]
        lines.append(f"| `{fam}` | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.study.sensing_ablation",
                                description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--compensators", nargs="+", default=["zero", "dob"])
    p.add_argument("--episodes", type=positive_int, default=128)
    p.add_argument("--out", type=Path, default=Path("results/sensing-ablation"))
    args = p.parse_args(argv)
    records = ablate(args.scenarios, args.compensators, args.episodes)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out / "ablation.json", records)
    atomic_write_text(args.out / "ablation.md", "# Sensing, group by group\n\n"
                      f"`python -m experiments.study.sensing_ablation --out {args.out}`; first "
                      f"{args.episodes} test episodes of each family.\n\n" + markdown(records))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
