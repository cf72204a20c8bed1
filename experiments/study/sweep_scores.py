"""Scores of a finished sweep: every run's selected policy on the test episodes.

``aggregate`` pairs each variant's runs with the fixed contenders on the same test episodes
(IQM over runs with a bootstrap over runs and episodes, McNemar against bare IBS, do-no-harm),
picks the run to ship by :data:`SHIPPING_RULE` and writes ``aggregate.json``, ``sweep.md``
and the learning curves. The runs themselves are made by :mod:`experiments.study.sweep`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.checkpoints import SELECTED
from agents.contenders import HAND_DESIGNED_DEFAULTS
from agents.policy import PPOCompensator
from experiments.compensators import make_compensator
from experiments.evaluation import stats
from experiments.evaluation.harm import (
    NOMINAL,
    TRAIN,
    harm_record,
    harm_verdict,
    smoothness_figures,
)
from experiments.evaluation.records import T_SKIP
from experiments.evaluation.report import HARM_COLUMNS, harm_rows, interval, markdown_table, num
from quad_env.episodes.seeds import TEST_SEED
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.runs.rollout import rollout


@dataclass(frozen=True)
class AggregateConfig:
    """Scores of a finished sweep: every trial's selected policy on the test episodes."""
    sweep: Path = Path("runs/sweep")
    """Sweep folder (with ``sweep.json``)."""
    scenarios: tuple[str, ...] = ("train", "train-air", "eval-storm", "eval-heavy",
                                  "eval-mismatch", "air-breeze", "air-turbulent",
                                  "sense-onboard", "sense-latency")
    """Randomised scenarios to score on."""
    episodes: int = 256
    """Test episodes per scenario, the same for every run and for the references."""
    seed: int = TEST_SEED
    """First test seed."""
    references: tuple[str, ...] = HAND_DESIGNED_DEFAULTS
    """Fixed compensators every variant is paired with (zero: the bare IBS)."""


DIFFERENCES = (("full", "errors"), ("full-smooth", "full"), ("air-ext-stack4", "air-ext"))
"""Variant pairs whose difference the aggregate reports (A − B, same episodes)."""
ALPHA = 0.05
"""A run is "significantly less successful than bare IBS" at McNemar p < ALPHA."""


def _harm_summary(variant: str, runs: list[tuple[str, dict]], refs: dict[str, dict]) -> dict:
    """Do-no-harm of a variant's runs: per run, and how many pass each check."""
    verdicts = [harm_verdict(h, refs["zero"], refs["fuzzy"]) for _, h in runs]
    return {"variant": variant, "runs": [n for n, _ in runs], "per_run": [h for _, h in runs],
            "passed": {k: sum(v[k] for v in verdicts) for k in verdicts[0]}}


def aggregate(cfg: AggregateConfig, console=None) -> dict[str, Any]:
    """Score every finished trial; write ``aggregate.json``, ``sweep.md`` and a figure.

    Rollouts are reduced to scores as they finish (15 runs × 6 scenarios × 256 episodes of
    full time series would not fit in memory).
    """
    folder = Path(cfg.sweep)
    manifest_path = folder / "sweep.json"
    if not manifest_path.exists():
        raise ValueError(f"{str(folder)!r} has no sweep.json: run `quadfibs sweep` first")
    manifest = json.loads(manifest_path.read_text())
    trials = [t for t in manifest["trials"] if t["status"] in ("done", "skipped (finished)")]
    if not trials:
        raise ValueError(f"no finished trial in {str(folder)!r}")
    seeds = list(range(cfg.seed, cfg.seed + cfg.episodes))
    policies = {t["trial"]: PPOCompensator.load(Path(t["folder"]) / SELECTED) for t in trials}
    ref_comps = {c: make_compensator(c) for c in cfg.references}
    nominal = {c: rollout(comp, NOMINAL, [0], name=c) for c, comp in ref_comps.items()}
    nominal.update({n: rollout(p, NOMINAL, [0], name="ppo") for n, p in policies.items()})
    train_rolls: dict[str, dict] = {}
    """Smoothness on the train episodes, per reference and trial."""
    records = []
    for scen in cfg.scenarios:
        refs = {c: rollout(comp, scen, seeds, name=c) for c, comp in ref_comps.items()}
        ref_scores = {c: r.score(T_SKIP) for c, r in refs.items()}
        zero_ok = refs["zero"].completed
        if scen == TRAIN:
            train_rolls.update({c: smoothness_figures(r, "train") for c, r in refs.items()})
        by_variant: dict[str, list] = {}
        for t in trials:
            variant, run_seed = t["trial"].split("/")
            roll = rollout(policies[t["trial"]], scen, seeds, name="ppo")
            if scen == TRAIN:
                train_rolls[t["trial"]] = smoothness_figures(roll, "train")
            by_variant.setdefault(variant, []).append(
                (run_seed, roll.score(T_SKIP), roll.completed))
            if console is not None:
                console.print(f"scored {t['trial']} on {scen}")
        scores = {}
        for variant, runs in by_variant.items():
            s = np.stack([sc for _, sc, _ in runs])
            scores[variant] = s
            mcnemar = [stats.mcnemar_exact(ok, zero_ok)["p_value"] for _, _, ok in runs]
            worse = [bool(p < ALPHA and ok.sum() < zero_ok.sum())
                     for p, (_, _, ok) in zip(mcnemar, runs, strict=True)]
            rec = {"scenario": scen, "variant": variant, "runs": [n for n, _, _ in runs],
                   "episodes": cfg.episodes,
                   "score_3d_iqm_over_runs": stats.run_level_iqm(s),
                   "success_rate_per_run": [float(ok.mean()) for _, _, ok in runs],
                   "mcnemar_p_vs_zero_per_run": mcnemar,
                   "runs_significantly_less_successful_than_zero": int(sum(worse))}
            for c in cfg.references:
                rec[f"vs_{c}"] = stats.run_level_iqm(s - ref_scores[c][None])
                rec[f"{c}_score_3d_mean"] = float(ref_scores[c].mean())
                rec[f"{c}_success_rate"] = refs[c].success_rate
            records.append(rec)
        for a, b in DIFFERENCES:
            if {a, b} <= set(scores):
                records.append({"scenario": scen, "variant": f"{a} − {b}",
                                "difference": stats.run_level_iqm_difference(scores[a], scores[b])})
        del refs
    harm_refs = {c: {**harm_record(nominal[c]), **train_rolls.get(c, {})}
                 for c in cfg.references}
    harm_runs: dict[str, list] = {}
    for t in trials:
        variant, run_seed = t["trial"].split("/")
        h = {**harm_record(nominal[t["trial"]]), **train_rolls.get(t["trial"], {}),
             "compensator": t["trial"]}
        harm_runs.setdefault(variant, []).append((run_seed, h))
    harm = {"references": list(harm_refs.values()),
            "variants": [_harm_summary(v, runs, harm_refs) for v, runs in harm_runs.items()]}
    result = {"sweep": str(folder), "scenarios": list(cfg.scenarios), "test_seeds": seeds,
              "references": list(cfg.references), "records": records, "harm": harm,
              "shipped_candidate": select_shipped(trials)}
    atomic_write_json(folder / "aggregate.json", result)
    atomic_write_text(folder / "sweep.md", sweep_markdown(result))
    _learning_curves(trials, folder / "figures")
    return result


SHIPPING_RULE = ("every run of the sweep (all variants) at its selected checkpoint, picked by "
                 "the one selection rule (agents.selection.RULE)")
"""The rule that picks the run to ship, and with it the variant; fixed before test scoring."""


def select_shipped(trials: list[dict], variants: tuple[str, ...] | None = None
                   ) -> dict[str, Any]:
    """The run to ship by :data:`SHIPPING_RULE` (among ``variants``; None: all of them).

    Each run's score at its own selected checkpoint, on validation seeds only (never test).
    Runs validated on different episodes are not comparable, so they raise.
    """
    from agents.selection import common_reference, passes_guard, select
    from agents.validation import read_eval_rows  # lazy: SB3

    candidates = []
    for t in trials:
        if variants is not None and t["trial"].split("/")[0] not in variants:
            continue
        meta = json.loads((Path(t["folder"]) / "selected_policy.json").read_text())["meta"]
        steps = int(meta["steps"])
        rows = [r for r in read_eval_rows(Path(t["folder"]) / "eval.csv")
                if int(r["steps"]) == steps]
        if not rows:
            raise ValueError(f"{t['folder']}/eval.csv has no row for its selected checkpoint "
                             f"({steps:,} steps): the run folder is incomplete")
        row = rows[-1]  # a resumed run may have evaluated a step twice: the latest counts
        cfg = meta["config"]
        candidates.append({
            "trial": t["trial"], "folder": t["folder"], "steps": steps,
            "validation_score_3d": float(row["score_3d"]),
            "validation_success_rate": float(row["success_rate"]),
            "ibs_validation_success_rate": float(row.get("zero_success_rate", "nan")),
            "selected_by": meta.get("selected_by", ""),
            "validation": (cfg["scenario"], cfg["eval_seed"], cfg["eval_episodes"])})
    if not candidates:
        return {}
    sets = {c["validation"] for c in candidates}
    if len(sets) > 1:
        raise ValueError(f"the runs were validated on different episodes {sorted(sets)}: "
                         "their scores are not comparable; choose among one set of variants")
    ref = common_reference((c["ibs_validation_success_rate"] for c in candidates),
                           "the sweep's runs")
    best = select(candidates, ref, score=lambda c: c["validation_score_3d"],
                  success=lambda c: c["validation_success_rate"])
    passed = passes_guard(best["validation_success_rate"], ref)
    best = {k: v for k, v in best.items() if k != "validation"}
    best["why"] = SHIPPING_RULE + ("" if passed else
                                   "; no run reached bare IBS's success: the lowest score")
    best["candidates"] = len(candidates)
    return best


def _fmt(res: dict) -> str:

    ci = interval(res["ci95"], 3, sign=True)
    return num(res["estimate"], 3, sign=True) + ("" if ci == "–" else f" {ci}")


def sweep_markdown(result: dict) -> str:
    """The report section: per variant and scenario over runs, do no harm, per-seed table."""
    refs = result.get("references", ["zero", "fuzzy"])
    vs = [*(c for c in refs if c != "zero"), "zero"]
    runs_rows, ref_rows, seed_rows = [], [], []
    seen = set()
    for r in result["records"]:
        if "difference" in r:
            runs_rows.append([r["scenario"], r["variant"], "–", _fmt(r["difference"]),
                              *["–"] * (len(vs) + 2)])
            continue
        if r["scenario"] not in seen:
            seen.add(r["scenario"])
            ref_rows.append([r["scenario"], *(
                f"{num(r.get(f'{c}_score_3d_mean'), 3)} "
                f"({100 * r.get(f'{c}_success_rate', float('nan')):.1f} %)" for c in refs)])
        s = r["score_3d_iqm_over_runs"]
        runs_rows.append([
            r["scenario"], r["variant"], str(len(r["runs"])),
            f"{s['estimate']:.3f} [{s['ci95'][0]:.3f}, {s['ci95'][1]:.3f}]",
            *(_fmt(r[f"vs_{c}"]) for c in vs),
            ", ".join(f"{v:.3f}" for v in r["success_rate_per_run"]),
            f"{r.get('runs_significantly_less_successful_than_zero', '–')} of {len(r['runs'])}"])
        for name, mean, ok in zip(r["runs"], s["run_means"], r["success_rate_per_run"],
                                  strict=True):
            seed_rows.append([r["scenario"], r["variant"], name, f"{mean:.4f}", f"{ok:.3f}"])
    lines = ["## Training runs (sweep)", "",
             "IQM over training runs of each run's mean failure-aware score [m], with a "
             "bootstrap over runs and episodes (95 %); differences with the fixed "
             "compensators are paired on the same "
             f"{len(result['test_seeds'])} test episodes. Success per run; the last column "
             f"counts runs whose success is significantly below bare IBS's (exact McNemar, "
             f"p < {ALPHA}).", "",
             *markdown_table(["scenario", "variant", "runs", "score IQM",
                              *(f"PPO − {c}" for c in vs), "success per run",
                              "runs below bare IBS"], runs_rows),
             "", "Fixed compensators on the same episodes (mean score [m], success):", "",
             *markdown_table(["scenario", *refs], ref_rows)]
    harm = result.get("harm")
    if harm:
        rows = harm_rows(harm["references"] + [h for v in harm["variants"]
                                               for h in v["per_run"]])
        checks = list(harm["variants"][0]["passed"])
        lines += ["", "### Do no harm, per run", "",
                  "paper-nominal x, y RMSE and the largest ‖(e_x, e_y)‖ in the 5 s after "
                  "the 10 m step, against bare IBS; smoothness (mean |Δa| per step, share "
                  "of power above 2 Hz; on paper-nominal and the train test episodes) "
                  "against fuzzy.", "", *markdown_table(HARM_COLUMNS, rows), "",
                  *markdown_table(["variant", "runs", *checks], [
                      [v["variant"], str(len(v["runs"])),
                       *(f"{v['passed'][k]} of {len(v['runs'])}" for k in checks)]
                      for v in harm["variants"]])]
    shipped = result.get("shipped_candidate")
    if shipped:
        lines += ["", f"Shipped policy: `{shipped['trial']}` at {shipped['steps']:,} steps — "
                  f"{shipped['why']} ({shipped['validation_score_3d']:.4f} m, success "
                  f"{shipped['validation_success_rate']:.3f})."]
    lines += ["", *markdown_table(["scenario", "variant", "seed", "mean score [m]", "success"],
                                  seed_rows)]
    return "\n".join(lines) + "\n"


def _learning_curves(trials: list[dict], out: Path) -> Path:
    """Validation score against steps: median across seeds per variant, min–max band."""
    from agents.validation import read_eval_rows  # lazy: SB3
    from experiments.evaluation import plots  # lazy: matplotlib only where a figure is drawn

    curves: dict[str, list[dict[int, float]]] = {}
    references: dict[str, float] = {}
    for t in trials:
        rows = read_eval_rows(Path(t["folder"]) / "eval.csv")
        if rows:
            curves.setdefault(t["trial"].split("/")[0], []).append(
                {int(r["steps"]): float(r["score_3d"]) for r in rows})
            # The observers on the same validation episodes (every run's rows carry them;
            # rows written before dob-imu was a reference hold nan for it).
            for name in ("dob", "dob-imu"):
                value = float(rows[0].get(f"{name}_score_3d") or "nan")
                if math.isfinite(value):
                    references.setdefault(name, value)
    return plots.sweep_curves(curves, out, references)
