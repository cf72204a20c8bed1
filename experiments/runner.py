"""``quadfibs evaluate`` and ``quadfibs compare``: paired runs, records, files, figures.

Every result set is written to a temporary folder and swapped in whole (``atomic_dir``).
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from agents.io import atomic_dir, atomic_write_json, atomic_write_text, check_output_dir
from experiments.compensators import make_compensator, shipped_policy
from experiments.records import (
    T_SKIP,
    common_completed,
    compare_records,
    paired_records,
    summary_record,
)
from experiments.report import (
    PAIRED_COLUMNS,
    SUMMARY_COLUMNS,
    make_console,
    paired_rows,
    report_markdown,
    rich_table,
    summary_rows,
)
from quad_env.metrics import METRIC_NAMES
from quad_env.rollout import Rollout, rollout
from quad_env.scenarios import (
    BEYOND_SCENARIOS,
    EVAL_SCENARIOS,
    PAPER_SCENARIOS,
    TRAIN_SCENARIO,
    Scenario,
    get_scenario,
)

DEFAULT_SUITE = (*PAPER_SCENARIOS, TRAIN_SCENARIO, *EVAL_SCENARIOS, *BEYOND_SCENARIOS)
"""The compare suite: the paper's runs, the training distribution (held-out seeds), the
evaluation families the policy never trained on, and the beyond-authority family (apart)."""
__all__ = ["DEFAULT_SUITE", "compare_command", "evaluate_command", "make_console"]


def _progress(console: Console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=console, transient=False)


def run_suite(comps: dict, scenarios: Iterable[str | Scenario], seeds: Sequence[int],
              console: Console, record: bool = False) -> dict[tuple[str, str], Rollout]:
    """Every compensator on every scenario with the same seeds; shows progress.

    A scenario without randomness is one episode whatever the seed: it runs once.
    """
    out = {}
    with _progress(console) as progress:
        for scen in scenarios:
            scen = get_scenario(scen)
            run_seeds = list(seeds)[:1] if scen.deterministic else list(seeds)
            for cname, comp in comps.items():
                task = progress.add_task(f"{cname:>6} × {scen.name}", total=len(run_seeds))
                out[(scen.name, cname)] = rollout(
                    comp, scen, run_seeds, name=cname, record=record and scen.deterministic,
                    progress=lambda k, task=task: progress.advance(task, k))
                progress.update(task, completed=len(run_seeds))
    return out


def episodes_csv(rolls: Iterable[Rollout]) -> str:
    """Per-episode metrics of every rollout as CSV text."""
    text = io.StringIO()
    fields = ["scenario", "compensator", "seed", "score_3d", *METRIC_NAMES, "success",
              "termination_reason"]
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    for roll in rolls:
        m = roll.metrics(T_SKIP)
        for i, seed in enumerate(roll.seeds):
            row = {"scenario": roll.scenario, "compensator": roll.compensator, "seed": int(seed)}
            row.update({k: f"{m[k][i]:.6g}" for k in ("score_3d", *METRIC_NAMES)})
            row["success"] = int(roll.completed[i])
            row["termination_reason"] = roll.reasons[i]
            writer.writerow(row)
    return text.getvalue()


def _seeds(first: int, episodes: int) -> list[int]:
    return list(range(first, first + episodes))


def evaluate_command(args) -> int:
    check_output_dir(args.out)
    console = make_console()
    comp = make_compensator(args.compensator)
    scen = get_scenario(args.scenario)
    seeds = _seeds(args.seed, args.episodes)
    t0 = time.perf_counter()
    roll = next(iter(run_suite({comp.name: comp}, [scen], seeds, console).values()))
    rec = summary_record(roll)
    rec["compensator_spec"] = args.compensator
    with atomic_dir(args.out) as tmp:
        atomic_write_text(tmp / "episodes.csv", episodes_csv([roll]))
        atomic_write_json(tmp / "summary.json", [rec])
    console.print(rich_table(f"quadfibs evaluate ({time.perf_counter() - t0:.1f} s)",
                             SUMMARY_COLUMNS, summary_rows([rec])))
    console.print(f"wrote {args.out / 'episodes.csv'} and {args.out / 'summary.json'}")
    return 0


ROBUSTNESS_WINDS = np.array([0.0, 4.0, 8.0, 12.0])
ROBUSTNESS_MASSES = np.array([1.0, 1.15, 1.3, 1.45])
ROBUSTNESS_EPISODES = 16


def robustness_scenarios() -> list[Scenario]:
    """Wind magnitude × payload grid on circles and figure-eights (20 s, random direction).

    The grid deliberately crosses the IBS's authority (``authority="any"``): its top rows
    need more tilt than the IBS has.
    """
    return [Scenario(f"map-wind{w:g}-mass{m:g}", duration=20.0,
                     trajectories=("circle", "figure8"), wind_magnitude=(w, w),
                     mass_scale=(m, m), inertia_scale=(1.0, 1.0), mass_time=(5.0, 5.0),
                     authority="any")
            for w in ROBUSTNESS_WINDS for m in ROBUSTNESS_MASSES]


def compare_command(args) -> int:
    from experiments import plots

    check_output_dir(args.out)
    console = make_console()
    if args.checkpoints:
        return checkpoint_command(args, console)
    policy = args.policy or str(shipped_policy())
    comps = {"zero": make_compensator("zero"), "fuzzy": make_compensator("fuzzy"),
             "ppo": make_compensator(f"ppo:{policy}")}
    suite = [get_scenario(s) for s in (args.scenarios or DEFAULT_SUITE)]
    seeds = _seeds(args.seed, args.episodes)
    t0 = time.perf_counter()
    rolls = run_suite(comps, suite, seeds, console, record=True)
    records = compare_records(rolls)
    paired = paired_records(rolls)
    with atomic_dir(args.out) as tmp:
        figures = []
        for scen in [s.name for s in suite if s.name in PAPER_SCENARIOS]:
            recorded = {c: rolls[(scen, c)] for c in comps}
            figures += [(f, f"{scen}: the paper's Fig. {f.stem[3:5]} with all three "
                         "compensators (one deterministic episode).")
                        for f in plots.paper_figures(recorded, tmp / "figures" / scen, scen)]
        figures.append((plots.bar_chart(records, tmp / "figures"),
                        "Mean failure-aware 3-D RMSE over all episodes [m] with 95 % bootstrap "
                        "intervals, per scenario and compensator; hatched bars rest on fewer "
                        "than 10 episodes (the deterministic paper runs: one each)."))
        figures.append((plots.performance_profiles(rolls, tmp / "figures"),
                        f"Performance profiles of the randomised scenarios ({len(seeds)} "
                        "episodes each): the share of episodes that succeed with a 3-D RMSE "
                        "≤ τ, against τ, with pointwise 95 % Wilson bands. Higher is better; "
                        "the right end of a curve is the success rate."))
        if not args.no_map:
            figures.append(_robustness_map(comps, seeds[:ROBUSTNESS_EPISODES], console, tmp))
        atomic_write_text(tmp / "episodes.csv", episodes_csv(rolls.values()))
        atomic_write_json(tmp / "summary.json", records)
        atomic_write_json(tmp / "paired.json", paired)
        elapsed = time.perf_counter() - t0
        atomic_write_text(tmp / "report.md", report_markdown(records, paired, figures, tmp,
                                                             policy, seeds, elapsed))
    console.print(rich_table(f"quadfibs compare ({elapsed:.0f} s)", SUMMARY_COLUMNS,
                             summary_rows(records)))
    console.print(rich_table("paired differences of the failure-aware score (negative = "
                             "better)", PAIRED_COLUMNS, paired_rows(paired)))
    console.print(f"wrote {args.out}/summary.json, paired.json, episodes.csv, report.md, "
                  "figures/")
    return 0


def _robustness_map(comps: dict, seeds: Sequence[int], console: Console,
                    out: Path) -> tuple[Path, str]:
    from experiments import plots

    grid = robustness_scenarios()
    rolls = run_suite(comps, grid, seeds, console)
    shape = (len(ROBUSTNESS_WINDS), len(ROBUSTNESS_MASSES))
    score = {c: np.array([rolls[(s.name, c)].mean_score(T_SKIP) for s in grid]).reshape(shape)
             for c in comps}
    success = {c: np.array([rolls[(s.name, c)].completed.mean() for s in grid]).reshape(shape)
               for c in comps}
    path = plots.robustness_map(ROBUSTNESS_WINDS, ROBUSTNESS_MASSES, score, success,
                                out / "figures")
    atomic_write_json(out / "robustness_map.json", {
        "winds_N": ROBUSTNESS_WINDS.tolist(), "mass_scales": ROBUSTNESS_MASSES.tolist(),
        "episodes_per_cell": len(seeds),
        "score_3d_mean": {c: v.tolist() for c, v in score.items()},
        "success_rate": {c: v.tolist() for c, v in success.items()}})
    return path, (f"Mean failure-aware 3-D RMSE [m] (colour, number) and success rate (second "
                  f"line) over wind force magnitude × payload, {len(seeds)} episodes per cell "
                  "(the same for every compensator); the grid crosses the IBS's authority.")


def checkpoint_command(args, console: Console) -> int:
    """Evaluate every checkpoint of one or more runs; learning curve vs zero and fuzzy."""
    from agents.policy import PPOCompensator
    from agents.train import list_checkpoints
    from experiments import plots

    out = Path(args.out)
    scen = get_scenario((args.scenarios or [TRAIN_SCENARIO])[0])
    seeds = _seeds(args.seed, args.episodes)
    runs: dict[str, dict[int, tuple[float, float]]] = {}
    for folder in args.checkpoints:
        ckpts = list_checkpoints(folder)
        if not ckpts:
            raise ValueError(f"no checkpoints ({{prefix}}_{{steps}}_steps.zip) in {str(folder)!r}")
        with _progress(console) as progress:
            task = progress.add_task(f"checkpoints of {folder}", total=len(ckpts))
            curve = {}
            for steps, path in ckpts:
                roll = rollout(PPOCompensator.load(path), scen, seeds, name="ppo")
                curve[steps] = (roll.mean_score(T_SKIP), float(roll.completed.mean()))
                progress.advance(task)
        runs[str(folder)] = curve
    refs = {}
    for c in ("zero", "fuzzy"):
        roll = rollout(make_compensator(c), scen, seeds, name=c)
        refs[c] = (roll.mean_score(T_SKIP), float(roll.completed.mean()))
    common = sorted(set.intersection(*(set(c) for c in runs.values())))
    steps = np.array(common)
    with atomic_dir(out) as tmp:
        fig = plots.learning_curve(
            {k: np.array([v[s][0] for s in common]) for k, v in runs.items()},
            {k: np.array([v[s][1] for s in common]) for k, v in runs.items()},
            steps, refs, tmp, episodes=len(seeds), scenario=scen.name)
        records = [{"run": k, "steps": int(s), "scenario": scen.name,
                    "score_3d_mean": v[s][0], "success_rate": v[s][1]}
                   for k, v in runs.items() for s in sorted(v)]
        atomic_write_json(tmp / "checkpoints.json", {
            "scenario": scen.name, "seeds": seeds,
            "references": {c: {"score_3d_mean": s, "success_rate": r}
                           for c, (s, r) in refs.items()},
            "records": records})
    table = Table(title=f"checkpoints on {scen.name} ({len(seeds)} episodes)")
    for col in ("run", "steps", "score mean [m]", "success"):
        table.add_column(col)
    for r in records:
        table.add_row(r["run"], f"{r['steps']:,}", f"{r['score_3d_mean']:.4f}",
                      f"{100 * r['success_rate']:.1f} %")
    console.print(table)
    console.print(f"zero: {refs['zero'][0]:.4f} m, fuzzy: {refs['fuzzy'][0]:.4f} m; wrote "
                  f"{out / Path(fig).name}")
    return 0


__all__ += ["common_completed", "checkpoint_command"]
