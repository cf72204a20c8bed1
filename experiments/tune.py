"""``quadfibs tune-fuzzy``: the fuzzy compensator's 12 gains tuned with Optuna's CMA-ES.

The contender that asks "does learning beat tuning the expert system?": the paper's
structure unchanged (four Sugeno FLCs, memberships, rules), only G1, G2, G3 for (x, y, z, ψ)
searched, in log space, to minimise the mean failure-aware score on the training
distribution's **validation** seeds (never the test seeds), for a wall-time budget. The result
(``fuzzy_tuned.json``: gains, the study's settings, every trial) is what
``--compensator fuzzy-tuned`` loads.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.io import atomic_write_json, atomic_write_text
from quad_env.seeds import VALIDATION_SEED

TUNED = Path(__file__).resolve().parent.parent / "baselines" / "tuned" / "fuzzy_tuned.json"
"""The shipped tuned gains (``--compensator fuzzy-tuned``)."""

AXES = ("x", "y", "z", "psi")
BOUNDS = {
    # gain: (low, high) per axis (x, y, z, ψ), searched log-uniformly
    "g1": ((0.1, 100.0),) * 4,
    "g2": ((0.05, 20.0),) * 4,
    "g3": ((0.2, 5.0), (0.2, 5.0), (0.2, 5.0), (0.001, 0.1)),
}
"""G3 stops at the action scale (5 N, 0.1 N·m): a larger output is clipped anyway."""


@dataclass(frozen=True)
class TuneConfig:
    """A tuning study."""

    budget_s: float = 600.0
    """Wall-time budget [s] (one PPO training run here is ≈ 9–10 min)."""
    max_trials: int | None = None
    """Stop after this many trials as well (None: the budget alone)."""
    episodes: int = 64
    """Validation episodes per trial."""
    seed: int = VALIDATION_SEED
    """First validation seed."""
    scenario: str = "train"
    """Distribution the gains are tuned on."""
    sampler_seed: int = 0
    """Seed of the CMA-ES sampler."""
    out: Path = Path("results/fuzzy-tuned/fuzzy_tuned.json")
    """Where the result is written (ship it by copying to ``baselines/tuned/``)."""


def _gains(params: dict[str, float]):
    from baselines.fuzzy import FuzzyGains

    return FuzzyGains(**{g: tuple(params[f"{g}_{a}"] for a in AXES) for g in BOUNDS})


def objective_score(gains, cfg: TuneConfig) -> float:
    """Mean failure-aware 3-D RMSE [m] of the fuzzy compensator on the validation episodes."""
    from baselines.fuzzy import FuzzyCompensator
    from quad_env.metrics import PAPER_T_SKIP
    from quad_env.rollout import rollout
    from quad_env.task import DEFAULT_ACTION_SCALE

    comp = FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE, gains=gains)
    seeds = range(cfg.seed, cfg.seed + cfg.episodes)
    return rollout(comp, cfg.scenario, seeds, name="fuzzy-tuned").mean_score(PAPER_T_SKIP)


def tune(cfg: TuneConfig, console=None) -> dict[str, Any]:
    """Run the study; write and return the result (best gains first trial: the defaults)."""
    import optuna

    from baselines.fuzzy import RETUNED_FUZZY_GAINS

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.CmaEsSampler(seed=cfg.sampler_seed)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    # The hand-tuned default is the first point, so the study can only improve on it.
    study.enqueue_trial({f"{g}_{a}": float(min(max(getattr(RETUNED_FUZZY_GAINS, g)[i],
                                                       BOUNDS[g][i][0]), BOUNDS[g][i][1]))
                         for g in BOUNDS for i, a in enumerate(AXES)})

    def objective(trial) -> float:
        params = {f"{g}_{a}": trial.suggest_float(f"{g}_{a}", *BOUNDS[g][i], log=True)
                  for g in BOUNDS for i, a in enumerate(AXES)}
        return objective_score(_gains(params), cfg)

    def report(study, trial) -> None:
        if console is not None and trial.number % 10 == 0:
            console.print(f"trial {trial.number}: {trial.value:.4f} m (best "
                          f"{study.best_value:.4f} m)")

    t0 = time.perf_counter()
    study.optimize(objective, timeout=cfg.budget_s, n_trials=cfg.max_trials, callbacks=[report])
    best = _gains(study.best_params)
    trials = [{"number": t.number, "value": t.value, **t.params} for t in study.trials
              if t.value is not None and math.isfinite(t.value)]
    result = {
        "gains": {"g1": list(best.g1), "g2": list(best.g2), "g3": list(best.g3)},
        "best_score_3d_mean": study.best_value,
        "default_score_3d_mean": trials[0]["value"],
        "study": {"sampler": "optuna CmaEsSampler", "sampler_seed": cfg.sampler_seed,
                  "optuna": optuna.__version__, "budget_s": cfg.budget_s,
                  "wall_s": time.perf_counter() - t0, "trials": len(trials),
                  "scenario": cfg.scenario, "validation_seeds": [cfg.seed,
                                                                 cfg.seed + cfg.episodes - 1],
                  "objective": "mean failure-aware 3-D RMSE after 2 s [m]",
                  "bounds": {g: [list(b) for b in BOUNDS[g]] for g in BOUNDS}},
    }
    atomic_write_json(cfg.out, result)
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(trials[0]))
    writer.writeheader()
    writer.writerows(trials)
    atomic_write_text(Path(cfg.out).with_suffix(".trials.csv"), text.getvalue())
    return result


def load_tuned(path: str | Path = TUNED):
    """The tuned :class:`~baselines.fuzzy.FuzzyGains` from a ``tune`` result file."""
    import json

    from baselines.fuzzy import FuzzyGains

    p = Path(path)
    if not p.exists():
        raise ValueError(f"{str(p)!r} not found: run `quadfibs tune-fuzzy` first")
    g = json.loads(p.read_text())["gains"]
    return FuzzyGains(g1=tuple(g["g1"]), g2=tuple(g["g2"]), g3=tuple(g["g3"]))
