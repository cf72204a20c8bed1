"""Argument parsing of the ``quadfibs`` subcommands.

Each handler only turns arguments into the typed config of an in-process function
(:func:`experiments.evaluation.runner.evaluate`, ``compare``, ``learning_curve``,
:func:`experiments.evaluation.paper.run_paper`, :func:`experiments.bench.throughput.run_bench`),
calls it and
prints its result; tests and notebooks call those functions directly. Handlers import their
modules when they run, so that building the parser (``quadfibs --help``, a bad argument)
loads neither torch, SB3, Ray nor matplotlib.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import textwrap
from pathlib import Path

from experiments.arguments import positive_int
from quad_env.episodes.seeds import TEST_SEED
from quad_env.io import atomic_write_json


def add_bench(sub) -> None:
    p = sub.add_parser("bench", help="measure physics, env and training throughput")
    p.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    p.add_argument("--repeats", type=positive_int, default=3, help="timings per figure (best)")
    p.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    from rich.table import Table

    from experiments.bench.throughput import machine, run_bench
    from experiments.evaluation.report import make_console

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
        value = f"{r['value']:.3f}" if r["unit"] == "ratio" else f"{r['value']:,.0f}"
        table.add_row(r["what"], str(r["n"]), value, r["unit"],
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
    from experiments.evaluation.paper import run_paper

    run_paper(args.out, fuzzy_gains=args.fuzzy_gains)
    return 0


def add_scenarios(sub) -> None:
    p = sub.add_parser("scenarios", help="list every scenario family: version, what it draws, "
                       "its held-out axis")
    p.add_argument("--scenario-file", type=Path, nargs="*", default=[],
                   help="also show the families these TOML files define")
    p.set_defaults(func=cmd_scenarios)


def cmd_scenarios(args) -> int:
    from experiments.cli.scenario_file import listing, load_scenario_file
    from experiments.evaluation.report import make_console, rich_table
    from quad_env.episodes.scenarios import SCENARIOS

    families = dict(SCENARIOS)
    families.update({s.name: s for s in map(load_scenario_file, args.scenario_file)})
    make_console().print(rich_table(
        "scenario families (quad_env.episodes.scenarios; ranges drawn uniformly per episode)",
        ("scenario", "version", "duration", "draws", "held out on"), listing(families)))
    return 0


def add_render(sub) -> None:
    p = sub.add_parser("render", help="a video of one episode, every contender side by side")
    p.add_argument("--compensators", nargs="+", default=["zero", "fuzzy", "dob", "ppo"],
                   help="contenders, as for compare (names, ppo:PATH, sb3:PATH, MODULE:ATTR)")
    p.add_argument("--policy", default=None, help="PPO checkpoint for ppo (default: shipped)")
    p.add_argument("--scenario", default="air-turbulent", help="scenario name")
    p.add_argument("--scenario-file", type=Path, default=None,
                   help="a scenario of your own from a TOML file (replaces --scenario)")
    p.add_argument("--seed", type=int, default=TEST_SEED, help="the episode's seed")
    p.add_argument("--fps", type=float, default=10.0, help="frames per simulated second")
    p.add_argument("--out", type=Path, default=Path("episode.gif"), help=".gif or .mp4")
    p.set_defaults(func=cmd_render)


def cmd_render(args) -> int:
    from experiments.cli.scenario_file import load_scenario_file
    from experiments.evaluation.render import render
    from quad_env.episodes.seeds import check_evaluation_seeds

    check_evaluation_seeds([args.seed])
    scenario = load_scenario_file(args.scenario_file) if args.scenario_file else args.scenario
    path = render(args.compensators, scenario, args.seed, args.out, args.fps, args.policy)
    print(f"wrote {path}")
    return 0


def add_evaluate(sub) -> None:
    from experiments.compensators import CHOICES

    p = sub.add_parser("evaluate", help="evaluate one compensator on one scenario")
    p.add_argument("--compensator", default="fuzzy",
                   help=" | ".join(CHOICES))
    p.add_argument("--scenario", default="paper-wind", help="scenario name")
    p.add_argument("--scenario-file", type=Path, default=None,
                   help="a scenario of your own from a TOML file (Scenario's field names; "
                        "replaces --scenario)")
    p.add_argument("--episodes", type=positive_int, default=256, help="episodes (seeds)")
    p.add_argument("--seed", type=int, default=TEST_SEED,
                   help="first episode seed (default: the test seeds, apart from training's)")
    p.add_argument("--out", type=Path, default=Path("results/evaluate"), help="output directory")
    p.set_defaults(func=cmd_evaluate)


def cmd_evaluate(args) -> int:
    from experiments.evaluation.report import make_console, print_evaluate
    from experiments.evaluation.runner import EvaluateConfig, evaluate

    console = make_console()
    from experiments.cli.scenario_file import load_scenario_file

    scenario = load_scenario_file(args.scenario_file) if args.scenario_file else args.scenario
    result = evaluate(EvaluateConfig(compensator=args.compensator, scenario=scenario,
                                     episodes=args.episodes, seed=args.seed, out=args.out),
                      console)
    print_evaluate(result, console)
    console.print(f"wrote {args.out / 'episodes.csv'} and {args.out / 'summary.json'}")
    return 0


def add_compare(sub) -> None:
    from experiments.compensators import DEFAULT_CONTENDERS, REGISTRY
    from experiments.evaluation.protocol import CLI_PROTOCOL, PROTOCOLS

    p = sub.add_parser("compare", help="every compensator × a scenario suite × seeds")
    p.add_argument("--policy", default=None,
                   help="PPO checkpoint (default: the shipped policy)")
    p.add_argument("--checkpoints", type=Path, nargs="+", default=None,
                   help="training run folder(s): evaluate every checkpoint (learning curve)")
    p.add_argument("--scenarios", nargs="+", default=None, help="scenario suite")
    p.add_argument("--scenario-file", type=Path, nargs="+", default=[],
                   help="scenarios of your own from TOML files (Scenario's field names), "
                        "added to the suite (alone unless --scenarios is given)")
    p.add_argument("--episodes", type=positive_int, default=None,
                   help="episodes per randomised scenario (deterministic ones run once), "
                        "times the protocol's multiple where it asks for more (default: the "
                        "protocol's, " + ", ".join(f"{k} {v.episodes}"
                                                   for k, v in PROTOCOLS.items()) + ")")
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default=CLI_PROTOCOL,
                   help="quick (the default: 64 episodes a family, no robustness map, into "
                        "results/compare-quick, about two minutes), full (the published "
                        "protocol, into results/compare: 256 a family, 2x on air-breeze, 4x on "
                        "air-turbulent, where the verdict's power needs them) or flat (256 on "
                        "every family)")
    p.add_argument("--seed", type=int, default=TEST_SEED,
                   help="first episode seed (default: the test seeds, apart from training's)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: the protocol's, results/compare-quick or "
                        "results/compare; with --checkpoints results/learning-curve)")
    p.add_argument("--no-map", action="store_true", help="skip the wind × mass robustness map")
    p.add_argument("--compensators", nargs="+", default=list(DEFAULT_CONTENDERS),
                   help="contenders in order, each paired against those before it "
                        f"({' | '.join(REGISTRY)}; "
                        "ppo is --policy; MODULE:ATTR: a compensator object, class or factory "
                        "by import path; or a name an installed package lists under the "
                        "entry-point group quadfibs.compensators)")
    p.add_argument("--sweep", type=Path, default=None,
                   help="a scored sweep folder: its runs-level section joins report.md")
    p.add_argument("--tables", action="store_true",
                   help="also print the full tables (per compensator, paired differences, do "
                        "no harm), as report.md has them")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    from experiments.evaluation.protocol import PROTOCOLS
    from experiments.evaluation.report import (
        make_console,
        print_compare,
        print_compare_summary,
        print_learning_curve,
    )
    from experiments.evaluation.runner import (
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
            episodes=args.episodes or PROTOCOLS["full"].episodes, seed=args.seed, out=out),
            console)
        print_learning_curve(result, console)
        console.print(f"wrote {out}/checkpoints.json and learning_curve.png")
        return 0
    protocol = PROTOCOLS[args.protocol]
    out = args.out or Path(protocol.out)
    result = compare(CompareConfig(policy=args.policy, compensators=tuple(args.compensators),
                                   scenarios=_suite(args),
                                   episodes=args.episodes or protocol.episodes, seed=args.seed,
                                   out=out, protocol=args.protocol,
                                   robustness_map=protocol.robustness_map and not args.no_map,
                                   sweep=args.sweep), console)
    if args.tables:
        print_compare(result, console)
    print_compare_summary(result, console)
    plain = {"markup": False, "highlight": False, "soft_wrap": True}  # a path, whole
    console.print(f"wrote {out}/: summary.json, paired.json, episodes.csv, figures/", **plain)
    console.print(f"report: {out / 'report.md'}", **plain)
    return 0


def _suite(args) -> tuple:
    """The compare suite: --scenarios (default: the shipped one) plus --scenario-file's."""
    from experiments.cli.scenario_file import load_scenario_file
    from experiments.evaluation.runner import DEFAULT_SUITE

    files = tuple(load_scenario_file(f) for f in args.scenario_file)
    named = tuple(args.scenarios or (() if files else DEFAULT_SUITE))
    return named + files


def _tune_arguments(p) -> None:
    p.add_argument("--budget-s", type=float, default=600.0, help="wall-time budget [s]")
    p.add_argument("--max-trials", type=positive_int, default=None, help="trial limit")
    p.add_argument("--episodes", type=positive_int, default=64,
                   help="validation episodes per trial")
    p.add_argument("--patience", type=positive_int, default=200,
                   help="stop after this many trials without a 0.1 %% better guarded best")
    p.add_argument("--out", type=Path, default=None,
                   help="result file (default results/NAME-tuned/NAME_tuned.json; copy it "
                        "and its .trials.csv to baselines/tuned/ to ship it)")
    p.set_defaults(func=cmd_tune)


def add_tune(sub) -> None:
    from experiments.study.tune import TUNABLES

    p = sub.add_parser("tune", help="tune a hand-designed contender's gains (Optuna CMA-ES) "
                       "on validation seeds of train-air")
    p.add_argument("--compensator", required=True, choices=list(TUNABLES),
                   help="fuzzy: the 12 FLC gains; dob: the observer's τ and k for xy, z, ψ")
    _tune_arguments(p)
    alias = sub.add_parser("tune-fuzzy", help="the same as `tune --compensator fuzzy`")
    _tune_arguments(alias)
    alias.set_defaults(compensator="fuzzy")


def cmd_tune(args) -> int:
    from experiments.evaluation.report import make_console
    from experiments.study.tune import TuneConfig, tune

    if not (args.budget_s > 0):
        raise ValueError(f"--budget-s {args.budget_s} is invalid; valid: > 0 s")
    console = make_console()
    cfg = TuneConfig(compensator=args.compensator, budget_s=args.budget_s,
                     max_trials=args.max_trials, episodes=args.episodes, out=args.out,
                     patience=args.patience)
    result = tune(cfg, console)
    console.print(f"{args.compensator}: {result['study']['trials']} trials in "
                  f"{result['study']['wall_s']:.0f} s ({result['study']['stopped']}): "
                  f"{result['default_score_3d_mean']:.4f} m (default gains) → "
                  f"{result['best_score_3d_mean']:.4f} m at trial {result['best_trial']}, "
                  f"success {result['best_success_rate']:.3f}; wrote {cfg.out_path}")
    return 0


def add_sweep(sub) -> None:
    from experiments.study.sweep import VARIANTS

    p = sub.add_parser("sweep", help="train seeds × variants on Ray (skips finished, resumes "
                       "interrupted trials)")
    p.add_argument("--config", type=Path, default=Path("experiments/configs/ppo_shipped.toml"),
                   help="base training config (TOML); each trial overrides seed and variant")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4],
                   help="training seeds")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                   help="full: the 24-entry observation; errors: the fuzzy's 8 inputs")
    p.add_argument("--out", type=Path, default=Path("runs/sweep"), help="sweep folder")
    p.add_argument("--address", default=None,
                   help="Ray cluster address to join (default: start a local one)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="trials at once on a local cluster (default: the cores)")
    p.add_argument("--episodes", type=positive_int, default=256,
                   help="test episodes per scenario when scoring the finished trials")
    p.add_argument("--scenarios", nargs="+", default=None,
                   help="scenarios the trials are scored on (default: train and eval-*)")
    p.add_argument("--aggregate-only", action="store_true",
                   help="score the finished trials of --out; train nothing")
    p.add_argument("--no-aggregate", action="store_true", help="train only")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    from agents.train import TrainConfig, load_toml
    from experiments.evaluation.report import make_console
    from experiments.study.sweep import SweepConfig, sweep
    from experiments.study.sweep_scores import AggregateConfig, aggregate

    console = make_console()
    cfg = SweepConfig(base=TrainConfig.from_dict(load_toml(args.config)), seeds=tuple(args.seeds),
                      variants=tuple(args.variants), out=args.out, address=args.address,
                      workers=args.workers)
    failed = []
    if not args.aggregate_only:
        results = sweep(cfg, console)
        failed = [r for r in results if r["status"] == "failed"]
        console.print(f"{len(results)} trials: {len(results) - len(failed)} finished, "
                      f"{len(failed)} failed; wrote {args.out / 'sweep.json'}")
    if not args.no_aggregate:
        agg = AggregateConfig(sweep=args.out, episodes=args.episodes,
                              **({"scenarios": tuple(args.scenarios)} if args.scenarios else {}))
        aggregate(agg, console)
        console.print((args.out / "sweep.md").read_text())
        console.print(f"wrote {args.out}/aggregate.json, sweep.md, figures/learning_curves.png")
    return 1 if failed else 0


def field_docs(cls) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string literal under each field)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    docs: dict[str, str] = {}
    body = tree.body[0].body
    for node, nxt in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def add_train(sub) -> None:
    from agents.config import TrainConfig  # not agents.train: building the parser loads no SB3

    p = sub.add_parser("train", help="train the PPO residual (checkpoints, TensorBoard, resume)",
                       description="Train a PPO residual in the compensation slot. Options come "
                       "from --config (TOML) and are overridden by flags.")
    p.add_argument("--config", type=Path, help="TOML file with training options")
    p.add_argument("--out", type=Path, default=Path("runs/ppo"), help="output directory")
    p.add_argument("--resume", action="store_true",
                   help="continue from the last checkpoint in --out")
    docs = {k: v.replace("%", "%%") for k, v in field_docs(TrainConfig).items()}  # argparse
    for f in dataclasses.fields(TrainConfig):
        if f.name in ("extra",):
            continue
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                           default=None, help=docs.get(f.name, ""))
        elif f.name == "net_arch":
            p.add_argument(flag, dest=f.name, type=int, nargs="+", default=None,
                           help=docs.get(f.name, ""))
        elif f.name == "base_gains":
            p.add_argument(flag, dest=f.name, type=_gain, nargs="+", default=None,
                           metavar="FIELD=VALUE", help=docs.get(f.name, ""))
        else:
            kind = {"int": int, "float": float, "str": str}[str(f.type)]
            p.add_argument(flag, dest=f.name, type=kind, default=None,
                           help=f"{docs.get(f.name, '')} (default: {f.default})")
    p.set_defaults(func=cmd_train)


def _gain(text: str) -> tuple[str, float]:
    """``FIELD=VALUE`` of ``--base-gains`` (an observer gain)."""
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not FIELD=VALUE with a number, e.g. "
                                         "tau_xy=0.3") from None


def cmd_train(args) -> int:
    from agents.train import TrainConfig, list_checkpoints, load_toml, resumed_config, train

    options = load_toml(args.config) if args.config else {}
    for f in dataclasses.fields(TrainConfig):
        value = getattr(args, f.name, None)
        if value is not None:
            options[f.name] = (tuple(value) if f.name == "net_arch" else
                               dict(value) if f.name == "base_gains" else value)
    if args.resume and list_checkpoints(args.out):
        # A resumed run continues its saved config; the options given here are overrides.
        policy = train(resumed_config(args.out)[0], args.out, resume=True, overrides=options)
    else:
        policy = train(TrainConfig.from_dict(options), args.out, resume=args.resume)
    from agents.checkpoints import SELECTED

    meta = json.loads((policy.parent / SELECTED).with_suffix(".json").read_text())["meta"]
    print(f"trained policy: {policy} (last checkpoint, {meta['trained_steps']:,} steps); "
          f"selected on validation: {policy.parent / SELECTED} ({meta['steps']:,} steps) — "
          "the one to compare and ship")
    return 0
