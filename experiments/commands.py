"""Argument parsing of the ``quadfibs`` subcommands.

Each handler only turns arguments into the typed config of an in-process function
(:func:`experiments.runner.evaluate`, ``compare``, ``learning_curve``,
:func:`experiments.paper.run_paper`, :func:`experiments.bench.run_bench`), calls it and
prints its result; tests and notebooks call those functions directly.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.io import atomic_write_json
from quad_env.seeds import TEST_SEED


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is invalid; valid: an integer >= 1")
    return value


def add_bench(sub) -> None:
    p = sub.add_parser("bench", help="measure physics, env and training throughput")
    p.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    p.add_argument("--repeats", type=_positive_int, default=3, help="timings per figure (best)")
    p.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    from rich.table import Table

    from experiments.bench import machine, run_bench
    from experiments.report import make_console

    console = make_console()
    info = machine()
    console.print(f"machine: {info['cpu']}, {info['cores']} cores, Python {info['python']}, "
                  f"numba threads {info['numba_threads']}")
    rows = run_bench(quick=args.quick, repeats=args.repeats)
    table = Table(title="quadfibs bench" + (" (quick)" if args.quick else ""))
    for col in ("what", "n", "value", "unit", "target", "met"):
        table.add_column(col, justify="right" if col in ("n", "value", "target") else "left")
    for r in rows:
        met = "" if r["target"] is None else ("yes" if r["value"] >= r["target"] else "NO")
        table.add_row(r["what"], str(r["n"]), f"{r['value']:,.0f}", r["unit"],
                      "" if r["target"] is None else f"{r['target']:,}", met)
    console.print(table)
    if args.json:
        atomic_write_json(args.json, {"machine": info, "quick": args.quick, "rows": rows})
    return 0


def add_paper(sub) -> None:
    p = sub.add_parser("paper", help="reproduce the paper: IBS vs FIBS on the paper scenarios")
    p.add_argument("--out", type=Path, default=Path("results/paper"), help="output directory")
    p.add_argument("--fuzzy-gains", choices=("retuned", "paper"), default="retuned",
                   help="fuzzy gains (paper's destabilise the default 50 Hz slot)")
    p.set_defaults(func=cmd_paper)


def cmd_paper(args) -> int:
    from experiments.paper import run_paper

    run_paper(args.out, fuzzy_gains=args.fuzzy_gains)
    return 0


def add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="evaluate one compensator on one scenario")
    p.add_argument("--compensator", default="fuzzy", help="zero | fuzzy | fuzzy-paper | ppo:PATH")
    p.add_argument("--scenario", default="paper-wind", help="scenario name")
    p.add_argument("--episodes", type=_positive_int, default=256, help="episodes (seeds)")
    p.add_argument("--seed", type=int, default=TEST_SEED,
                   help="first episode seed (default: the test seeds, apart from training's)")
    p.add_argument("--out", type=Path, default=Path("results/evaluate"), help="output directory")
    p.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args) -> int:
    from experiments.report import make_console, print_evaluate
    from experiments.runner import EvaluateConfig, evaluate

    console = make_console()
    result = evaluate(EvaluateConfig(compensator=args.compensator, scenario=args.scenario,
                                     episodes=args.episodes, seed=args.seed, out=args.out),
                      console)
    print_evaluate(result, console)
    console.print(f"wrote {args.out / 'episodes.csv'} and {args.out / 'summary.json'}")
    return 0


def add_compare(sub) -> None:
    p = sub.add_parser("compare", help="every compensator × a scenario suite × seeds")
    p.add_argument("--policy", default=None,
                   help="PPO checkpoint (default: the shipped policy)")
    p.add_argument("--checkpoints", type=Path, nargs="+", default=None,
                   help="training run folder(s): evaluate every checkpoint (learning curve)")
    p.add_argument("--scenarios", nargs="+", default=None, help="scenario suite")
    p.add_argument("--episodes", type=_positive_int, default=256,
                   help="episodes per randomised scenario (deterministic ones run once)")
    p.add_argument("--seed", type=int, default=TEST_SEED,
                   help="first episode seed (default: the test seeds, apart from training's)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default results/compare, with --checkpoints "
                        "results/learning-curve)")
    p.add_argument("--no-map", action="store_true", help="skip the wind × mass robustness map")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    from experiments.report import make_console, print_compare, print_learning_curve
    from experiments.runner import (
        DEFAULT_SUITE,
        CompareConfig,
        LearningCurveConfig,
        compare,
        learning_curve,
    )

    console = make_console()
    if args.checkpoints:
        out = args.out or Path("results/learning-curve")
        result = learning_curve(LearningCurveConfig(
            runs=tuple(args.checkpoints), scenario=(args.scenarios or ["train"])[0],
            episodes=args.episodes, seed=args.seed, out=out), console)
        print_learning_curve(result, console)
        console.print(f"wrote {out}/checkpoints.json and learning_curve.png")
        return 0
    out = args.out or Path("results/compare")
    result = compare(CompareConfig(policy=args.policy,
                                   scenarios=tuple(args.scenarios or DEFAULT_SUITE),
                                   episodes=args.episodes, seed=args.seed, out=out,
                                   robustness_map=not args.no_map), console)
    print_compare(result, console)
    console.print(f"wrote {out}/summary.json, paired.json, episodes.csv, report.md, figures/")
    return 0
