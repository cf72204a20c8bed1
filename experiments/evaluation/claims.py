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
  :data:`LEARNED_PAIRS`, in the two-part verdict (:mod:`experiments.evaluation.verdict`):
  the success difference [points] and the tracking difference over the episodes both
  completed [mm] on both streams, each part's word and the pair's, bold where both streams
  agree.

Prose claims carry their verdict as a tag the check reads: ``<!-- verdict: FAMILY A B
PART=WORD -->`` (PART one of ``safety``, ``tracking``, ``verdict``) states that the pair's
PART is WORD on both streams; :func:`wrong_claims` names every tag the committed files do not
bear out, so a sentence's words cannot outlive its numbers.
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
        raise ValueError(f"{path} not found: run `quadfibs compare --protocol full --out "
                         f"{folder}` first")
    return json.loads(path.read_text())


def _m(x: float | None) -> str:
    return "–" if x is None else f"{x:.3f}"


def scores_table(summary: Sequence[dict[str, Any]], families: Sequence[str] = FAMILIES) -> str:
    """Markdown: families × contenders, ``score (success %)``, the lowest score in bold.

    A privileged contender (the oracle) is marked † and is never the bold one.
    """
    from experiments.compensators import is_privileged

    names = list(dict.fromkeys(r["compensator"] for r in summary))
    by = {(r["scenario"], r["compensator"]): r for r in summary}
    lines = ["| family | " + " | ".join(f"`{n}`" + (" †" if is_privileged(n) else "")
                                        for n in names) + " |",
             "|---" * (len(names) + 1) + "|"]
    for fam in families:
        rows = [by.get((fam, n)) for n in names]
        if not any(rows):
            continue
        best = min((r["score_3d_mean"] for r, n in zip(rows, names, strict=True)
                    if r and not is_privileged(n)), default=None)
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


def _word(rec: dict[str, Any] | None, part: str) -> str | None:
    return None if rec is None else rec[part]


def both_streams(test: dict[str, Any] | None, repl: dict[str, Any] | None, part: str) -> str:
    """A part's word over both streams: bold where they agree on a finding, else each's."""
    wt, wr = _word(test, part), _word(repl, part)
    if wt is None or wr is None:
        return "–"
    if wt == wr:
        return wt if wt == "not distinguishable" else f"**{wt}**"
    return f"{wt} / {wr}"


def _points(rec: dict[str, Any] | None) -> str:
    if rec is None:
        return "–"
    lo, hi = rec["success_rate_diff_ci95"]
    return (f"{100 * rec['success_rate_diff']:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]"
            if lo is not None else f"{100 * rec['success_rate_diff']:+.1f}")


def _mm(rec: dict[str, Any] | None) -> str:
    if rec is None or rec["tracking_diff_mean"] is None:
        return "–"
    lo, hi = rec["tracking_diff_mean_ci95"]
    d = 1000 * rec["tracking_diff_mean"]
    return f"{d:+.1f} [{1000 * lo:+.1f}, {1000 * hi:+.1f}]" if lo is not None else f"{d:+.1f}"


def _index(recs: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], dict[str, Any]]:
    return {(r["scenario"], r["compensator"], r["against"]): r for r in recs}


def learned_table(test: Sequence[dict[str, Any]], repl: Sequence[dict[str, Any]],
                  pairs: Sequence[tuple[str, str]] = LEARNED_PAIRS,
                  families: Sequence[str] = FAMILIES) -> str:
    """Markdown: per family and pair, both parts of A − B on both streams and the words."""
    t, r = _index(test), _index(repl)
    lines = ["| family | A − B | Δ success [pp], test / replication | safety | "
             "Δ RMSE both completed [mm], test / replication | tracking | verdict |",
             "|---|---|---|---|---|---|---|"]
    for fam in families:
        for a, b in pairs:
            key = (fam, a, b)
            if key not in t and key not in r:
                continue
            tt, rr = t.get(key), r.get(key)
            lines.append(f"| `{fam}` | `{a}` − `{b}` | {_points(tt)} / {_points(rr)} | "
                         f"{both_streams(tt, rr, 'safety_verdict')} | {_mm(tt)} / {_mm(rr)} "
                         f"| {both_streams(tt, rr, 'tracking_verdict')} | "
                         f"{both_streams(tt, rr, 'verdict')} |")
    return "\n".join(lines) + "\n"


CLAIM = re.compile(r"<!-- verdict: (?P<family>[\w-]+) (?P<a>[\w-]+) (?P<b>[\w-]+) "
                   r"(?P<part>safety|tracking|verdict)=(?P<word>[\w -]+?) -->")
"""A prose claim's tag: the pair's part has this word on both streams."""
_PART_KEY = {"safety": "safety_verdict", "tracking": "tracking_verdict", "verdict": "verdict"}


def wrong_claims(text: str, test: Path = TEST, repl: Path = REPLICATION) -> list[str]:
    """Every verdict tag in ``text`` that either stream's ``paired.json`` does not bear out."""
    streams = [_index(_load(test, "paired.json")), _index(_load(repl, "paired.json"))]
    from experiments.evaluation.verdict import mirror

    bad = []
    for m in CLAIM.finditer(text):
        key, flip = (m["family"], m["a"], m["b"]), False
        if key not in streams[0]:
            key, flip = (m["family"], m["b"], m["a"]), True
        words = []
        for stream in streams:
            rec = stream.get(key)
            w = None if rec is None else rec[_PART_KEY[m["part"]]]
            words.append(mirror(w) if flip else w)
        if words != [m["word"], m["word"]]:
            bad.append(f"{m[0]} (test: {words[0]}, replication: {words[1]})")
    return bad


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
    wrong = wrong_claims(text, args.test, args.replication)
    if wrong:
        print(f"{args.readme}: claims the files do not bear out: " + "; ".join(wrong),
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
