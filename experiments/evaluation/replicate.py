"""Which findings of a comparison replicate (``python -m experiments.evaluation.replicate``).

Usage: ``python -m experiments.evaluation.replicate TEST REPLICATION``.

Two ``quadfibs compare`` result sets of the same contenders and scenarios on disjoint seed
streams of the same size — the test stream (``results/compare``, seeds 1,000,000 on) and a
replication stream (``quadfibs compare --protocol full --seed 7800000 --out
results/compare-replication``).
Each part of the two-part verdict (safety, tracking) and the pair's word are compared across
the streams: a **finding** where both streams give the same ``better``, ``worse`` or
``trade-off``; ``contradicts`` where they give opposite ones; else **not distinguishable**
(open on at least one stream). The failure-aware mean difference, a summary, is compared the
same way on its interval's side of 0. Each contender's mean score is also checked against the
test stream's interval. Writes ``replication.json`` and ``replication.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from experiments.evaluation.report import markdown_table
from experiments.evaluation.verdict import mirror
from quad_env.io import atomic_write_json, atomic_write_text


def _load(folder: Path, name: str) -> list[dict]:
    path = Path(folder) / name
    if not path.exists():
        raise ValueError(f"{str(path)!r} not found: give two `quadfibs compare` result folders")
    return json.loads(path.read_text())


PARTS = ("safety", "tracking", "verdict", "summary")
"""What is compared across the streams: each part's word, the pair's, the summary's side."""


def _side(ci: list[float | None]) -> str:
    lo, hi = ci
    if lo is None or hi is None:
        return "not distinguishable"
    return "better" if hi < 0 else "worse" if lo > 0 else "not distinguishable"


def _words(p: dict) -> dict[str, str]:
    return {"safety": p["safety_verdict"], "tracking": p["tracking_verdict"],
            "verdict": p["verdict"], "summary": _side(p["score_3d_diff_mean_ci95"])}


def verdict(test: str, replication: str) -> str:
    """``finding``, ``contradicts`` or ``not distinguishable`` for one part's two words."""
    if test == replication and test != "not distinguishable":
        return "finding"
    if test in ("better", "worse") and replication == mirror(test):
        return "contradicts"
    return "not distinguishable"


def replicate(test: Path, replication: Path) -> dict[str, Any]:
    """Compare two result sets; raises ValueError if they do not hold the same comparisons."""
    summaries = {}
    for which, folder in (("test", test), ("replication", replication)):
        summaries[which] = {(r["scenario"], r["compensator"]): r
                            for r in _load(folder, "summary.json")}
    if set(summaries["test"]) != set(summaries["replication"]):
        raise ValueError("the two result sets hold different contenders or scenarios")
    scores = []
    for key, t in summaries["test"].items():
        r = summaries["replication"][key]
        if t.get("episodes", 0) < 2:   # a deterministic scenario: the same episode twice
            continue
        lo, hi = t["score_3d_mean_ci95"]
        scores.append({"scenario": key[0], "compensator": key[1],
                       "test_mean": t["score_3d_mean"], "test_ci95": [lo, hi],
                       "replication_mean": r["score_3d_mean"],
                       "replication_ci95": r["score_3d_mean_ci95"],
                       "inside": bool(lo <= r["score_3d_mean"] <= hi)})
    pairs = {}
    for which, folder in (("test", test), ("replication", replication)):
        pairs[which] = {(p["scenario"], p["compensator"], p["against"]): p
                        for p in _load(folder, "paired.json")}
    differences = []
    for key, t in pairs["test"].items():
        r = pairs["replication"].get(key)
        if r is None or t["pairs"] < 2:
            continue
        wt, wr = _words(t), _words(r)
        differences.append({
            "scenario": key[0], "compensator": key[1], "against": key[2], "holm": t["holm"],
            **{part: {"test": wt[part], "replication": wr[part],
                      "replicates": verdict(wt[part], wr[part])} for part in PARTS},
            "success_diff": [t["success_rate_diff"], r["success_rate_diff"]],
            "success_diff_ci95": [t["success_rate_diff_ci95"], r["success_rate_diff_ci95"]],
            "tracking_diff": [t["tracking_diff_mean"], r["tracking_diff_mean"]],
            "tracking_diff_ci95": [t["tracking_diff_mean_ci95"], r["tracking_diff_mean_ci95"]],
            "score_diff": [t["score_3d_diff_mean"], r["score_3d_diff_mean"]],
            "score_diff_ci95": [t["score_3d_diff_mean_ci95"], r["score_3d_diff_mean_ci95"]]})
    counts = {part: {v: sum(d[part]["replicates"] == v for d in differences)
                     for v in ("finding", "not distinguishable", "contradicts")}
              for part in PARTS}
    return {"test": str(test), "replication": str(replication), "scores": scores,
            "differences": differences,
            "scores_inside": sum(s["inside"] for s in scores), "scores_total": len(scores),
            "verdicts": counts}


def _ci(v: float | None, ci: list, scale: float = 1.0, digits: int = 3) -> str:
    def f(x):
        return "–" if x is None else f"{scale * x:+.{digits}f}"

    return f"{f(v)} [{f(ci[0])}, {f(ci[1])}]"


def _word(d: dict, part: str) -> str:
    p = d[part]
    text = p["test"] if p["test"] == p["replication"] else f"{p['test']} / {p['replication']}"
    return f"**{text}**" if p["replicates"] == "finding" else text


def counts_line(result: dict[str, Any]) -> str:
    """One line of the replication counts per part."""
    def one(part, name):
        c = result["verdicts"][part]
        return (f"{name}: {c['finding']} findings, {c['not distinguishable']} not "
                f"distinguishable, {c['contradicts']} contradicting")

    return "; ".join(one(p, n) for p, n in (("safety", "safety"), ("tracking", "tracking"),
                                             ("verdict", "the pair's verdict"),
                                             ("summary", "the failure-aware mean")))


def markdown(result: dict[str, Any]) -> str:
    """The replication report: every pair's verdict per part on both streams, then the scores."""
    lines = [
        "# Replication", "",
        f"Test stream `{result['test']}` against replication stream `{result['replication']}`"
        " (disjoint seeds, same size, same command). Per pair and part (safety, tracking, the"
        " pair's verdict; docs/evaluation.md) a *finding* is the same better, worse or "
        "trade-off on both streams (bold), *contradicting* opposite ones; the failure-aware "
        "mean, a summary, by its interval's side of 0. Pairs outside the claims family "
        "(learned against hand-designed on the randomised families) are judged unadjusted.",
        "", f"Of {len(result['differences'])} pairs: {counts_line(result)}; "
        f"{result['scores_inside']} of {result['scores_total']} mean scores of the replication"
        " lie inside the test stream's 95 % interval.", "",
        "## Paired differences (A − B; test / replication)", ""]
    rows = [[d["scenario"], f"{d['compensator']} − {d['against']}",
             "yes" if d["holm"] else "no",
             " / ".join(_ci(v, ci, 100, 1) for v, ci in zip(d["success_diff"],
                                                            d["success_diff_ci95"], strict=True)),
             _word(d, "safety"),
             " / ".join(_ci(v, ci, 1000, 1) for v, ci in zip(d["tracking_diff"],
                                                             d["tracking_diff_ci95"],
                                                             strict=True)),
             _word(d, "tracking"), _word(d, "verdict"), _word(d, "summary")]
            for d in result["differences"]]
    lines += markdown_table(["scenario", "pair", "Holm", "Δ success [pp]", "safety",
                             "Δ RMSE both completed [mm]", "tracking", "verdict",
                             "failure-aware mean"], rows)
    lines += ["", "## Mean scores [m]", ""]
    rows = [[s["scenario"], s["compensator"],
             f"{s['test_mean']:.3f} [{s['test_ci95'][0]:.3f}, {s['test_ci95'][1]:.3f}]",
             f"{s['replication_mean']:.3f}", "yes" if s["inside"] else "**no**"]
            for s in result["scores"]]
    lines += markdown_table(["scenario", "compensator", "test (95 %)", "replication",
                             "inside"], rows)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("test", type=Path, help="result folder of the test stream")
    parser.add_argument("replication", type=Path, help="result folder of the replication")
    parser.add_argument("--out", type=Path, default=Path("results/replication"),
                        help="where replication.json and replication.md go")
    args = parser.parse_args(argv)
    try:
        result = replicate(args.test, args.replication)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    atomic_write_json(args.out / "replication.json", result)
    atomic_write_text(args.out / "replication.md", markdown(result))
    print(f"{counts_line(result)}; {result['scores_inside']}/{result['scores_total']}"
          f" scores inside the test intervals → {args.out / 'replication.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
