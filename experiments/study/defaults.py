"""The hand-designed contenders' defaults, chosen on training-family validation episodes only.

``python -m experiments.study.defaults --out results/defaults`` scores a small grid of each
contender's hand-set parameters — the disturbance observer's horizontal and vertical time
constants and its thrust floor, the fuzzy compensator's position and rate scalings — on the
validation episodes of the training family with moving air and sensing (``train-air``; never
a held-out family, never the test stream), all on the same episodes, and picks by the rule the
learned side's checkpoints are picked by (:func:`agents.selection.select`).
It writes ``defaults.json`` (every setting's score and success) and ``defaults.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.selection import RULE
from baselines.dob import DEFAULT_DOB_GAINS, default_observer
from baselines.fuzzy import PAPER_RUN_FUZZY_GAINS, FuzzyCompensator, FuzzyGains
from baselines.tuned_gains import fuzzy_to_json
from experiments.arguments import positive_int
from experiments.compensators import make_compensator
from experiments.study.tune import guarded_best, settings_table
from quad_env.envs.task import DEFAULT_ACTION_SCALE
from quad_env.episodes.seeds import VALIDATION_SEED
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.runs.metrics import PAPER_T_SKIP
from quad_env.runs.rollout import rollout_many


@dataclass(frozen=True)
class DefaultsConfig:
    """A defaults study: the grids, the validation episodes."""

    scenario: str = "train-air"
    """Training family the defaults are chosen on."""
    episodes: int = 256
    """Validation episodes (seeds ``seed`` …), the same for every setting."""
    seed: int = VALIDATION_SEED
    """First validation seed (never the test stream)."""
    dob_tau_xy: tuple[float, ...] = (0.1, 0.15, 0.2, 0.25, 0.3, 0.5)
    dob_tau_z: tuple[float, ...] = (0.025, 0.05, 0.1)
    dob_floor: tuple[float, ...] = (0.0, 0.4)
    fuzzy_g1_xy: tuple[float, ...] = (0.75, 1.5, 3.0)
    """Position scaling G1 of x and y (Kp = G1·G3, G3 = 5 N)."""
    fuzzy_g2_xy: tuple[float, ...] = (0.025, 0.05, 0.1, 0.2, 0.4)
    """Rate scaling G2 of x and y."""
    fuzzy_g1_z: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
    out: Path = Path("results/defaults")


def _dob_grid(cfg: DefaultsConfig) -> dict[str, Any]:
    out = {}
    for tau_xy, tau_z, floor in itertools.product(cfg.dob_tau_xy, cfg.dob_tau_z, cfg.dob_floor):
        gains = dataclasses.replace(DEFAULT_DOB_GAINS, tau_xy=tau_xy, tau_z=tau_z,
                                    thrust_floor=floor)
        out[f"dob tau_xy={tau_xy:g} tau_z={tau_z:g} floor={floor:g}"] = (
            default_observer(gains=gains), gains.to_dict())
    return out


def _fuzzy_grid(cfg: DefaultsConfig) -> dict[str, Any]:
    base = PAPER_RUN_FUZZY_GAINS  # z rate, ψ and the output limits stay as there
    out = {}
    for g1, g2, g1z in itertools.product(cfg.fuzzy_g1_xy, cfg.fuzzy_g2_xy, cfg.fuzzy_g1_z):
        gains = FuzzyGains(g1=(g1, g1, g1z, base.g1[3]), g2=(g2, g2, base.g2[2], base.g2[3]),
                           g3=base.g3)
        comp = FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE, gains=gains)
        out[f"fuzzy g1_xy={g1:g} g2_xy={g2:g} g1_z={g1z:g}"] = (comp, fuzzy_to_json(gains))
    return out


def run(cfg: DefaultsConfig, log=print) -> dict[str, Any]:
    """Score both grids on the same validation episodes; write and return the study."""
    seeds = range(cfg.seed, cfg.seed + cfg.episodes)
    t0 = time.perf_counter()
    zero = rollout_many({"zero": make_compensator("zero")}, cfg.scenario, seeds)["zero"]
    reference = {"score_3d": zero.mean_score(PAPER_T_SKIP),
                 "success_rate": zero.success_rate}
    result: dict[str, Any] = {"scenario": cfg.scenario, "validation_seeds": [seeds[0],
                                                                             seeds[-1]],
                              "zero": reference, "rule": RULE}
    for name, grid in (("dob", _dob_grid(cfg)), ("fuzzy", _fuzzy_grid(cfg))):
        rows = []
        items = list(grid.items())
        for start in range(0, len(items), 6):  # six settings fly side by side
            part = dict(items[start:start + 6])
            rolls = rollout_many({k: v[0] for k, v in part.items()}, cfg.scenario, seeds)
            for label, roll in rolls.items():
                rows.append({"setting": label, "params": part[label][1],
                             "score_3d": roll.mean_score(PAPER_T_SKIP),
                             "success_rate": roll.success_rate})
                log(f"{label}: {rows[-1]['score_3d']:.4f} m, success "
                    f"{100 * rows[-1]['success_rate']:.1f} %")
        best = guarded_best(rows, reference["success_rate"], score="score_3d")
        result[name] = {"rows": rows, "chosen": best}
    result["wall_s"] = time.perf_counter() - t0
    out = Path(cfg.out)
    atomic_write_json(out / "defaults.json", result)
    atomic_write_text(out / "defaults.md", markdown(result))
    return result


def markdown(result: dict[str, Any]) -> str:
    z = result["zero"]
    lines = [f"# Hand-designed defaults, chosen on `{result['scenario']}` validation episodes",
             "", f"Seeds {result['validation_seeds'][0]}–{result['validation_seeds'][1]}; "
             f"rule: {result['rule']}. Bare IBS: {z['score_3d']:.4f} m, success "
             f"{100 * z['success_rate']:.1f} %.", ""]
    for name in ("dob", "fuzzy"):
        lines += [f"## {name}", "",
                  *settings_table(result[name]["rows"], result[name]["chosen"]["setting"]), ""]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.study.defaults",
                                description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=positive_int, default=256)
    p.add_argument("--out", type=Path, default=Path("results/defaults"))
    args = p.parse_args(argv)
    run(DefaultsConfig(episodes=args.episodes, out=args.out),
        log=lambda s: print(s, file=sys.stderr, flush=True))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
