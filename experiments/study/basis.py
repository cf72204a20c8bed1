"""The learned basis (issue 34): train five seeds, choose on validation, ship, and report.

``python -m experiments.study.basis --out results/basis`` logs the disturbance of 256
training-stream episodes of the training family ``train-air`` (flying the plain adaptive
observer, φ ≡ 1), trains :func:`agents.basis.train_basis` with seeds 0–4, and flies every seed
at each shape rate of the grid (how fast the learned functions' coefficients may move; the
constant always adapts at the observer's rate) on 256 validation episodes of ``train-air``,
beside bare IBS, the observer and the plain adaptive observer ``dob-imu``. It picks by the
one selection rule (:func:`agents.selection.select`), ships
the choice to ``agents/shipped/basis/basis.json`` (``--ship``), and writes ``study.json``
(every setting, the fits' split errors, budgets, the crossed-bootstrap interval of the five
seeds against ``dob-imu``) and ``study.md``. Never a held-out family, never the test stream.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.basis import SHIPPED, collect, split_error, train_basis
from agents.selection import RULE
from baselines.adaptive import COMMAND_FEATURES, CONSTANT, STATE_FEATURES, adaptive_observer
from experiments.arguments import positive_int
from experiments.compensators import make_compensator
from experiments.evaluation.stats import run_level_iqm_difference
from experiments.study.tune import guarded_best, settings_table
from quad_env.episodes.seeds import VALIDATION_SEED, training_seeds
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.runs.metrics import PAPER_T_SKIP
from quad_env.runs.rollout import rollout_many

SHAPE_RATES = (0.0, 0.001, 0.01)
"""The grid of shape rates: 0 holds the learned functions' coefficients at their prior."""
ABLATIONS = {"state": STATE_FEATURES, "state+command": COMMAND_FEATURES}
"""Bases of other inputs, trained with seed 0 and 8 functions, flown beside (never chosen)."""


def run(out: Path, seeds=range(5), episodes: int = 256, train_episodes: int = 256,
        iterations: int = 1500, scenario: str = "train-air", ship: bool = False,
        log=print) -> dict[str, Any]:
    """Train, fly, choose; write ``study.json`` and ``study.md`` under ``out``."""
    t0 = time.perf_counter()
    train = collect(scenario, training_seeds(0, train_episodes))
    # The fits' own check: validation-stream episodes that the flights below do not use.
    held = collect(scenario, range(VALIDATION_SEED + 500_000, VALIDATION_SEED + 500_064))
    log(f"logged {int(train.valid.sum())} training samples in {time.perf_counter() - t0:.1f} s")
    bases, fits = {}, []
    for seed in seeds:
        basis = train_basis(train, seed=seed, iterations=iterations)
        bases[seed] = basis
        fits.append({"seed": seed, "split_error_train": split_error(basis, train),
                     "split_error_held_out": split_error(basis, held),
                     "wall_s": basis.meta["wall_s"]})
        log(f"seed {seed}: split error {fits[-1]['split_error_held_out']:.4f} (constant "
            f"{split_error(CONSTANT, held):.4f}), {basis.meta['wall_s']:.0f} s")
    ablations = []
    for name, features in ABLATIONS.items():
        basis = train_basis(train, seed=0, features=features, size=8, iterations=iterations)
        ablations.append((name, basis))
        fits.append({"ablation": name, "seed": 0, "features": list(features),
                     "split_error_train": split_error(basis, train),
                     "split_error_held_out": split_error(basis, held),
                     "wall_s": basis.meta["wall_s"]})
        log(f"ablation {name}: split error {fits[-1]['split_error_held_out']:.4f}")
    comps: dict[str, Any] = {"zero": make_compensator("zero"), "dob": make_compensator("dob"),
                             "dob-imu": adaptive_observer()}
    for name, basis in ablations:
        for rate in SHAPE_RATES:
            label = f"ablation {name} shape_rate={rate:g}"
            comps[label] = adaptive_observer(basis=basis, shape_rate=rate, name=label)
    settings = {}
    for seed, basis in bases.items():
        for rate in SHAPE_RATES:
            label = f"basis seed={seed} shape_rate={rate:g}"
            comps[label] = adaptive_observer(basis=basis, shape_rate=rate, name=label)
            settings[label] = (seed, rate)
    val = range(VALIDATION_SEED, VALIDATION_SEED + episodes)
    rolls = rollout_many(comps, scenario, val)
    rows = []
    for label, roll in rolls.items():
        rows.append({"setting": label, "score_3d": roll.mean_score(PAPER_T_SKIP),
                     "success_rate": roll.success_rate,
                     "scores": roll.score(PAPER_T_SKIP).tolist()})
        log(f"{label}: {rows[-1]['score_3d']:.4f} m, success "
            f"{100 * rows[-1]['success_rate']:.1f} %")
    by = {r["setting"]: r for r in rows}
    chosen = guarded_best([by[k] for k in settings], by["zero"]["success_rate"],
                          score="score_3d")
    seed, rate = settings[chosen["setting"]]
    at_rate = np.array([by[k]["scores"] for k, (_, r) in settings.items() if r == rate])
    interval = run_level_iqm_difference(at_rate, np.array([by["dob-imu"]["scores"]]))
    result = {
        "scenario": scenario, "validation_seeds": [val[0], val[-1]],
        "training_episodes": train_episodes, "training_samples": int(train.valid.sum()),
        "budget": {"iterations": iterations, "seeds": list(seeds),
                   "wall_s_per_seed": [f["wall_s"] for f in fits if "ablation" not in f]},
        "constant_split_error_held_out": split_error(CONSTANT, held),
        "fits": fits,
        "rows": [{k: v for k, v in r.items() if k != "scores"} for r in rows],
        "chosen": {"setting": chosen["setting"], "seed": seed, "shape_rate": rate},
        "seeds_minus_dob_imu": {"shape_rate": rate, **interval},
        "rule": RULE,
        "wall_s": time.perf_counter() - t0,
    }
    out = Path(out)
    atomic_write_json(out / "study.json", result)
    atomic_write_text(out / "study.md", markdown(result))
    if ship:
        basis = bases[seed]
        meta = {**basis.meta, "flight": {"shape_rate": rate, "gains": {}},
                "chosen_by": "experiments.study.basis", "validation": chosen["setting"]}
        dataclasses.replace(basis, meta=meta).save(SHIPPED)
    return result


def markdown(result: dict[str, Any]) -> str:
    b = result["budget"]
    d = result["seeds_minus_dob_imu"]
    lines = [f"# Learned basis, chosen on `{result['scenario']}` validation episodes", "",
             f"Seeds {result['validation_seeds'][0]}–{result['validation_seeds'][1]}; rule: "
             f"{result['rule']}. Budget per seed: {b['iterations']} Adam steps on "
             f"{result['training_samples']} logged samples of {result['training_episodes']} "
             f"training episodes ({min(b['wall_s_per_seed']):.0f}–"
             f"{max(b['wall_s_per_seed']):.0f} s). Chosen: **{result['chosen']['setting']}**.",
             "", f"Split error on held-out validation windows (predict a window's second half "
             f"from a fit on its first, action-scale units): constant basis "
             f"{result['constant_split_error_held_out']:.4f}; learned (seeds) "
             + ", ".join(f"{f['split_error_held_out']:.4f}" for f in result["fits"]
                         if "ablation" not in f) + "; ablations (8 functions, seed 0, never "
             "chosen) " + ", ".join(f"{f['ablation']} {f['split_error_held_out']:.4f}"
                                    for f in result["fits"] if "ablation" in f) + ".", "",
             f"The five seeds at shape rate {d['shape_rate']:g} minus `dob-imu` (IQM over "
             f"seeds, crossed bootstrap over seeds and episodes): {d['estimate']:+.4f} m "
             f"[{d['ci95'][0]:+.4f}, {d['ci95'][1]:+.4f}].", "",
             *settings_table(result["rows"], result["chosen"]["setting"])]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.study.basis",
                                description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("results/basis"))
    p.add_argument("--episodes", type=positive_int, default=256, help="validation episodes")
    p.add_argument("--train-episodes", type=positive_int, default=256)
    p.add_argument("--iterations", type=positive_int, default=1500)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--ship", action="store_true",
                   help=f"write the chosen basis to {SHIPPED.relative_to(SHIPPED.parents[3])}")
    args = p.parse_args(argv)
    run(args.out, args.seeds, args.episodes, args.train_episodes, args.iterations,
        ship=args.ship, log=lambda s: print(s, file=sys.stderr, flush=True))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
