"""The ``quadfibs`` command: ``paper | evaluate | compare | train | bench | sweep | tune``.

Each subcommand is a function callable in-process via :func:`main` (tests drive it that way).
Bad arguments print one clear line to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

EXIT_USAGE = 2


class UsageError(ValueError):
    """A bad command-line argument."""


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


def _add_train(sub) -> None:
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
        else:
            kind = {"int": int, "float": float, "str": str}[str(f.type)]
            p.add_argument(flag, dest=f.name, type=kind, default=None,
                           help=f"{docs.get(f.name, '')} (default: {f.default})")
    p.set_defaults(func=cmd_train)


def cmd_train(args) -> int:
    from agents.train import TrainConfig, list_checkpoints, load_toml, resumed_config, train

    options = load_toml(args.config) if args.config else {}
    for f in dataclasses.fields(TrainConfig):
        value = getattr(args, f.name, None)
        if value is not None:
            options[f.name] = tuple(value) if f.name == "net_arch" else value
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


class Parser(argparse.ArgumentParser):
    """argparse that prints the error first, in one line, then where the usage is.

    Not 3–8 lines of usage before the line that matters. Subcommand parsers inherit it.
    """

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n"
                              f"(usage: {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="quadfibs",
        description="QuadFIBS: IBS quadrotor control with zero, fuzzy and PPO compensators.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    from experiments import commands

    commands.add_paper(sub)
    commands.add_scenarios(sub)
    commands.add_evaluate(sub)
    commands.add_compare(sub)
    _add_train(sub)
    commands.add_bench(sub)
    commands.add_sweep(sub)
    commands.add_tune(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``quadfibs`` with ``argv``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UsageError, ValueError, FileNotFoundError) as exc:
        print(f"quadfibs {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        what = ("the last checkpoint is kept; continue with --resume" if args.command == "train"
                else "finished trials are kept; run it again to continue"
                if args.command == "sweep"
                else "no result set written; a previous one is unchanged")
        print(f"quadfibs {args.command}: interrupted ({what})", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
