"""The ``quadfibs`` command: paper, scenarios, evaluate, compare, train, bench, sweep, tune.

The subcommands' arguments are in :mod:`experiments.cli.commands`. Each subcommand is a function
callable in-process via :func:`main` (tests drive it that way).
Bad arguments print one clear line to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

EXIT_USAGE = 2
EXIT_FAILURE = 1


class UsageError(ValueError):
    """A bad command-line argument."""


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
    from experiments.cli import commands

    commands.add_paper(sub)
    commands.add_scenarios(sub)
    commands.add_evaluate(sub)
    commands.add_compare(sub)
    commands.add_render(sub)
    commands.add_train(sub)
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
        message = " ".join(str(exc).split())  # one line, whatever raised it
        print(f"quadfibs {args.command}: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # a full disk, a folder that vanished, no permission …
        where = f" writing {exc.filename}" if exc.filename else ""
        reason = exc.strerror or " ".join(str(exc).split())
        print(f"quadfibs {args.command}: error: {reason}{where} (every file is written whole "
              "or not at all: nothing half-written is left)", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        what = ("the last checkpoint is kept; continue with --resume" if args.command == "train"
                else "finished trials are kept; run it again to continue"
                if args.command == "sweep"
                else "no result set written; a previous one is unchanged")
        print(f"quadfibs {args.command}: interrupted ({what})", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
