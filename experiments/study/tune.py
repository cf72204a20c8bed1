"""``quadfibs tune --compensator fuzzy|dob``: a hand-designed contender's gains tuned by Optuna.

One protocol for every tunable contender, the one that made ``fuzzy-tuned``: the contender's
structure unchanged, only its gains searched with Optuna's CMA-ES sampler (log space where a
gain spans decades) to minimise the mean failure-aware score on the validation seeds (never
the test seeds) of the training family with moving air and sensing (``train-air``, where the
learned side trains), the hand-designed default as the first trial. It stops when its best
has not improved by more than 0.1 % for ``patience`` trials (or at the wall-time budget or
trial limit, whichever comes first), and picks by the one selection rule
(:func:`agents.selection.select`). The result (``<name>_tuned.json``:
gains, the study's settings; every trial in ``<name>_tuned.trials.csv``, the best-so-far
curve in ``<name>_tuned.png``) is what ``--compensator <name>-tuned`` loads.

* ``fuzzy`` — the paper's four Sugeno FLCs: G1, G2, G3 for (x, y, z, ψ), 12 gains.
* ``dob`` — the disturbance observer: τ and the cancellation share k for the channel groups
  (xy, z, ψ), 6 gains; its thrust floor is a safety guard for airspeed updrafts, which the
  training family's validation episodes do not reach (results/defaults/), so it stays at its
  default rather than being tuned blind.
"""

from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.contenders import REGISTRY
from agents.selection import RULE, select
from baselines.tuned_gains import Tunable
from quad_env.episodes.seeds import VALIDATION_SEED
from quad_env.io import atomic_write_json, atomic_write_text

TUNABLES: dict[str, Tunable] = {c.tunable.name: c.tunable for c in REGISTRY.values()
                                if c.tunable is not None}  # lists().tunables, with the objects
"""The contenders ``quadfibs tune`` knows, by name: every registry entry that names a
:class:`~baselines.tuned_gains.Tunable` (:mod:`agents.contenders`)."""


def get_tunable(name: str) -> Tunable:
    """The :class:`Tunable` called ``name``.

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    if name not in TUNABLES:
        raise ValueError(f"cannot tune {name!r}; valid: {', '.join(TUNABLES)}")
    return TUNABLES[name]


@dataclass(frozen=True)
class TuneConfig:
    """A tuning study."""

    compensator: str = "fuzzy"
    """Contender to tune (see :data:`TUNABLES`)."""
    budget_s: float = 600.0
    """Wall-time budget [s] (one PPO training run here is ≈ 7–10 min)."""
    max_trials: int | None = None
    """Stop after this many trials as well (None: the budget alone)."""
    episodes: int = 64
    """Validation episodes per trial."""
    seed: int = VALIDATION_SEED
    """First validation seed."""
    scenario: str = "train-air"
    """Distribution the gains are tuned on (the learned side's training family)."""
    patience: int | None = 200
    """Stop once this many trials in a row have not improved the guarded best by more than
    :data:`IMPROVEMENT` (None: budget and trial limit only)."""
    sampler_seed: int = 0
    """Seed of the CMA-ES sampler."""
    out: Path | None = None
    """Where the result is written (default ``results/<name>-tuned/<name>_tuned.json``; ship
    it by copying it and its ``.trials.csv`` to ``baselines/tuned/``)."""

    @property
    def out_path(self) -> Path:
        """:attr:`out` or its default."""
        name = self.compensator
        return Path(self.out) if self.out is not None else Path(
            f"results/{name}-tuned/{name}_tuned.json")


IMPROVEMENT = 1e-3
"""A relative drop of the guarded best that counts as an improvement for ``patience``."""


def scored(comp, cfg: TuneConfig, name: str) -> tuple[float, float]:
    """Mean failure-aware 3-D RMSE [m] and success rate of ``comp`` on the validation set."""
    from quad_env.runs.metrics import PAPER_T_SKIP
    from quad_env.runs.rollout import rollout

    seeds = range(cfg.seed, cfg.seed + cfg.episodes)
    roll = rollout(comp, cfg.scenario, seeds, name=name)
    return roll.mean_score(PAPER_T_SKIP), roll.success_rate


def objective_score(gains, cfg: TuneConfig) -> float:
    """Mean failure-aware 3-D RMSE [m] of the contender with ``gains`` on the validation set."""
    return scored(get_tunable(cfg.compensator).compensator(gains), cfg,
                  f"{cfg.compensator}-tuned")[0]


def guarded_best(trials: list[dict[str, Any]], reference_success: float,
                 score: str = "value") -> dict[str, Any]:
    """The trial (or setting) :func:`agents.selection.select` picks, by ``score``."""
    return select(trials, reference_success, score=lambda t: t[score],
                  success=lambda t: t["success_rate"])


def settings_table(rows: list[dict[str, Any]], chosen: str) -> list[str]:
    """Markdown lines of a study's settings by mean score, the guard's ``chosen`` marked."""
    lines = ["| setting | score [m] | success [%] |", "|---|---|---|"]
    for r in sorted(rows, key=lambda r: r["score_3d"]):
        mark = " **(chosen)**" if r["setting"] == chosen else ""
        lines.append(f"| {r['setting']}{mark} | {r['score_3d']:.4f} | "
                     f"{100 * r['success_rate']:.1f} |")
    return lines


def best_so_far(trials: list[dict[str, Any]], reference_success: float) -> list[float]:
    """The guarded best's value after each trial (NaN until a trial passes the guard)."""
    out, best = [], math.inf
    for t in trials:
        if t["success_rate"] >= reference_success:
            best = min(best, t["value"])
        out.append(best if math.isfinite(best) else math.nan)
    return out


def figure(result: dict[str, Any], trials: list[dict[str, Any]], path: Path) -> Path:
    """The study's curve: every trial's score and the guarded best so far."""
    from experiments.evaluation.plots import plt, save

    ref = result["study"]["reference_success_rate"]
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    ok = [t for t in trials if t["success_rate"] >= ref]
    bad = [t for t in trials if t["success_rate"] < ref]
    ax.scatter([t["number"] for t in ok], [t["value"] for t in ok], s=4, alpha=0.4,
               label="trial (success ≥ bare IBS's)")
    ax.scatter([t["number"] for t in bad], [t["value"] for t in bad], s=4, alpha=0.4,
               marker="x", label="trial below the guard")
    ax.plot([t["number"] for t in trials], best_so_far(trials, ref), color="k",
            label="guarded best so far")
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("validation score [m]")
    ax.set_title(f"quadfibs tune --compensator {result['compensator']} "
                 f"({result['study']['scenario']}, {result['study']['stopped']})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def tune(cfg: TuneConfig, console=None) -> dict[str, Any]:
    """Run the study; write and return the result (first trial: the default gains)."""
    import optuna

    from quad_env.episodes.seeds import check_evaluation_seeds

    spec = get_tunable(cfg.compensator)
    if not (cfg.budget_s > 0):
        raise ValueError(f"budget_s = {cfg.budget_s} is invalid; valid: > 0 s")
    check_evaluation_seeds([cfg.seed, cfg.seed + cfg.episodes - 1])
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.CmaEsSampler(seed=cfg.sampler_seed)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    default = spec.default()
    # The hand-designed default is the first point, so the study can only improve on it.
    study.enqueue_trial({k: float(min(max(default[k], b.low), b.high))
                         for k, b in spec.bounds.items()})

    from baselines import ZeroCompensator

    reference = scored(ZeroCompensator(), cfg, "zero")[1]
    guard = {"best": math.inf, "since": 0, "stopped": "budget"}

    def objective(trial) -> float:
        params = {k: trial.suggest_float(k, b.low, b.high, log=b.log)
                  for k, b in spec.bounds.items()}
        value, success = scored(spec.compensator(spec.gains(params)), cfg,
                                f"{cfg.compensator}-tuned")
        trial.set_user_attr("success_rate", success)
        return value

    def report(study, trial) -> None:
        value, success = trial.value, trial.user_attrs.get("success_rate", 0.0)
        if success >= reference and value < guard["best"] * (1 - IMPROVEMENT):
            guard.update(best=value, since=0)
        else:
            guard["since"] += 1
        if cfg.patience is not None and guard["since"] >= cfg.patience:
            guard["stopped"] = f"no improvement in {cfg.patience} trials"
            study.stop()
        if console is not None and trial.number % 10 == 0:
            console.print(f"trial {trial.number}: {value:.4f} m, success {success:.3f} "
                          f"(guarded best {guard['best']:.4f} m)")

    t0 = time.perf_counter()
    study.optimize(objective, timeout=cfg.budget_s, n_trials=cfg.max_trials, callbacks=[report])
    if guard["stopped"] == "budget" and cfg.max_trials is not None \
            and len(study.trials) >= cfg.max_trials:
        guard["stopped"] = f"trial limit {cfg.max_trials}"
    trials = [{"number": t.number, "value": t.value,
               "success_rate": t.user_attrs.get("success_rate", 0.0), **t.params}
              for t in study.trials if t.value is not None and math.isfinite(t.value)]
    chosen = guarded_best(trials, reference)
    best = spec.gains({k: chosen[k] for k in spec.bounds})
    result = {
        "compensator": spec.name,
        "gains": spec.to_json(best),
        "best_score_3d_mean": chosen["value"],
        "best_success_rate": chosen["success_rate"],
        "best_trial": chosen["number"],
        "default_score_3d_mean": trials[0]["value"],
        "study": {"sampler": "optuna CmaEsSampler", "sampler_seed": cfg.sampler_seed,
                  "rule": RULE,
                  "reference_success_rate": reference, "patience": cfg.patience,
                  "stopped": guard["stopped"],
                  "optuna": optuna.__version__, "budget_s": cfg.budget_s,
                  "wall_s": time.perf_counter() - t0, "trials": len(trials),
                  "scenario": cfg.scenario, "validation_seeds": [cfg.seed,
                                                                 cfg.seed + cfg.episodes - 1],
                  "objective": "mean failure-aware 3-D RMSE after 2 s [m]",
                  "searched": spec.description,
                  "bounds": {k: [b.low, b.high, "log" if b.log else "uniform"]
                             for k, b in spec.bounds.items()}},
    }
    out = cfg.out_path
    atomic_write_json(out, result)
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(trials[0]))
    writer.writeheader()
    writer.writerows(trials)
    atomic_write_text(out.with_suffix(".trials.csv"), text.getvalue())
    figure(result, trials, out.with_suffix(".png"))
    return result
