"""The README's result tables, made from committed result files and nothing else.

``python -m experiments.evaluation.claims --check README.md`` regenerates every table the
README marks (``<!-- claims:NAME -->`` … ``<!-- /claims -->``) from ``results/compare/``
(the test stream) and ``results/compare-replication/`` (the replication stream) and fails,
naming the table, where the README differs; ``--write README.md`` puts them in. The test
``tests/test_readme_claims.py`` runs the check: a README number that no committed file
holds cannot land.

Tables:

* ``scores`` — per family, each contender's mean failure-aware score [m] and success rate
  on the test stream (the lowest score in bold).
* ``learned`` — per family, the learned-against-hand-designed pairs of
  :data:`LEARNED_PAIRS`: the paired mean difference [m] with its 95 % interval
  (:func:`experiments.evaluation.stats.paired_score_difference`) on both streams, and
  whether it is a finding on both (the whole interval on one side of 0 on each).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

TEST = Path("results/compare")
REPLICATION = Path("results/compare-replication")
FAMILIES = ("train", "train-air", "eval-storm", "eval-heavy", "eval-mismatch", "air-breeze",
            "air-turbulent", "sense-onboard", "sense-latency")
"""The randomised families of the head-to-head (beyond-authority is reported apart)."""
LEARNED_PAIRS = (("student", "dob-imu"), ("ppo-asym", "dob-imu"), ("basis", "dob-imu"))
"""(learned, hand-designed) pairs the ``learned`` table states: the three learned contenders
of this release against the best hand-designed one, the observer on the accelerometer, which
the student and the asymmetric actor are residuals on (a pair is looked up in the order
compare made it: the later contender first)."""
BLOCK = re.compile(r"<!-- claims:(?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- /claims -->", re.S)


def _load(folder: Path, name: str) -> list[dict[str, Any]]:
    path = Path(folder) / name
    if not path.exists():
        raise ValueError(f"{path} not found: run `quadfibs compare --out {folder}` first")
    return json.loads(path.read_text())


def _m(x: float | None) -> str:
    return "–" if x is None else f"{x:.3f}"


def scores_table(summary: Sequence[dict[str, Any]], families: Sequence[str] = FAMILIES) -> str:
    """Markdown: families × contenders, ``score (success %)``, the lowest score in bold."""
    names = list(dict.fromkeys(r["compensator"] for r in summary))
    by = {(r["scenario"], r["compensator"]): r for r in summary}
    lines = ["| family | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---" * (len(names) + 1) + "|"]
    for fam in families:
        rows = [by.get((fam, n)) for n in names]
        if not any(rows):
            continue
        best = min(r["score_3d_mean"] for r in rows if r)
        cells = []
        for r in rows:
            if r is None:
                cells.append("–")
                continue
            score = _m(r["score_3d_mean"])
            score = f"**{score}**" if r["score_3d_mean"] == best else score
            cells.append(f"{score} ({100 * r['success_rate']:.1f} %)")
        lines.append(f"| `{fam}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _interval(rec: dict[str, Any] | None) -> str:
    if rec is None:
        return "–"
    lo, hi = rec["score_3d_diff_mean_ci95"]
    return f"{rec['score_3d_diff_mean']:+.3f} [{_m(lo)}, {_m(hi)}]"


def verdict(test: dict[str, Any] | None, repl: dict[str, Any] | None) -> str:
    """The verdict of a pair over both streams.

    ``better`` / ``worse`` on both when the interval is on one side of 0 on each stream, ``not
    distinguishable`` when it holds 0 on both, else each stream's side.
    """
    sides = []
    for rec in (test, repl):
        if rec is None or None in rec["score_3d_diff_mean_ci95"]:
            return "–"
        lo, hi = rec["score_3d_diff_mean_ci95"]
        sides.append("better" if hi < 0 else "worse" if lo > 0 else "open")
    if sides[0] == sides[1] != "open":
        return f"**{sides[0]}** on both"
    if sides[0] == sides[1]:
        return "not distinguishable"
    return " / ".join(sides)


def learned_table(test: Sequence[dict[str, Any]], repl: Sequence[dict[str, Any]],
                  pairs: Sequence[tuple[str, str]] = LEARNED_PAIRS,
                  families: Sequence[str] = FAMILIES) -> str:
    """Markdown: per family and pair, A − B [m] with its interval on both streams."""
    def index(recs):
        return {(r["scenario"], r["compensator"], r["against"]): r for r in recs}

    t, r = index(test), index(repl)
    lines = ["| family | A − B | test stream [m] | replication stream [m] | verdict |",
             "|---|---|---|---|---|"]
    for fam in families:
        for a, b in pairs:
            key = (fam, a, b)
            if key not in t and key not in r:
                continue
            lines.append(f"| `{fam}` | `{a}` − `{b}` | {_interval(t.get(key))} | "
                         f"{_interval(r.get(key))} | {verdict(t.get(key), r.get(key))} |")
    return "\n".join(lines) + "\n"


TABLES: dict[str, Callable[[Path, Path], str]] = {
    "scores": lambda test, repl: scores_table(_load(test, "summary.json")),
    "learned": lambda test, repl: learned_table(_load(test, "paired.json"),
                                                _load(repl, "paired.json")),
}
"""Every README table by its marker name: (test folder, replication folder) → markdown."""


def render(text: str, test: Path = TEST, repl: Path = REPLICATION) -> str:
    """``text`` with every marked table regenerated from the result files."""
    def one(m: re.Match) -> str:
        name = m["name"]
        if name not in TABLES:
            raise ValueError(f"unknown claims table {name!r}; valid: {', '.join(TABLES)}")
        return f"<!-- claims:{name} -->\n{TABLES[name](test, repl)}<!-- /claims -->"

    return BLOCK.sub(one, text)


def differences(text: str, test: Path = TEST, repl: Path = REPLICATION) -> list[str]:
    """The names of the marked tables whose text differs from what the files give."""
    fresh = {m["name"]: m["body"] for m in BLOCK.finditer(render(text, test, repl))}
    return [m["name"] for m in BLOCK.finditer(text) if m["body"] != fresh[m["name"]]]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.evaluation.claims",
                                description=__doc__.splitlines()[0])
    p.add_argument("readme", type=Path)
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="fail where a table differs")
    mode.add_argument("--write", action="store_true", help="regenerate the tables in place")
    p.add_argument("--test", type=Path, default=TEST)
    p.add_argument("--replication", type=Path, default=REPLICATION)
    args = p.parse_args(argv)
    text = args.readme.read_text()
    if args.write:
        from quad_env.io import atomic_write_text

        atomic_write_text(args.readme, render(text, args.test, args.replication))
        return 0
    bad = differences(text, args.test, args.replication)
    if bad:
        print(f"{args.readme}: tables {', '.join(bad)} differ from {args.test} and "
              f"{args.replication}; regenerate with --write", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
