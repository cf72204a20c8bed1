r"""Training configs head to head: validation score against env steps and against wall time.

::

    python -m experiments.bench.trainer --configs OLD.toml NEW.toml --labels before after \
        --steps 5000000 --out results/bench-trainer

Trains each config in turn (never side by side, so that the timings share no core), from the same
seed — or, with ``--seeds``, seed by seed, every config at each — into ``--runs/LABEL``
(``--runs/LABEL/seed-S``; run folders, not committed), then reads each run's ``eval.csv``
(validation score and success at every checkpoint; ``wall_s``, training wall time to it,
set-up and validation included; and where it went: ``collect_s``, ``update_s``,
``validate_s``) and writes ``trainer.json``, ``trainer.md`` and ``trainer.png`` (score against
steps, score against wall time) into ``--out``.

Two questions, one run: at equal wall time (the shortest run's end), whose best validation
score so far is lower; at equal env steps (every checkpoint step all runs have), is the new
one not worse — each as the mean over a config's seeds, with every seed's figure beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from agents.config import TrainConfig, load_toml
from quad_env.io import atomic_write_json, atomic_write_text


def _rows(run: Path) -> list[dict[str, float]]:
    from agents.validation import read_eval_rows

    return [{k: float(v) for k, v in r.items()} for r in read_eval_rows(run / "eval.csv")]


def best_by(rows: list[dict[str, float]], wall: float) -> float:
    """The lowest validation score among checkpoints validated by ``wall`` seconds."""
    seen = [r["score_3d"] for r in rows if r["wall_s"] <= wall]
    return min(seen) if seen else float("nan")


def phase_split(rows: list[dict[str, float]]) -> dict[str, float]:
    """Seconds of the run by phase at its last row; ``other``: set-up and checkpoint writing.

    NaN where the run's eval.csv has no phase columns (runs before they existed).
    """
    from agents.validation import PHASES

    end = rows[-1]
    out = {k: end.get(f"{k}_s", float("nan")) for k in PHASES}
    out["other"] = end["wall_s"] - sum(out.values())
    return out


def _mean(values) -> float:
    """The mean; NaN if any value is (a seed with no checkpoint by the equal wall time)."""
    values = list(values)
    return sum(values) / len(values)


def compare(runs: dict[str, dict[int, list[dict[str, float]]]]) -> dict[str, Any]:
    """The head-to-head of finished runs' ``eval.csv`` rows (label → seed → rows).

    Equal wall time is the shortest run's end; "at equal steps" holds each label's mean over
    its seeds at every checkpoint step all runs have.
    """
    out: dict[str, Any] = {"runs": {}}
    every = [rows for seeds in runs.values() for rows in seeds.values()]
    equal_wall = min(r[-1]["wall_s"] for r in every)
    out["equal_wall_s"] = equal_wall
    for label, seeds in runs.items():
        per_seed = {}
        for seed, rows in seeds.items():
            end = rows[-1]
            per_seed[str(seed)] = {"steps": int(end["steps"]), "wall_s": end["wall_s"],
                                   "steps_per_s": end["steps"] / end["wall_s"],
                                   "best_score_3d": min(r["score_3d"] for r in rows),
                                   "best_by_equal_wall": best_by(rows, equal_wall),
                                   "phases_s": phase_split(rows), "curve": rows}
        runs_ = per_seed.values()
        out["runs"][label] = {
            "seeds": per_seed,
            **{k: _mean(r[k] for r in runs_)
               for k in ("steps_per_s", "best_score_3d", "best_by_equal_wall")},
            "phases_s": {k: _mean(r["phases_s"][k] for r in runs_)
                         for k in next(iter(runs_))["phases_s"]}}
    common = sorted(set.intersection(*({int(r["steps"]) for r in rows} for rows in every)))
    out["at_equal_steps"] = [
        {"steps": s, **{label: _mean(next(r["score_3d"] for r in rows if int(r["steps"]) == s)
                                     for rows in seeds.values())
                        for label, seeds in runs.items()}} for s in common]
    return out


def markdown(result: dict[str, Any]) -> str:
    labels = list(result["runs"])
    wall = result["equal_wall_s"]
    lines = ["# Training configs head to head", "",
             "Each figure the mean over the config's seeds (per seed in brackets).", "",
             "| config | seeds | env steps/s, end to end | collect / update / validate / "
             f"other [s] | best validation [m] | best by {wall:.0f} s [m] |",
             "|---|---|---|---|---|---|"]
    for k in labels:
        r = result["runs"][k]
        seeds = r["seeds"]
        ph = r["phases_s"]

        def each(key, fmt, seeds=seeds):
            return ", ".join(format(v[key], fmt) for v in seeds.values())

        lines.append(f"| {k} | {', '.join(seeds)} | {r['steps_per_s']:,.0f} "
                     f"({each('steps_per_s', ',.0f')}) | "
                     + " / ".join(f"{v:.0f}" for v in ph.values())
                     + f" | {r['best_score_3d']:.4f} ({each('best_score_3d', '.3f')}) | "
                     f"{r['best_by_equal_wall']:.4f} ({each('best_by_equal_wall', '.3f')}) |")
    if result["at_equal_steps"]:
        lines += ["", "At equal env steps (validation score [m], mean over seeds):", "",
                  "| steps | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
        for row in result["at_equal_steps"]:
            lines.append(f"| {row['steps']:,} | "
                         + " | ".join(f"{row[k]:.4f}" for k in labels) + " |")
    return "\n".join(lines) + "\n"


def figure(result: dict[str, Any], path: Path) -> Path:
    from experiments.evaluation.plots import plt, save

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for i, (label, r) in enumerate(result["runs"].items()):
        for j, run in enumerate(r["seeds"].values()):
            curve = run["curve"]
            kw = dict(color=f"C{i}", marker="o", ms=3, lw=1.2, alpha=0.8,
                      label=label if j == 0 else None)
            a.plot([c["steps"] / 1e6 for c in curve], [c["score_3d"] for c in curve], **kw)
            b.plot([c["wall_s"] for c in curve], [c["score_3d"] for c in curve], **kw)
    a.set_xlabel("env steps [M]")
    b.set_xlabel("wall time [s], set-up and validation included")
    a.set_ylabel("validation score [m] (failure-aware)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    b.legend()
    return save(fig, path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.bench.trainer",
                                description=__doc__.splitlines()[0])
    p.add_argument("--configs", nargs="+", type=Path, required=True, help="training TOMLs")
    p.add_argument("--labels", nargs="+", help="one per config (default: file stems)")
    p.add_argument("--steps", type=int, help="env steps per run (default: each config's)")
    p.add_argument("--checkpoint-every", type=int,
                   help="validate every this many steps (default: each config's)")
    p.add_argument("--seeds", nargs="+", type=int,
                   help="train every config at each of these seeds, into --runs/LABEL/seed-S "
                   "(default: each config's own seed, into --runs/LABEL)")
    p.add_argument("--runs", type=Path, default=Path("runs/bench-trainer"))
    p.add_argument("--out", type=Path, default=Path("results/bench-trainer"))
    args = p.parse_args(argv)
    labels = args.labels or [c.stem for c in args.configs]
    if len(labels) != len(args.configs) or len(set(labels)) != len(labels):
        p.error(f"--labels {labels}: valid: one distinct label per config")
    for flag, value in (("--steps", args.steps), ("--checkpoint-every", args.checkpoint_every)):
        if value is not None and value < 1:
            p.error(f"{flag} {value}: valid: an integer >= 1")
    if args.seeds is not None and (len(set(args.seeds)) != len(args.seeds)
                                   or not all(0 <= s < 2**31 for s in args.seeds)):
        p.error(f"--seeds {args.seeds}: valid: distinct integers in [0, 2**31)")
    from agents.train import train

    cfgs = {}
    for label, path in zip(labels, args.configs, strict=True):
        try:
            cfg = TrainConfig.from_dict(load_toml(path))
        except (TypeError, ValueError) as exc:
            p.error(f"--configs {path}: {exc}")
        over = {"total_timesteps": args.steps, "checkpoint_every": args.checkpoint_every}
        cfgs[label] = dataclasses.replace(cfg, progress=False,
                                          **{k: v for k, v in over.items() if v is not None})
    # Seed by seed, every config in turn: host drift meets each config alike.
    plan = [(label, seed) for seed in (args.seeds or [None]) for label in labels]
    runs: dict[str, dict[int, list[dict[str, float]]]] = {label: {} for label in labels}
    for label, seed in plan:
        cfg = cfgs[label] if seed is None else dataclasses.replace(cfgs[label], seed=seed)
        folder = args.runs / label if seed is None else args.runs / label / f"seed-{seed}"
        if not (folder / "eval.csv").exists():
            print(f"training {label} (seed {cfg.seed}) into {folder}", file=sys.stderr,
                  flush=True)
            train(cfg, folder)
        runs[label][cfg.seed] = _rows(folder)
    result = compare(runs)
    atomic_write_json(args.out / "trainer.json", result)
    atomic_write_text(args.out / "trainer.md", markdown(result))
    figure(result, args.out / "trainer.png")
    print(markdown(result) + f"wrote {args.out}/trainer.{{json,md,png}}")
    print(json.dumps({k: round(r["best_by_equal_wall"], 4) for k, r in result["runs"].items()}))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
