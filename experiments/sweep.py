"""``quadfibs sweep``: training runs of seeds × variants, one Ray task each.

Each trial is an ordinary training run folder (``OUT/VARIANT/seed-S``: checkpoints, manifest,
``eval.csv``, ``selected_policy.pt``), made by :func:`agents.train.train` inside a Ray worker
with torch and numba on one thread. Re-running a sweep skips finished trials and resumes
interrupted ones from their last checkpoint; a failing trial is reported and does not stop the
others. ``ray.init()`` starts a local cluster by default; ``address`` joins an existing one.
"""

from __future__ import annotations

import dataclasses
import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.checkpoints import list_checkpoints
from agents.config import TrainConfig
from agents.io import atomic_write_json, atomic_write_text
from agents.validation import SELECTED
from experiments import stats
from quad_env.seeds import TEST_SEED

VARIANTS: dict[str, dict[str, Any]] = {
    "full": {"observation": "full"},
    "errors": {"observation": "errors"},
    "full-smooth": {"observation": "full", "action_rate_weight": 10.0},
    "air-ext": {"scenario": "train-air", "observation": "extended", "action_rate_weight": 10.0},
    "air-ext-stack4": {"scenario": "train-air", "observation": "extended", "history": 4,
                       "action_rate_weight": 10.0},
}
"""Named training variants: overrides of the base config (``errors``: the fuzzy's 8 inputs;
``full-smooth``: the full observation with an action-rate penalty w_Δ = 10, the do-no-harm
variant; ``air-ext``: trained in moving air (``train-air``) on the disturbance observer's
inputs (the extended observation) with that penalty, memoryless; ``air-ext-stack4``: the same
with the last four observations, from which a disturbance can be estimated)."""


@dataclass(frozen=True)
class Trial:
    variant: str
    seed: int
    config: TrainConfig
    folder: Path

    @property
    def name(self) -> str:
        return f"{self.variant}/seed-{self.seed}"


@dataclass(frozen=True)
class SweepConfig:
    """A sweep: the base training config, the seeds and the variants."""

    base: TrainConfig = field(default_factory=TrainConfig)
    """Training config every trial starts from."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Training seeds (the unit of replication)."""
    variants: tuple[str, ...] = tuple(VARIANTS)
    """Names from :data:`VARIANTS`."""
    out: Path = Path("runs/sweep")
    """Sweep folder: one run folder per trial below it, and ``sweep.json``."""
    address: str | None = None
    """Ray cluster to join; None starts a local one."""
    workers: int | None = None
    """Trials at once on a local cluster (default: the machine's cores)."""

    def __post_init__(self) -> None:
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown or not self.variants:
            raise ValueError(f"unknown sweep variant(s) {unknown}; valid: {', '.join(VARIANTS)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise ValueError(f"sweep seeds {self.seeds!r} are invalid; valid: distinct >= 0")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers = {self.workers!r} is invalid; valid: >= 1")
        # Workers on a cluster start in another directory: a relative folder would land
        # elsewhere on every node. The driver's absolute path is what they all must see.
        object.__setattr__(self, "out", Path(self.out).expanduser().resolve())

    def trials(self) -> list[Trial]:
        out = []
        for variant in self.variants:
            for seed in self.seeds:
                cfg = dataclasses.replace(self.base, seed=seed, torch_threads=1, progress=False,
                                          **VARIANTS[variant])
                out.append(Trial(variant, seed, cfg, Path(self.out) / variant / f"seed-{seed}"))
        return out


def status(trial: Trial) -> str:
    """``done`` (its budget trained and a selected policy exported), ``partial`` or ``new``."""
    ckpts = list_checkpoints(trial.folder) if trial.folder.is_dir() else []
    if not ckpts:
        return "new"
    if ckpts[-1][0] >= trial.config.total_timesteps and (trial.folder / SELECTED).exists():
        return "done"
    return "partial"


TOKEN = ".sweep-node-check.json"
"""File the driver writes in the sweep folder: a random token and the digest of the code it
runs. A worker that cannot read it, or runs other code, refuses its trial with one line."""


def code_digest() -> str:
    """SHA-256 of the QuadFIBS sources this process runs (all four packages)."""
    import hashlib

    from quad_env.jit import sources_digest

    root = Path(__file__).resolve().parent.parent
    packages = ("quad_env", "baselines", "agents", "experiments")
    return hashlib.sha256(" ".join(sources_digest(root / p) for p in packages).encode()
                          ).hexdigest()


def write_node_check(out: Path) -> dict[str, str]:
    """The driver's token and code digest, written to ``out`` for the workers to check."""
    import secrets
    import socket

    check = {"token": secrets.token_hex(16), "digest": code_digest(),
             "driver": socket.gethostname()}
    atomic_write_json(Path(out) / TOKEN, check)
    return check


def node_mismatch(out: Path, expected: dict[str, str]) -> str | None:
    """None if this node sees the driver's sweep folder and runs its code, else why not."""
    import socket

    host = socket.gethostname()
    try:
        seen = json.loads((Path(out) / TOKEN).read_text())
    except (OSError, ValueError):
        seen = None
    if not seen or seen.get("token") != expected["token"]:
        return (f"node {host} does not see the driver's sweep folder {out} "
                f"(written on {expected['driver']}): a cluster needs one shared filesystem, "
                "mounted at the same absolute path on every node")
    if code_digest() != expected["digest"]:
        return (f"node {host} runs other QuadFIBS code than the driver (source digest "
                f"{code_digest()[:12]} against {expected['digest'][:12]}): install the same "
                "checkout on every node")
    return None


def _run_trial(trial: Trial, check: dict[str, str] | None = None) -> dict[str, Any]:
    """One trial in a worker: train (or resume) and report; never raises."""
    import os

    if check is not None:
        problem = node_mismatch(trial.folder.parents[1], check)
        if problem:
            return {"trial": trial.name, "status": "failed", "seconds": 0.0, "error": problem}
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    from agents.train import train

    t0 = time.perf_counter()
    try:
        ckpts = list_checkpoints(trial.folder) if trial.folder.is_dir() else []
        resume = status(trial) == "partial"
        train(trial.config, trial.folder, resume=resume)
        res = {"trial": trial.name, "status": "done", "resumed": resume,
               "seconds": time.perf_counter() - t0, "node": _node()}
        if resume:
            res["resumed_from_steps"] = int(ckpts[-1][0])
        return res
    except Exception as exc:  # one failing trial must not stop the others
        return {"trial": trial.name, "status": "failed", "seconds": time.perf_counter() - t0,
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=5)}


def _node() -> str:
    """The Ray node this task runs on (its host name outside Ray)."""
    import socket

    try:
        import ray

        return f"{socket.gethostname()}/{ray.get_runtime_context().get_node_id()[:8]}"
    except Exception:  # not inside a Ray task
        return socket.gethostname()


def sweep(cfg: SweepConfig, console=None) -> list[dict[str, Any]]:
    """Run every unfinished trial of ``cfg`` on Ray; returns one result per trial."""
    import ray

    from experiments.runner import _progress

    trials = cfg.trials()
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for t in trials:
        if status(t) == "done":
            results[t.name] = {"trial": t.name, "status": "skipped (finished)", "seconds": 0.0}
        else:
            todo.append(t)
    Path(cfg.out).mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if todo:
        started = not ray.is_initialized()
        if started:
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if cfg.address:
                kwargs["address"] = cfg.address
            else:
                kwargs["num_cpus"] = cfg.workers or os_cpus()
            ray.init(runtime_env={"env_vars": {"NUMBA_NUM_THREADS": "1",
                                               "OMP_NUM_THREADS": "1"}}, **kwargs)
        remote = ray.remote(num_cpus=1, max_retries=0)(_run_trial)
        check = write_node_check(cfg.out)
        pending = {remote.remote(t, check): t for t in todo}
        try:
            with _progress(console) as progress:
                bar = progress.add_task(f"sweep: {len(todo)} trial(s) to run", total=len(todo))
                while pending:
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    for ref in ready:
                        pending.pop(ref)
                        res = ray.get(ref)
                        results[res["trial"]] = res
                        progress.advance(bar)
                        if console is not None:
                            resumed = (f", resumed at {res['resumed_from_steps']:,} steps"
                                       if "resumed_from_steps" in res else "")
                            console.print(f"{res['trial']}: {res['status']} "
                                          f"({res['seconds'] / 60:.1f} min{resumed})"
                                          + (f" — {res['error']}" if "error" in res else ""))
        except KeyboardInterrupt:
            _interrupt(pending, results, console)
            _write_manifest(cfg, trials, results, time.perf_counter() - t0)
            raise
        finally:
            if started:
                ray.shutdown()
    return _write_manifest(cfg, trials, results, time.perf_counter() - t0)


INTERRUPT_GRACE = 120.0
"""Seconds the driver waits, after Ctrl-C, for running trials to write their checkpoint."""


def _interrupt(pending: dict, results: dict[str, dict[str, Any]], console=None) -> None:
    """Ctrl-C on the driver: every running trial checkpoints at its current step, then stops.

    ``ray.cancel`` raises KeyboardInterrupt inside each task, which :func:`agents.train.train`
    answers with a checkpoint; a rerun of the same command resumes every trial from there.
    """
    import ray

    refs = list(pending)
    for ref in refs:
        ray.cancel(ref)
    ray.wait(refs, num_returns=len(refs), timeout=INTERRUPT_GRACE)
    for t in pending.values():
        ckpts = list_checkpoints(t.folder) if t.folder.is_dir() else []
        steps = int(ckpts[-1][0]) if ckpts else 0
        results[t.name] = {"trial": t.name, "status": "interrupted", "seconds": 0.0,
                           "checkpoint_steps": steps}
        if console is not None:
            console.print(f"{t.name}: interrupted, checkpoint at {steps:,} steps")
    if console is not None:
        console.print("interrupted: rerun the same command to resume every trial")


def _write_manifest(cfg: SweepConfig, trials: list[Trial], results: dict[str, dict[str, Any]],
                    seconds: float) -> list[dict[str, Any]]:
    """``sweep.json``: the config and one result per trial (``not run`` if it never started)."""
    ordered = [results.get(t.name, {"trial": t.name, "status": "not run", "seconds": 0.0})
               for t in trials]
    atomic_write_json(Path(cfg.out) / "sweep.json", {
        "base": cfg.base.to_dict(), "seeds": list(cfg.seeds), "variants": list(cfg.variants),
        "variant_overrides": {v: VARIANTS[v] for v in cfg.variants},
        "wall_seconds": seconds,
        "trials": [{**r, "folder": str(t.folder)} for r, t in zip(ordered, trials, strict=True)],
    })
    return ordered


def os_cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()



@dataclass(frozen=True)
class AggregateConfig:
    """Scores of a finished sweep: every trial's selected policy on the test episodes."""

    sweep: Path = Path("runs/sweep")
    """Sweep folder (with ``sweep.json``)."""
    scenarios: tuple[str, ...] = ("train", "train-air", "eval-storm", "eval-heavy",
                                  "eval-mismatch", "air-breeze", "air-turbulent")
    """Randomised scenarios to score on."""
    episodes: int = 256
    """Test episodes per scenario, the same for every run and for the references."""
    seed: int = TEST_SEED
    """First test seed."""
    references: tuple[str, ...] = ("zero", "fuzzy", "fuzzy-tuned", "dob", "dob-tuned")
    """Fixed compensators every variant is paired with (zero: the bare IBS)."""


DIFFERENCES = (("full", "errors"), ("full-smooth", "full"), ("air-ext-stack4", "air-ext"))
"""Variant pairs whose difference the aggregate reports (A − B, same episodes)."""
ALPHA = 0.05
"""A run is "significantly less successful than bare IBS" at McNemar p < ALPHA."""


def _harm_summary(variant: str, runs: list[tuple[str, dict]], refs: dict[str, dict]) -> dict:
    """Do-no-harm of a variant's runs: per run, and how many pass each check."""
    from experiments.harm import harm_verdict

    verdicts = [harm_verdict(h, refs["zero"], refs["fuzzy"]) for _, h in runs]
    return {"variant": variant, "runs": [n for n, _ in runs], "per_run": [h for _, h in runs],
            "passed": {k: sum(v[k] for v in verdicts) for k in verdicts[0]}}


def aggregate(cfg: AggregateConfig, console=None) -> dict[str, Any]:
    """Score every finished trial; write ``aggregate.json``, ``sweep.md`` and a figure.

    Rollouts are reduced to scores as they finish (15 runs × 6 scenarios × 256 episodes of
    full time series would not fit in memory).
    """
    from agents.policy import PPOCompensator
    from experiments.compensators import make_compensator
    from experiments.harm import NOMINAL, TRAIN, harm_record, smoothness_figures
    from experiments.records import T_SKIP
    from quad_env.rollout import rollout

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
                rec[f"{c}_success_rate"] = float(refs[c].completed.mean())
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


SHIPPING_RULE = ("among every run of the sweep (all variants) whose selected checkpoint's "
                 "validation success is not below bare IBS's, the lowest validation score")
"""The rule that picks the run to ship, and with it the variant; fixed before test scoring."""


def select_shipped(trials: list[dict], variants: tuple[str, ...] | None = None
                   ) -> dict[str, Any]:
    """The run to ship by :data:`SHIPPING_RULE` (among ``variants``; None: all of them).

    Each run's score at its own selected checkpoint, on validation seeds only (never test).
    Runs validated on different episodes are not comparable, so they raise.
    """
    from agents.validation import read_eval_rows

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
    eligible = [c for c in candidates
                if not c["validation_success_rate"] < c["ibs_validation_success_rate"]]
    best = min(eligible or candidates, key=lambda c: c["validation_score_3d"])
    best = {k: v for k, v in best.items() if k != "validation"}
    best["why"] = SHIPPING_RULE + ("" if eligible else
                                   "; no run reached bare IBS's success: the lowest score")
    best["candidates"] = len(candidates)
    return best


def _fmt(res: dict) -> str:
    from experiments.report import interval, num

    ci = interval(res["ci95"], 3, sign=True)
    return num(res["estimate"], 3, sign=True) + ("" if ci == "–" else f" {ci}")


def sweep_markdown(result: dict) -> str:
    """The report section: per variant and scenario over runs, do no harm, per-seed table."""
    from experiments.report import HARM_COLUMNS, harm_rows, markdown_table, num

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
    from agents.validation import read_eval_rows
    from experiments import plots

    curves: dict[str, list[dict[int, float]]] = {}
    for t in trials:
        rows = read_eval_rows(Path(t["folder"]) / "eval.csv")
        if rows:
            curves.setdefault(t["trial"].split("/")[0], []).append(
                {int(r["steps"]): float(r["score_3d"]) for r in rows})
    return plots.sweep_curves(curves, out)
