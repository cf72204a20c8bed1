"""``quadfibs evaluate`` and ``quadfibs compare``: paired runs, records, files, figures.

Every result set is written to a temporary folder and swapped in whole (``atomic_dir``).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from gymnasium.utils import seeding
from rich.console import Console

from agents.policy import PPOCompensator
from experiments.compensators import (
    DEFAULT_CONTENDERS,
    contender,
    make_compensator,
    shipped_policy,
)
from experiments.evaluation.harm import harm_records
from experiments.evaluation.protocol import (
    DEFAULT_PROTOCOL,
    PROTOCOLS,
    check_protocol,
    episodes_for,
)
from experiments.evaluation.records import (
    T_SKIP,
    compare_records,
    paired_records,
    summary_record,
)
from experiments.evaluation.report import (
    report_markdown,
)
from experiments.progress import progress_display
from quad_env.envs.task import TrackingTask
from quad_env.episodes.scenarios import (
    AIR_SCENARIOS,
    BEYOND_SCENARIOS,
    EVAL_SCENARIOS,
    PAPER_SCENARIOS,
    SENSING_SCENARIOS,
    TRAIN_SCENARIO,
    TRAIN_SCENARIOS,
    Scenario,
    get_scenario,
)
from quad_env.episodes.seeds import TEST_SEED, check_evaluation_seeds
from quad_env.io import (
    atomic_dir,
    atomic_write_json,
    atomic_write_text,
    check_output_dir,
    exclusive,
)
from quad_env.physics.disturbance import air_velocity
from quad_env.runs.metrics import METRIC_NAMES
from quad_env.runs.rollout import Rollout, rollout, rollout_many

DEFAULT_SUITE = (*PAPER_SCENARIOS, *TRAIN_SCENARIOS, *EVAL_SCENARIOS, *AIR_SCENARIOS,
                 *SENSING_SCENARIOS, *BEYOND_SCENARIOS)
"""The compare suite: the paper's runs, the training distributions (held-out seeds), the
evaluation families the policy never trained on, and the beyond-authority family (apart)."""
__all__ = ["DEFAULT_SUITE", "CompareConfig", "EvaluateConfig", "LearningCurveConfig", "compare",
           "evaluate", "learning_curve"]


def run_suite(comps: dict, scenarios: Iterable[str | Scenario], seeds: Sequence[int],
              console: Console | None, record: bool = False, label: str | None = None,
              protocol: str = "flat") -> dict[tuple[str, str], Rollout]:
    """Every compensator on every scenario with the same seeds; shows progress.

    A scenario without randomness is one episode whatever the seed: it runs once. Under
    ``protocol`` a family may fly a multiple of ``len(seeds)`` episodes, the seeds going on
    from the first (:mod:`experiments.evaluation.protocol`). Progress is one bar per scenario
    (in a log: one line as each ends), or one for the whole suite under ``label`` (the
    robustness map's grid).
    """
    seeds = list(seeds)
    scens = list(map(get_scenario, scenarios))
    counts = [episodes_for(protocol, s.name, len(seeds)) for s in scens]
    check_evaluation_seeds(_seeds(seeds[0], max(counts, default=0)) if seeds else seeds)
    runs = [(scen, seeds[:1] if scen.deterministic else
             (seeds if k == len(seeds) else _seeds(seeds[0], k)))
            for scen, k in zip(scens, counts, strict=True)]
    out = {}
    # Time left is estimated from the contender-steps flown so far (episodes × duration) in
    # the batched families alone, timed from the first of them: a deterministic family's one
    # episode (and the compile before it) says nothing of the rate of a 256-row batch.
    work = [0.0 if scen.deterministic else len(s) * len(comps) * scen.duration
            for scen, s in runs]
    started: list[float] = []
    with progress_display(console, step=None) as progress:
        whole = None if label is None else progress.add_task(
            label, total=len(comps) * sum(len(s) for _, s in runs))
        done = 0
        for i, (scen, run_seeds) in enumerate(runs):
            total = len(run_seeds) * len(comps)
            task = whole if whole is not None else progress.add_task(
                f"{len(comps)} contenders × {scen.name}", total=total,
                suffix=lambda i=i: _time_left(
                    time.perf_counter() - started[0] if started else 0.0, work, i))
            if work[i] > 0 and not started:
                started.append(time.perf_counter())
            # Every contender on the same episodes in one batch (each equals its own rollout).
            rolls = rollout_many(comps, scen, run_seeds, record=record and scen.deterministic,
                                 progress=lambda k, task=task: progress.advance(task, k))
            done = done + total if whole is not None else total
            progress.update(task, completed=done)
            out.update({(scen.name, c): r for c, r in rolls.items()})
    return out


def _time_left(elapsed: float, work: Sequence[float], finished: int) -> str:
    """``; about N left`` after ``finished + 1`` of the ``work`` items, at the rate so far.

    Nothing until some work is done (``elapsed`` is timed from where the counted work began).
    """
    rest = sum(work[finished + 1:])
    if rest <= 0 or elapsed <= 0 or sum(work[:finished + 1]) <= 0:
        return ""
    left = elapsed * rest / max(sum(work[:finished + 1]), 1e-9)
    return f"; about {left / 60:.0f} min left" if left >= 90 else f"; about {left:.0f} s left"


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


def _more(protocol: str) -> str:
    """A caption's note of the families the protocol flies more often."""
    scaled = PROTOCOLS[protocol].multiples
    return "".join(f"; {k}× on {s}" for s, k in scaled.items())


@dataclass(frozen=True)
class EvaluateConfig:
    """``quadfibs evaluate``: one compensator on one scenario."""
    compensator: str = "fuzzy"
    """zero | fuzzy | fuzzy-paper | ppo | ppo:PATH."""
    scenario: str = "paper-wind"
    """Scenario name."""
    episodes: int = 256
    """Episodes (seeds ``seed`` … ``seed + episodes − 1``)."""
    seed: int = TEST_SEED
    """First episode seed (default: the test stream)."""
    out: Path | None = Path("results/evaluate")
    """Result folder (replaced whole); None writes nothing."""


@dataclass
class EvaluateResult:
    record: dict
    rollout: Rollout
    elapsed: float
    """Wall time [s]."""


def evaluate(cfg: EvaluateConfig, console: Console | None = None) -> EvaluateResult:
    """Run ``cfg`` and write ``episodes.csv`` and ``summary.json`` to ``cfg.out``."""
    if cfg.out is not None:
        check_output_dir(cfg.out)
    comp = make_compensator(cfg.compensator)
    scen = get_scenario(cfg.scenario)
    t0 = time.perf_counter()
    roll = next(iter(run_suite({comp.name: comp}, [scen], _seeds(cfg.seed, cfg.episodes),
                               console).values()))
    rec = summary_record(roll)
    rec["compensator_spec"] = cfg.compensator
    if cfg.out is not None:
        with atomic_dir(cfg.out) as tmp:
            atomic_write_text(tmp / "episodes.csv", episodes_csv([roll]))
            atomic_write_json(tmp / "summary.json", [rec])
    return EvaluateResult(rec, roll, time.perf_counter() - t0)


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


@dataclass(frozen=True)
class CompareConfig:
    """``quadfibs compare``: every contender (zero, fuzzy, DOB, PPO, …) on a scenario suite."""
    policy: str | None = None
    """PPO policy (weights-only .pt or SB3 zip); None: the shipped one."""
    compensators: tuple[str, ...] = DEFAULT_CONTENDERS
    """Contenders, in order (each is paired against those before it); ``ppo`` is ``policy``."""
    scenarios: tuple[str, ...] = DEFAULT_SUITE
    """The suite."""
    episodes: int = 256
    """Episodes per randomised scenario (deterministic ones run once), times the protocol's
    multiple for the families it lists."""
    seed: int = TEST_SEED
    """First episode seed."""
    protocol: str = DEFAULT_PROTOCOL
    """``full`` (more episodes where the verdict's power needs them) or ``flat``."""
    out: Path | None = Path("results/compare")
    """Result folder (replaced whole); None writes nothing (and draws no figures)."""
    robustness_map: bool = True
    """Also run the wind × mass grid."""
    sweep: Path | None = None
    """A scored sweep folder (``quadfibs sweep``): its ``sweep.md`` joins the report."""


@dataclass
class CompareResult:
    records: list[dict]
    paired: list[dict]
    rollouts: dict[tuple[str, str], Rollout]
    figures: list[tuple[Path, str]]
    """(path, caption) of every figure written."""
    elapsed: float
    harm: list[dict] = field(default_factory=list)
    """Do-no-harm figures per compensator (experiments.evaluation.harm), when paper-nominal ran."""


BYTES_KEPT = 8 * (4 + 4 + 1) + 1
"""What a rollout keeps per contender-episode and control step [bytes]: its errors,
compensation, saturation and valid flag (73), for every family until the report is written."""
BYTES_WORKING = 256
"""The working set of the family being flown, per contender-episode and control step
[bytes], on top of what is kept: 4,000 ``hover`` episodes (10 s, 500 steps) of one contender
peaked at 657 MB (issue 44's measurement), 329 bytes a step."""
MEMORY_SHARE = 0.8
"""The share of the machine's memory a compare may plan to use."""


def memory_estimate(n_contenders: int, suite: Sequence[Scenario], episodes: int,
                    protocol: str) -> int:
    """Peak bytes ``compare`` would need for its time series.

    Every family's kept series, plus the largest family's working set while it flies.
    """
    from quad_env.control.simulator import Rates

    dt = Rates().control_dt
    steps = [(1 if scen.deterministic else episodes_for(protocol, scen.name, episodes))
             * n_contenders * math.ceil(scen.duration / dt) for scen in suite]
    return BYTES_KEPT * sum(steps) + BYTES_WORKING * max(steps, default=0)


def _machine_memory() -> int:
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(n_contenders: int, suite: Sequence[Scenario], episodes: int,
                 protocol: str) -> None:
    """Refuse, before any work, a compare whose rollouts would not fit in memory.

    Raises:
        ValueError: with the estimate, the machine's memory and the largest ``--episodes``
            that would fit.
    """
    need = memory_estimate(n_contenders, suite, episodes, protocol)
    have = _machine_memory()
    if need <= MEMORY_SHARE * have:
        return
    per_episode = memory_estimate(n_contenders, suite, 1, protocol)
    fits = int(MEMORY_SHARE * have // max(per_episode, 1))
    raise ValueError(f"{episodes:,} episodes a family × {n_contenders} contenders × "
                     f"{len(suite)} scenarios would need about {need / 2**30:,.1f} GiB for "
                     f"their time series; this machine has {have / 2**30:.1f} GiB: valid "
                     f"--episodes up to about {fits:,}")


def compare(cfg: CompareConfig, console: Console | None = None) -> CompareResult:
    """Run ``cfg``; write the result set (report, JSON, CSV, figures) to ``cfg.out``.

    Checks before any work: the output folder, the memory the rollouts would need, and that
    no other compare is writing the same folder (it holds the folder's lock while it runs).
    """
    if cfg.out is None:
        return _compare(cfg, console)
    check_output_dir(cfg.out)
    with exclusive(cfg.out, "another quadfibs compare"):
        return _compare(cfg, console)


def _compare(cfg: CompareConfig, console: Console | None) -> CompareResult:
    from experiments.evaluation import plots  # lazy: matplotlib only where a figure is drawn

    if cfg.sweep is not None and not (Path(cfg.sweep) / "sweep.md").exists():
        raise ValueError(f"--sweep {str(cfg.sweep)!r} holds no scored sweep (no sweep.md): "
                         "score it first (quadfibs sweep --aggregate-only --out DIR)")
    policy = cfg.policy or str(shipped_policy())
    comps = dict(contender(c, policy) for c in cfg.compensators)
    if len(comps) != len(cfg.compensators):
        raise ValueError(f"contenders {list(cfg.compensators)} repeat a name; each needs "
                         "its own (an object's label is its `name` attribute)")
    suite = [get_scenario(s) for s in cfg.scenarios]
    check_protocol(cfg.protocol)
    check_memory(len(comps), suite, cfg.episodes, cfg.protocol)
    seeds = _seeds(cfg.seed, cfg.episodes)
    t0 = time.perf_counter()
    rolls = run_suite(comps, suite, seeds, console, record=True, protocol=cfg.protocol)
    records = compare_records(rolls)
    paired = paired_records(rolls)
    harm = harm_records(rolls)
    figures: list[tuple[Path, str]] = []
    if cfg.out is None:
        return CompareResult(records, paired, rolls, figures, time.perf_counter() - t0, harm)
    with atomic_dir(cfg.out) as tmp:
        for scen in [s.name for s in suite if s.name in PAPER_SCENARIOS]:
            recorded = {c: rolls[(scen, c)] for c in comps}
            figures += [(f, plots.paper_caption(int(f.stem[3:5]), recorded, scen))
                        for f in plots.paper_figures(recorded, tmp / "figures" / scen, scen)]
        figures.append((plots.bar_chart(records, tmp / "figures"),
                        "Mean failure-aware 3-D RMSE over all episodes [m] with 95 % bootstrap "
                        f"intervals, per scenario and compensator ({len(seeds)} episodes per "
                        f"randomised scenario{_more(cfg.protocol)}); hatched bars rest on "
                        "fewer than 10 episodes (the deterministic paper runs: one each) and "
                        "their intervals are "
                        "unreliable. Contenders by their CLI names (zero: the bare IBS)."
                        + (" The beyond-authority family, where every contender is expected "
                           "to fail, has its own panel and scale."
                           if any(s.name in BEYOND_SCENARIOS for s in suite) else "")))
        figures.append((plots.performance_profiles(rolls, tmp / "figures"),
                        f"Performance profiles of the randomised scenarios ({len(seeds)} "
                        f"episodes each{_more(cfg.protocol)}): the share of episodes that "
                        "succeed with a 3-D RMSE "
                        "≤ τ, against τ [m], with pointwise 95 % Wilson bands. Higher and "
                        "further left is better; the right end of a curve is the success rate. "
                        "A curve flat at 0 means no episode succeeded."))
        air = [s.name for s in suite if s.name in AIR_SCENARIOS]
        if air:
            figures.append(_gust_figure({c: rolls[(air[-1], c)] for c in comps}, tmp))
        if cfg.robustness_map:
            figures.append(_robustness_map(comps, seeds[:ROBUSTNESS_EPISODES], console, tmp))
        atomic_write_text(tmp / "episodes.csv", episodes_csv(rolls.values()))
        atomic_write_json(tmp / "summary.json", records)
        atomic_write_json(tmp / "paired.json", paired)
        atomic_write_json(tmp / "harm.json", harm)
        elapsed = time.perf_counter() - t0
        report = report_markdown(records, paired, figures, tmp, policy, seeds, elapsed, harm,
                                 protocol=cfg.protocol)
        if cfg.sweep is not None:
            report += "\n" + (Path(cfg.sweep) / "sweep.md").read_text()
        atomic_write_text(tmp / "report.md", report)
    figures = [(cfg.out / Path(f).relative_to(tmp), c) for f, c in figures]
    return CompareResult(records, paired, rolls, figures, elapsed, harm)


def _gust_figure(rolls: dict[str, Rollout], out: Path) -> tuple[Path, str]:
    """The gust record of one airspeed-wind episode and every compensator's response.

    The episode: the first on which some compensator fails (else the first).
    """
    from experiments.evaluation import plots  # lazy: matplotlib only where a figure is drawn

    first = next(iter(rolls.values()))
    failed = np.logical_or.reduce([r.failed for r in rolls.values()])
    episode = int(np.flatnonzero(failed)[0]) if failed.any() else 0
    seed = int(first.seeds[episode])
    task = TrackingTask(1, first.scenario)
    spec = task.sample(seeding.np_random(seed)[0])
    air = air_velocity(spec.dist, task.dt, first.errors.shape[1])[0]
    path = plots.gust_response(first.time - task.dt, air, rolls, episode, out / "figures",
                               first.scenario)
    return path, (f"{first.scenario}, test seed {seed}: top, the air velocity the vehicle "
                  "meets [m/s, world frame] (mean wind + Dryden turbulence, held over each "
                  "control period); below, each compensator's position error e = q − q_d [m] "
                  "per axis against time [s]. An × and a dotted line mark where an episode "
                  "ended early (the legend names why and when). The episode is the first of "
                  "the test set on which a compensator failed (else the first).")


def _robustness_map(comps: dict, seeds: Sequence[int], console: Console | None,
                    out: Path) -> tuple[Path, str]:
    from experiments.evaluation import plots  # lazy: matplotlib only where a figure is drawn

    grid = robustness_scenarios()
    rolls = run_suite(comps, grid, seeds, console,
                      label=f"{len(comps)} contenders × robustness map ({len(grid)} cells)")
    shape = (len(ROBUSTNESS_WINDS), len(ROBUSTNESS_MASSES))
    score = {c: np.array([rolls[(s.name, c)].mean_score(T_SKIP) for s in grid]).reshape(shape)
             for c in comps}
    success = {c: np.array([rolls[(s.name, c)].success_rate for s in grid]).reshape(shape)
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


@dataclass(frozen=True)
class LearningCurveConfig:
    """``quadfibs compare --checkpoints``: every checkpoint of one or more training runs."""
    runs: tuple[Path, ...]
    """Training run folders."""
    scenario: str = TRAIN_SCENARIO
    """Scenario the checkpoints are scored on."""
    episodes: int = 256
    """Test episodes per checkpoint."""
    seed: int = TEST_SEED
    """First episode seed."""
    out: Path | None = Path("results/learning-curve")
    """Result folder (replaced whole); None writes nothing."""


@dataclass
class LearningCurveResult:
    records: list[dict]
    """Per run and checkpoint: ``run``, ``steps``, ``score_3d_mean``, ``success_rate``."""
    references: dict[str, dict[str, float]]
    """Zero and fuzzy on the same episodes: ``score_3d_mean``, ``success_rate``."""
    figure: Path | None


def learning_curve(cfg: LearningCurveConfig, console: Console | None = None
                   ) -> LearningCurveResult:
    """Score every checkpoint of ``cfg.runs`` beside zero and fuzzy; the learning curve."""
    from agents.checkpoints import list_checkpoints
    from experiments.evaluation import plots  # lazy: matplotlib only where a figure is drawn

    if cfg.out is not None:
        check_output_dir(cfg.out)
    scen = get_scenario(cfg.scenario)
    seeds = _seeds(cfg.seed, cfg.episodes)
    runs: dict[str, dict[int, tuple[float, float]]] = {}
    for folder in cfg.runs:
        ckpts = list_checkpoints(folder)
        if not ckpts:
            raise ValueError(f"no checkpoints in {str(folder)!r} (a training run folder holds "
                             "rl_model_<steps>_steps.zip files; see quadfibs train)")
        curve = {}
        with progress_display(console) as progress:
            task = progress.add_task(f"checkpoints of {folder}", total=len(ckpts))
            for steps, path in ckpts:
                roll = rollout(PPOCompensator.load(path), scen, seeds, name="ppo")
                curve[steps] = (roll.mean_score(T_SKIP), roll.success_rate)
                progress.advance(task)
        runs[str(folder)] = curve
    refs = {}
    for c in ("zero", "fuzzy"):
        roll = rollout(make_compensator(c), scen, seeds, name=c)
        refs[c] = {"score_3d_mean": roll.mean_score(T_SKIP),
                   "success_rate": roll.success_rate}
    records = [{"run": k, "steps": int(s), "scenario": scen.name, "score_3d_mean": v[s][0],
                "success_rate": v[s][1]} for k, v in runs.items() for s in sorted(v)]
    if cfg.out is None:
        return LearningCurveResult(records, refs, None)
    common = sorted(set.intersection(*(set(c) for c in runs.values())))
    with atomic_dir(cfg.out) as tmp:
        plots.learning_curve(
            {k: np.array([v[s][0] for s in common]) for k, v in runs.items()},
            {k: np.array([v[s][1] for s in common]) for k, v in runs.items()},
            np.array(common),
            {c: (r["score_3d_mean"], r["success_rate"]) for c, r in refs.items()},
            tmp, episodes=len(seeds), scenario=scen.name)
        atomic_write_json(tmp / "checkpoints.json", {
            "scenario": scen.name, "seeds": seeds, "references": refs, "records": records})
    return LearningCurveResult(records, refs, cfg.out / "learning_curve.png")
