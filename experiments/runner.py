"""``quadfibs evaluate`` and ``quadfibs compare``: paired runs, statistics, files, figures."""

from __future__ import annotations

import csv
import io
import math
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from experiments import stats
from experiments.compensators import make_compensator, shipped_policy
from experiments.evaluate import Rollout, rollout
from experiments.metrics import METRIC_NAMES, PAPER_T_SKIP
from quad_env.io import atomic_write_json, atomic_write_text, git_commit, package_versions
from quad_env.scenarios import (
    EVAL_SCENARIOS,
    PAPER_SCENARIOS,
    TRAIN_SCENARIO,
    Scenario,
    get_scenario,
)

DEFAULT_SUITE = (*PAPER_SCENARIOS, TRAIN_SCENARIO, *EVAL_SCENARIOS)
"""The compare suite: the paper's runs, the training distribution (held-out seeds) and the
evaluation families the policy never trained on."""
T_SKIP = PAPER_T_SKIP


def make_console() -> Console:
    """A rich console; wide enough for the tables when output goes to a file or a pipe."""
    probe = Console()
    return probe if probe.is_terminal else Console(width=160)


def _progress(console: Console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=console, transient=False)


def run_suite(comps: dict, scenarios: Iterable[str | Scenario], seeds: Sequence[int],
              console: Console, record: bool = False) -> dict[tuple[str, str], Rollout]:
    """Every compensator on every scenario with the same seeds; shows progress."""
    out = {}
    scenarios = list(scenarios)
    with _progress(console) as progress:
        for scen in scenarios:
            name = get_scenario(scen).name
            for cname, comp in comps.items():
                task = progress.add_task(f"{cname:>6} × {name}", total=len(seeds))
                out[(name, cname)] = rollout(
                    comp, scen, seeds, name=cname, record=record,
                    progress=lambda k, task=task: progress.advance(task, k))
                progress.update(task, completed=len(seeds))
    return out


def summary_record(roll: Rollout, n_boot: int = 2000, seed: int = 0) -> dict:
    """One summary row: mean, IQM and 95% bootstrap intervals of each metric, failure rate.

    Tracking metrics are taken over the episodes that ran to the end (``episodes_completed``):
    an episode that crashed or diverged has no comparable RMSE, and it is counted in
    ``crash_rate`` (with ``failures`` by reason) instead. ``{metric}_ci95`` is the interval
    of the mean, ``{metric}_iqm_ci95`` that of the IQM.
    """
    m = roll.metrics(t_skip=T_SKIP)
    done = roll.completed
    rec: dict = {"compensator": roll.compensator, "scenario": roll.scenario,
                 "episodes": int(roll.seeds.size),
                 "episodes_completed": int(done.sum()),
                 "crash_rate": float(roll.failed.mean()),
                 "failures": _count(roll.reasons)}
    for key in ("rmse_3d", "rmse_x", "rmse_y", "rmse_z", "max_abs_error_xyz", "itae",
                "control_effort", "saturation_fraction"):
        values = m[key][done & np.isfinite(m[key])]
        s = stats.summarize(values, n_boot=n_boot, seed=seed) if values.size else None
        rec[f"{key}_mean"] = s["mean"] if s else math.nan
        rec[f"{key}_iqm"] = s["iqm"] if s else math.nan
        rec[f"{key}_ci95"] = s["mean_ci95"] if s else [math.nan, math.nan]
        rec[f"{key}_iqm_ci95"] = s["iqm_ci95"] if s else [math.nan, math.nan]
    rec["distinct_episodes"] = int(np.unique(np.round(m["rmse_3d"], 12)).size)
    return rec


def _count(reasons: Sequence[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in reasons:
        if r:
            out[r] = out.get(r, 0) + 1
    return out


def paired_records(rolls: dict[tuple[str, str], Rollout], n_boot: int = 2000) -> list[dict]:
    """Paired differences of rmse_3d (a − b) on the seeds both completed, and P(a better).

    Each pair once: fuzzy − zero, ppo − zero, ppo − fuzzy. ``pairs`` is the number of seeds
    both compensators completed; failures are compared through ``crash_rate_diff``.
    """
    out = []
    names = list(dict.fromkeys(c for _, c in rolls))
    for scen in dict.fromkeys(s for s, _ in rolls):
        rmse = {c: rolls[(scen, c)].metrics(T_SKIP)["rmse_3d"] for c in names}
        done = {c: rolls[(scen, c)].completed for c in names}
        for a in names:
            for b in ("zero", "fuzzy"):
                if a == b or a == "zero" or b not in rmse:
                    continue
                ok = done[a] & done[b] & np.isfinite(rmse[a]) & np.isfinite(rmse[b])
                ra, rb = rmse[a][ok], rmse[b][ok]
                rec = {"scenario": scen, "compensator": a, "against": b, "pairs": int(ok.sum()),
                       "crash_rate_diff": float(rolls[(scen, a)].failed.mean()
                                                - rolls[(scen, b)].failed.mean())}
                if ok.sum() == 0:
                    rec.update({k: math.nan for k in ("rmse_3d_diff_mean", "rmse_3d_diff_iqm",
                                                      "probability_of_improvement")})
                    rec.update({k: [math.nan, math.nan] for k in (
                        "rmse_3d_diff_mean_ci95", "rmse_3d_diff_iqm_ci95",
                        "probability_of_improvement_ci95")})
                    out.append(rec)
                    continue
                d_mean = stats.paired_difference(ra, rb, "mean", n_boot=n_boot)
                d_iqm = stats.paired_difference(ra, rb, "iqm", n_boot=n_boot)
                poi = stats.probability_of_improvement_ci(ra, rb, n_boot=n_boot, paired=True)
                rec.update({
                    "rmse_3d_diff_mean": d_mean["estimate"],
                    "rmse_3d_diff_mean_ci95": list(d_mean["ci95"]),
                    "rmse_3d_diff_iqm": d_iqm["estimate"],
                    "rmse_3d_diff_iqm_ci95": list(d_iqm["ci95"]),
                    "probability_of_improvement": poi["estimate"],
                    "probability_of_improvement_ci95": list(poi["ci95"]),
                })
                out.append(rec)
    return out


def episodes_csv(rolls: Iterable[Rollout]) -> str:
    """Per-episode metrics of every rollout as CSV text."""
    text = io.StringIO()
    fields = ["scenario", "compensator", "seed", *METRIC_NAMES, "crashed", "termination_reason"]
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    for roll in rolls:
        m = roll.metrics(T_SKIP)
        for i, seed in enumerate(roll.seeds):
            row = {"scenario": roll.scenario, "compensator": roll.compensator, "seed": int(seed)}
            row.update({k: f"{m[k][i]:.6g}" for k in METRIC_NAMES})
            row["crashed"] = int(roll.failed[i])
            row["termination_reason"] = roll.reasons[i]
            writer.writerow(row)
    return text.getvalue()


def summary_table(records: Sequence[dict], title: str) -> Table:
    table = Table(title=title)
    for col in ("scenario", "compensator", "n done", "RMSE 3-D mean [m]", "IQM [m]",
                "IQM 95% CI", "x", "y", "z", "max |e|", "crash rate"):
        table.add_column(col, justify="left" if col in ("scenario", "compensator") else "right")
    for r in records:
        lo, hi = r["rmse_3d_iqm_ci95"]
        table.add_row(r["scenario"], r["compensator"],
                      f"{r['episodes_completed']}/{r['episodes']}",
                      f"{r['rmse_3d_mean']:.4f}", f"{r['rmse_3d_iqm']:.4f}",
                      f"[{lo:.4f}, {hi:.4f}]", f"{r['rmse_x_mean']:.4f}",
                      f"{r['rmse_y_mean']:.4f}", f"{r['rmse_z_mean']:.4f}",
                      f"{r['max_abs_error_xyz_mean']:.3f}", f"{r['crash_rate']:.2f}")
    return table


def _seeds(first: int, episodes: int) -> list[int]:
    return list(range(first, first + episodes))



def evaluate_command(args) -> int:
    console = make_console()
    comp = make_compensator(args.compensator)
    scen = get_scenario(args.scenario)
    seeds = _seeds(args.seed, args.episodes)
    t0 = time.perf_counter()
    rolls = run_suite({comp.name: comp}, [scen], seeds, console)
    roll = next(iter(rolls.values()))
    rec = summary_record(roll)
    rec["compensator_spec"] = args.compensator
    out = Path(args.out)
    atomic_write_text(out / "episodes.csv", episodes_csv([roll]))
    atomic_write_json(out / "summary.json", [rec])
    console.print(summary_table([rec], f"quadfibs evaluate ({time.perf_counter() - t0:.1f} s)"))
    console.print(f"wrote {out / 'episodes.csv'} and {out / 'summary.json'}")
    return 0


ROBUSTNESS_WINDS = np.array([0.0, 4.0, 8.0, 12.0])
ROBUSTNESS_MASSES = np.array([1.0, 1.15, 1.3, 1.45])


def robustness_scenarios() -> list[Scenario]:
    """Wind magnitude × payload grid on the randomised trajectories (20 s, random direction)."""
    out = []
    for w in ROBUSTNESS_WINDS:
        for m in ROBUSTNESS_MASSES:
            out.append(Scenario(f"map-wind{w:g}-mass{m:g}", duration=20.0,
                                trajectories=("circle", "figure8"), wind_magnitude=(w, w),
                                mass_scale=(m, m), inertia_scale=(1.0, 1.0), mass_time=(5.0, 5.0)))
    return out


def compare_command(args) -> int:
    from experiments import plots

    console = make_console()
    out = Path(args.out)
    if args.checkpoints:
        return checkpoint_command(args, console)
    policy = args.policy or str(shipped_policy())
    comps = {"zero": make_compensator("zero"), "fuzzy": make_compensator("fuzzy"),
             "ppo": make_compensator(f"ppo:{policy}")}
    suite = [get_scenario(s) for s in (args.scenarios or DEFAULT_SUITE)]
    seeds = _seeds(args.seed, args.episodes)
    t0 = time.perf_counter()
    rolls = {}
    for scen in suite:
        # A scenario without randomness is one episode, whatever the seed: run it once.
        rolls.update(run_suite(comps, [scen], seeds[:1] if scen.deterministic else seeds,
                               console))
    suite = [s.name for s in suite]
    records = [summary_record(r) for r in rolls.values()]
    paired = paired_records(rolls)
    figures = []
    for scen in [s for s in suite if s in PAPER_SCENARIOS]:
        recorded = {c: rollout(comp, scen, seeds[:1], name=c, record=True)
                    for c, comp in comps.items()}
        figures += plots.paper_figures(recorded, out / "figures" / scen, scen)
    figures.append(plots.bar_chart(records, out / "figures"))
    if not args.no_map:
        grid = robustness_scenarios()
        map_rolls = run_suite(comps, grid, seeds[:8], console)
        values = {c: np.array([map_rolls[(s.name, c)].completed_rmse(T_SKIP) for s in grid])
                  .reshape(len(ROBUSTNESS_WINDS), -1) for c in comps}
        crashes = {c: np.array([map_rolls[(s.name, c)].failed.mean() for s in grid])
                   .reshape(len(ROBUSTNESS_WINDS), -1) for c in comps}
        figures.append(plots.robustness_map(ROBUSTNESS_WINDS, ROBUSTNESS_MASSES, values,
                                            out / "figures"))
        atomic_write_json(out / "robustness_map.json", {
            "winds_N": ROBUSTNESS_WINDS.tolist(), "mass_scales": ROBUSTNESS_MASSES.tolist(),
            "rmse_3d_mean_completed": {c: v.tolist() for c, v in values.items()},
            "crash_rate": {c: v.tolist() for c, v in crashes.items()}})
    atomic_write_text(out / "episodes.csv", episodes_csv(rolls.values()))
    atomic_write_json(out / "summary.json", records)
    atomic_write_json(out / "paired.json", paired)
    elapsed = time.perf_counter() - t0
    atomic_write_text(out / "report.md", report_markdown(records, paired, figures, out, policy,
                                                         seeds, elapsed))
    console.print(summary_table(records, f"quadfibs compare ({elapsed:.0f} s)"))
    console.print(paired_table(paired))
    console.print(f"wrote {out}/summary.json, paired.json, episodes.csv, report.md, figures/")
    return 0


def paired_table(paired: Sequence[dict]) -> Table:
    table = Table(title="paired differences of 3-D RMSE (negative = better), IQM with 95% CI")
    for col in ("scenario", "compensator", "vs", "pairs", "Δ IQM [m]", "95% CI", "P(better)",
                "Δ crash"):
        table.add_column(col)
    for p in paired:
        lo, hi = p["rmse_3d_diff_iqm_ci95"]
        table.add_row(p["scenario"], p["compensator"], p["against"], str(p["pairs"]),
                      f"{p['rmse_3d_diff_iqm']:+.4f}", f"[{lo:+.4f}, {hi:+.4f}]",
                      f"{p['probability_of_improvement']:.2f}", f"{p['crash_rate_diff']:+.2f}")
    return table


def report_markdown(records, paired, figures, out: Path, policy: str, seeds, elapsed) -> str:
    lines = ["# quadfibs compare", "",
             f"Policy: `{policy}`; seeds {seeds[0]}–{seeds[-1]} ({len(seeds)} episodes per "
             f"scenario, the same for every compensator); RMSE after the first {T_SKIP:g} s; "
             f"{elapsed:.0f} s on this machine.", "",
             f"Versions: {package_versions()}; commit {git_commit()}.", "",
             "## 3-D position RMSE [m]", "",
             "| scenario | compensator | mean | IQM | IQM 95% CI | x | y | z | crash rate |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        lo, hi = r["rmse_3d_iqm_ci95"]
        lines.append(f"| {r['scenario']} | {r['compensator']} | {r['rmse_3d_mean']:.4f} | "
                     f"{r['rmse_3d_iqm']:.4f} | [{lo:.4f}, {hi:.4f}] | {r['rmse_x_mean']:.4f} | "
                     f"{r['rmse_y_mean']:.4f} | {r['rmse_z_mean']:.4f} | {r['crash_rate']:.2f} |")
    lines += ["", "Tracking metrics are over the episodes that ran to the end; failures (crash, "
              "tilt, divergence) count in the crash rate. Paper scenarios hold no randomness: "
              "they run once (n = 1, no interval).", "",
              "## Paired differences (compensator − reference, same seeds)", "",
              "| scenario | compensator | vs | pairs | Δ IQM [m] | 95% CI | P(better) | "
              "Δ crash rate |",
              "|---|---|---|---|---|---|---|---|"]
    for p in paired:
        lo, hi = p["rmse_3d_diff_iqm_ci95"]
        lines.append(f"| {p['scenario']} | {p['compensator']} | {p['against']} | {p['pairs']} | "
                     f"{p['rmse_3d_diff_iqm']:+.4f} | [{lo:+.4f}, {hi:+.4f}] | "
                     f"{p['probability_of_improvement']:.2f} | {p['crash_rate_diff']:+.2f} |")
    lines += ["", "## Figures", ""]
    for f in figures:
        rel = Path(f).relative_to(out)
        lines.append(f"![{rel.stem}]({rel.as_posix()})")
    return "\n".join(lines) + "\n"


def checkpoint_command(args, console: Console) -> int:
    """Evaluate every checkpoint of one or more runs; learning curve vs zero and fuzzy."""
    from agents.policy import PPOCompensator
    from agents.train import list_checkpoints
    from experiments import plots

    out = Path(args.out)
    scen = get_scenario((args.scenarios or [TRAIN_SCENARIO])[0])
    seeds = _seeds(args.seed, args.episodes)
    runs: dict[str, dict[int, float]] = {}
    for folder in args.checkpoints:
        ckpts = list_checkpoints(folder)
        if not ckpts:
            raise ValueError(f"no checkpoints ({{prefix}}_{{steps}}_steps.zip) in {str(folder)!r}")
        with _progress(console) as progress:
            task = progress.add_task(f"checkpoints of {folder}", total=len(ckpts))
            curve = {}
            for steps, path in ckpts:
                roll = rollout(PPOCompensator.load(path), scen, seeds, name="ppo")
                curve[steps] = roll.completed_rmse(T_SKIP)
                progress.advance(task)
        runs[str(folder)] = curve
    refs = {c: rollout(make_compensator(c), scen, seeds, name=c).completed_rmse(T_SKIP)
            for c in ("zero", "fuzzy")}
    common = sorted(set.intersection(*(set(c) for c in runs.values())))
    steps = np.array(common)
    curves = {k: np.array([v[s] for s in common]) for k, v in runs.items()}
    fig = plots.learning_curve(curves, steps, refs, out)
    records = [{"run": k, "steps": int(s), "scenario": scen.name, "rmse_3d_mean": v[s]}
               for k, v in runs.items() for s in sorted(v)]
    atomic_write_json(out / "checkpoints.json", {"scenario": scen.name, "seeds": seeds,
                                                  "references": refs, "records": records})
    table = Table(title=f"checkpoints on {scen.name} ({len(seeds)} episodes)")
    for col in ("run", "steps", "rmse_3d mean [m]"):
        table.add_column(col)
    for r in records:
        table.add_row(r["run"], f"{r['steps']:,}", f"{r['rmse_3d_mean']:.4f}")
    console.print(table)
    console.print(f"zero: {refs['zero']:.4f} m, fuzzy: {refs['fuzzy']:.4f} m; wrote {fig}")
    return 0
