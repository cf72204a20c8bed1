"""Terminal tables, the markdown report and its plain-language conclusion, from the records."""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Sequence
from pathlib import Path

from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from experiments.compensators import is_learned, is_privileged, label, report_pairs
from experiments.evaluation.harm import harm_verdict
from experiments.evaluation.records import MIN_RELIABLE, T_SKIP
from experiments.evaluation.verdict import MARGIN, WORDS, mirror
from quad_env.episodes.scenarios import BEYOND_SCENARIOS
from quad_env.io import git_commit, package_versions

DAGGER = "†"
"""Marks an interval from fewer than MIN_RELIABLE episodes or pairs."""


def make_console() -> Console:
    """A rich console; wide enough for the tables when output goes to a file or a pipe."""
    probe = Console()
    return probe if probe.is_terminal else Console(width=180)


def num(x: float | None, digits: int = 3, sign: bool = False) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:+.{digits}f}" if sign else f"{x:.{digits}f}"


def interval(ci: Sequence[float | None], digits: int = 3, sign: bool = False,
             unreliable: bool = False) -> str:
    lo, hi = ci
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return "–"
    return f"[{num(lo, digits, sign)}, {num(hi, digits, sign)}]" + (DAGGER if unreliable else "")


def _pct(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{100 * x:.1f} %"


def _pp(x: float | None) -> str:
    """A difference of two rates in percentage points."""
    if x is None or not math.isfinite(x):
        return "–"
    return f"{100 * x:+.1f} pp"


SUMMARY_COLUMNS = ("scenario", "compensator", "n", "success", "success 95% CI",
                   "score mean [m]", "95% CI", "score IQM [m]", "IQM 95% CI",
                   "RMSE 3-D, common completed [m] (n)", "x", "y", "z")


def summary_rows(records: Sequence[dict]) -> list[list[str]]:
    rows = []
    for r in records:
        u = r["unreliable"]
        rows.append([r["scenario"], r["compensator"], str(r["episodes"]),
                     _pct(r["success_rate"]), interval(r["success_ci95"], 3, unreliable=u),
                     num(r["score_3d_mean"], 4), interval(r["score_3d_mean_ci95"], 4,
                                                          unreliable=u),
                     num(r["score_3d_iqm"], 4), interval(r["score_3d_iqm_ci95"], 4,
                                                         unreliable=u),
                     f"{num(r['rmse_3d_common_mean'], 4)} ({r['episodes_common']}"
                     f"{DAGGER if r['common_unreliable'] else ''})",
                     num(r["rmse_x_common_mean"], 4), num(r["rmse_y_common_mean"], 4),
                     num(r["rmse_z_common_mean"], 4)])
    return rows


PAIRED_COLUMNS = ("scenario", "compensator", "vs", "pairs", "Δ success [pp]", "95% CI",
                  "McNemar p (Holm)", "Δ RMSE both completed [m] (n)", "95% CI ",
                  "Δ RMSE IQM [m]", "t-test p (Holm)", "safety", "tracking", "verdict",
                  "Δ score mean [m]", "95% CI  ", "P(better), paired")


def _held(p: float | None, holm: float | None, in_family: bool) -> str:
    """A raw p and, in the claims family, its Holm adjustment; elsewhere marked unadjusted."""
    return f"{_p(p)} ({_p(holm)})" if in_family else f"{_p(p)} (unadj.)"


def paired_rows(paired: Sequence[dict]) -> list[list[str]]:
    rows = []
    for p in paired:
        u, uc = p["unreliable"], p["both_completed_unreliable"]
        lo, hi = p["success_rate_diff_ci95"]
        rows.append([p["scenario"], p["compensator"], p["against"], str(p["pairs"]),
                     _pp(p["success_rate_diff"]),
                     interval([None if lo is None else 100 * lo,
                               None if hi is None else 100 * hi], 1, True, u),
                     _held(p["mcnemar_p"], p["mcnemar_p_holm"], p["holm"]),
                     f"{num(p['tracking_diff_mean'], 4, True)} "
                     f"({p['both_completed']}{DAGGER if uc else ''})",
                     interval(p["tracking_diff_mean_ci95"], 4, True, uc),
                     num(p["tracking_diff_iqm"], 4, True),
                     _held(p["tracking_p"], p["tracking_p_holm"], p["holm"]),
                     p["safety_verdict"], p["tracking_verdict"], f"**{p['verdict']}**",
                     num(p["score_3d_diff_mean"], 4, True),
                     interval(p["score_3d_diff_mean_ci95"], 4, True, u),
                     num(p["probability_of_improvement"], 2)])
    return rows


def _p(p: float) -> str:
    return "–" if p is None or not math.isfinite(p) else (f"{p:.2g}" if p < 0.01 else f"{p:.2f}")


def rich_table(title: str, columns: Sequence[str], rows: Sequence[Sequence[str]]) -> Table:
    """A rich table of plain text (``[m]`` in a header is a unit, not markup)."""
    table = Table(title=escape(title))
    for col in columns:
        table.add_column(escape(col), justify="left" if col in ("scenario", "compensator", "vs",
                                                                "draws", "held out on")
                         else "right")
    for row in rows:
        table.add_row(*map(escape, row))
    return table


def markdown_table(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(c.strip() for c in columns) + " |",
           "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(row) + " |" for row in rows]
    return out


def _difference(pairs: dict, a: str, b: str) -> dict | None:
    """The paired record of ``a − b`` (the stored one, or its mirror: signs and words flipped)."""
    def words(p, flip):
        return {k: (mirror(p[k]) if flip else p[k])
                for k in ("safety_verdict", "tracking_verdict", "verdict")}

    if (a, b) in pairs:
        p = pairs[(a, b)]
        return {"d": p["tracking_diff_mean"], "ci": tuple(p["tracking_diff_mean_ci95"]),
                "success": p["success_rate_diff"], "p_holm": p.get("mcnemar_p_holm"),
                **words(p, False)}
    if (b, a) in pairs:
        p = pairs[(b, a)]
        lo, hi = p["tracking_diff_mean_ci95"]
        return {"d": -p["tracking_diff_mean"],
                "ci": (None if hi is None else -hi, None if lo is None else -lo),
                "success": -p["success_rate_diff"], "p_holm": p.get("mcnemar_p_holm"),
                **words(p, True)}
    return None


def _parts(diff: dict) -> str:
    """``safety W, tracking W'`` for a sentence."""
    return f"safety {diff['safety_verdict']}, tracking {diff['tracking_verdict']}"


def _join(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def headline(records: Sequence[dict], paired: Sequence[dict]) -> list[str]:
    """Three or four sentences that answer the benchmark's question for this run.

    Over the randomised families inside the IBS's authority: who scores lowest where; each
    learned contender against the best hand-designed one of each family (paired 95 %
    intervals); where it succeeds less often than bare IBS (Holm-adjusted McNemar); what
    tuning did. Generated from the numbers, so it says what this run measured.
    """
    families = [s for s in dict.fromkeys(r["scenario"] for r in records)
                if s not in BEYOND_SCENARIOS
                and not any(r.get("deterministic") or r["episodes"] < 2
                            for r in records if r["scenario"] == s)]
    if not families:
        return []
    by = {s: {r["compensator"]: r for r in records if r["scenario"] == s} for s in families}
    pairs = {s: {(p["compensator"], p["against"]): p for p in paired if p["scenario"] == s}
             for s in families}
    counts = {s: next(iter(by[s].values()))["episodes"] for s in families}
    n = min(counts.values())
    more = "".join(f", {k} on {s}" for s, k in counts.items() if k != n)
    wins: dict[str, list[str]] = {}
    for s in families:
        best = min(_candidates(by[s].values()), key=lambda r: r["score_3d_mean"])["compensator"]
        wins.setdefault(best, []).append(s)
    ranked = sorted(wins.items(), key=lambda kv: -len(kv[1]))
    out = [f"On the {len(families)} randomised families inside the IBS's authority ({n} "
           f"episodes each{more}, the same for every contender), the lowest mean failure-aware "
           "score goes to " + _join([f"{label(c)} on {len(f)} ({', '.join(f)})"
                                     for c, f in ranked]) + "."]
    names = list(by[families[0]])
    for learned in [c for c in names if is_learned(c)]:
        verdicts: dict[str, list[str]] = {}
        for s in families:
            hand = [r for c, r in by[s].items() if not is_learned(c) and not is_privileged(c)]
            if not hand:
                continue
            best = min(hand, key=lambda r: r["score_3d_mean"])["compensator"]
            diff = _difference(pairs[s], learned, best)
            if diff is None:
                continue
            lo, hi = diff["ci"]
            verdicts.setdefault(diff["verdict"], []).append(
                f"{s} (vs {label(best)}: {_pp(diff['success'])} success, "
                f"{num(diff['d'], 3, True)} m [{num(lo, 3, True)}, {num(hi, 3, True)}] "
                f"tracking; {_parts(diff)})")
        if verdicts:
            parts = [f"{word} on {_join(v)}" for word in WORDS if (v := verdicts.get(word))]
            out.append(f"{label(learned)} against the best hand-designed contender "
                       "of each family (two-part verdict: safety by exact McNemar, tracking "
                       "by the paired RMSE over the episodes both completed, each "
                       "Holm-adjusted): " + "; ".join(parts) + ".")
        less = []
        for s in families:
            diff = _difference(pairs[s], learned, "zero")
            if diff and diff["p_holm"] is not None and diff["p_holm"] < 0.05 \
                    and diff["success"] < 0:
                less.append(f"{s} ({100 * diff['success']:+.1f} pp)")
        out.append(f"It succeeds significantly less often than bare IBS (Holm-adjusted exact "
                   f"McNemar p < 0.05) on {_join(less) if less else 'no family'}.")
    tuning = []
    for c in names:
        base = c.removesuffix("-tuned")
        if c.endswith("-tuned") and base in names:
            v: dict[str, list[str]] = {}
            for s in families:
                diff = _difference(pairs[s], c, base)
                if diff is not None:
                    v.setdefault(diff["verdict"], []).append(s)
            tuning.append(f"{c} against {base} is " + ", ".join(
                f"{word} on {len(v[word])}" for word in WORDS if word in v))
    if tuning:
        out.append("Tuning on the training distribution: " + "; ".join(tuning) + ".")
    return [" ".join(out)]


def _candidates(records):
    """The records of contenders that may be a family's best: every one but the privileged."""
    out = [r for r in records if not is_privileged(r["compensator"])]
    return out or list(records)


def conclusion(records: Sequence[dict], paired: Sequence[dict]) -> list[str]:
    """Plain-language findings, one bullet per scenario, generated from the numbers."""
    lines = []
    for scen in dict.fromkeys(r["scenario"] for r in records):
        recs = {r["compensator"]: r for r in records if r["scenario"] == scen}
        pairs = {(p["compensator"], p["against"]): p for p in paired if p["scenario"] == scen}
        first = next(iter(recs.values()))
        n = first["episodes"]
        best = min(_candidates(recs.values()), key=lambda r: r["score_3d_mean"])
        succ = ", ".join(f"{label(c)} {_pct(r['success_rate'])}" for c, r in recs.items())
        text = f"**{scen}** ({n} episode{'s' if n > 1 else ''}"
        text += ", deterministic)" if first.get("deterministic") else ")"
        if scen in BEYOND_SCENARIOS:
            lines.append(f"- {text}, beyond the IBS's authority by construction: success "
                         f"{succ}. Reported apart; no compensator is expected to hold it.")
            continue
        winner = label(best["compensator"])
        text += f": lowest failure-aware score {winner}"
        text += f" ({num(best['score_3d_mean'])} m mean)"
        for key in report_pairs():
            p = pairs.get(key)
            if p is None:
                continue
            a, b = label(key[0]), label(key[1])
            d = p["score_3d_diff_mean"]
            if n == 1:
                text += f"; {a} − {b} {num(d, 4, True)} m (one episode, no verdict)"
                continue
            lo, hi = p["tracking_diff_mean_ci95"]
            word = p["verdict"]
            rel = {"better": f"{a} better than {b}", "worse": f"{a} worse than {b}",
                   "trade-off": f"{a} against {b} a trade-off"}.get(
                       word, f"{a} vs {b} not distinguishable")
            text += (f"; {rel} (safety {p['safety_verdict']}, Δ success "
                     f"{_pp(p['success_rate_diff'])}; tracking {p['tracking_verdict']}, "
                     f"Δ RMSE {num(p['tracking_diff_mean'], 3, True)} m "
                     f"[{num(lo, 3, True)}, {num(hi, 3, True)}]"
                     f"{'' if p['holm'] else ', unadjusted'})")
        text += f". Success: {succ}."
        if n < MIN_RELIABLE and n > 1:
            text += f" Fewer than {MIN_RELIABLE} episodes: intervals unreliable."
        lines.append("- " + text)
    return lines


SMOOTH_COLUMNS = ("scenario", "compensator", "mean abs Δa per step", "power above 2 Hz")
HARM_COLUMNS = ("compensator", "x RMSE [m]", "y RMSE [m]", "step excursion xy [m]",
                "mean abs Δa nominal", "> 2 Hz nominal", "mean abs Δa train", "> 2 Hz train",
                "no harm (x, y, step, smooth)")


def smoothness_rows(records: Sequence[dict]) -> list[list[str]]:
    return [[r["scenario"], r["compensator"], num(r.get("mean_abs_action_change"), 4),
             _pct(r.get("high_frequency_share"))]
            for r in records if "mean_abs_action_change" in r]


def harm_rows(harm: Sequence[dict]) -> list[list[str]]:
    """Do-no-harm table rows; the verdict is against zero (bare IBS) and fuzzy's smoothness."""
    by = {h["compensator"]: h for h in harm}
    rows = []
    for h in harm:
        verdict = "–"
        if h["compensator"] not in ("zero", "fuzzy") and {"zero", "fuzzy"} <= set(by):
            v = harm_verdict(h, by["zero"], by["fuzzy"])
            verdict = ", ".join("yes" if ok else "no" for ok in v.values())
        rows.append([h["compensator"], num(h["rmse_x"], 4), num(h["rmse_y"], 4),
                     num(h["step_excursion_xy"], 3), num(h["nominal_mean_abs_action_change"], 4),
                     _pct(h["nominal_high_frequency_share"]),
                     num(h.get("train_mean_abs_action_change"), 4),
                     _pct(h.get("train_high_frequency_share")), verdict])
    return rows


def _episodes_line(records: Sequence[dict], seeds, protocol: str) -> str:
    """Which seeds each family flew: the base count, and the families the protocol scales."""
    counts = {r["scenario"]: r["episodes"] for r in records
              if not r.get("deterministic") and r["scenario"] not in BEYOND_SCENARIOS}
    more = {s: n for s, n in counts.items() if n != len(seeds)}
    text = (f"protocol `{protocol}`: test seeds {seeds[0]}–{seeds[-1]} ({len(seeds)} episodes "
            "per randomised scenario")
    if more:
        text += "; " + ", ".join(f"{s} {n}, seeds {seeds[0]}–{seeds[0] + n - 1}"
                                 for s, n in more.items())
    return text


def report_markdown(records, paired, figures, out: Path, policy: str, seeds,
                    elapsed: float, harm: Sequence[dict] = (), protocol: str = "flat") -> str:
    """The ``report.md`` of ``quadfibs compare``: conclusion, tables, captioned figures."""
    main = [r for r in records if r["scenario"] not in BEYOND_SCENARIOS]
    beyond = [r for r in records if r["scenario"] in BEYOND_SCENARIOS]
    try:
        policy = str(Path(policy).resolve().relative_to(Path.cwd()))
    except ValueError:
        pass
    lines = ["# quadfibs compare", "",
             f"Policy `{policy}`; {_episodes_line(records, seeds, protocol)}, the same "
             "episodes for every compensator; deterministic "
             f"scenarios run once); scores after the first {T_SKIP:g} s; {elapsed:.0f} s on "
             "this machine.", "",
             f"Versions: {package_versions()}; commit {git_commit()}.", "",
             "## What it found", "", *headline(records, paired), "",
             "Per family:", "", *conclusion(records, paired), "",
             "**Score**: the failure-aware 3-D RMSE — RMSE of the position error over the whole "
             "horizon, with every sample after a failure (crash, tilt, divergence) counted at "
             "the scenario's termination limit; lower is better, every episode counts. "
             f"Intervals are 95 % bootstrap (Wilson for success rates); {DAGGER} marks "
             f"intervals from fewer than {MIN_RELIABLE} episodes or pairs (unreliable).", "",
             "## Per compensator", "",
             *markdown_table(SUMMARY_COLUMNS, summary_rows(main)), "",
             "The RMSE columns are over the episodes every compensator completed on that "
             "scenario (n in brackets): the same episodes for every compensator.", ""]
    if beyond:
        lines += ["## Beyond the IBS's authority (reported apart)", "",
                  "Episodes drawn so that the steady wind needs more tilt or thrust than the "
                  "IBS can command: a test of graceful failure, not of tracking.", "",
                  *markdown_table(SUMMARY_COLUMNS, summary_rows(beyond)), ""]
    if harm:
        lines += ["## Do no harm", "",
                  "On paper-nominal (calm air) the bare IBS already tracks x and y: a "
                  "compensator should not make that worse, nor couple the 10 m altitude step "
                  "into x and y (largest ‖(e_x, e_y)‖ in the 5 s after it), nor chatter. "
                  "Smoothness: mean |Δa| per control step (actions in [-1, 1]) and the share "
                  "of action power above 2 Hz (means over episodes). Verdict: x, y RMSE and "
                  "step excursion ≤ bare IBS's; every smoothness figure ≤ fuzzy's.", "",
                  *markdown_table(HARM_COLUMNS, harm_rows(harm)), ""]
    smooth = smoothness_rows(main)
    if smooth:
        lines += ["### Action smoothness per scenario", "",
                  *markdown_table(SMOOTH_COLUMNS, smooth), ""]
    lines += ["## Paired differences (compensator − reference, same episodes)", "",
              *markdown_table(PAIRED_COLUMNS, paired_rows(paired)), "",
              "The two-part verdict (docs/evaluation.md). Safety: Δ success over the "
              "discordant episodes with Newcombe's paired 95 % interval and the exact McNemar "
              "test. Tracking: Δ RMSE over the episodes both completed (n), paired bootstrap "
              "95 % interval, the IQM of the differences beside it, paired t-test p. Each "
              "part's p is Holm-adjusted (in brackets) over the claims family — every learned "
              "contender against every hand-designed one on the randomised families — and "
              "marked unadj. elsewhere. A part is better or worse at p < 0.05; the pair is "
              "better where one part is better and the other not worse (safety also "
              f"non-inferior: Δ success's lower limit ≥ −{100 * MARGIN:g} points), a "
              "trade-off where one is better and the other worse. Δ score mean: the "
              "failure-aware mean difference, a summary (its interval allows for unseen "
              "failures only where the pair shows one). P(better), paired: the share of the "
              "same episodes on which it scores better (ties ½).", "",
              "## Figures", ""]
    for path, caption in figures:
        rel = Path(path).relative_to(out)
        lines += [f"![{rel.stem}]({rel.as_posix()})", "", f"*{caption}*", ""]
    return "\n".join(lines) + "\n"


def print_evaluate(result, console: Console) -> None:
    """Terminal summary of :func:`experiments.evaluation.runner.evaluate`."""
    console.print(rich_table(f"quadfibs evaluate ({result.elapsed:.1f} s)", SUMMARY_COLUMNS,
                             summary_rows([result.record])))


HEADLINE_LINES = 12
"""Most terminal lines the headline's sentences take in compare's summary (report.md has all)."""


def overview_rows(records: Sequence[dict]) -> tuple[list[str], list[list[str]]]:
    """Compare's summary table: (columns, rows), one column per contender.

    Per family a row of mean failure-aware scores, ``*`` marking the lowest (ties all), and a
    row of success rates with the episode count.
    """
    names = list(dict.fromkeys(r["compensator"] for r in records))
    rows = []
    for scen in dict.fromkeys(r["scenario"] for r in records):
        recs = {r["compensator"]: r for r in records if r["scenario"] == scen}
        scores = [r["score_3d_mean"] for r in _candidates(recs.values())]
        best = min((x for x in scores if x is not None and math.isfinite(x)), default=None)
        n = next(iter(recs.values()))["episodes"]
        rows.append([scen, *(num(recs[c]["score_3d_mean"], 4)
                             + ("*" if recs[c]["score_3d_mean"] == best else " ")
                             if c in recs else "–" for c in names)])
        rows.append([f"  success, n = {n}",
                     *(_pct(recs[c]["success_rate"]) + " " if c in recs else "–"
                       for c in names)])
    return ["family", *names], rows


def headline_lines(records: Sequence[dict], paired: Sequence[dict], width: int,
                   budget: int = HEADLINE_LINES) -> list[str]:
    """The headline's sentences that fit in ``budget`` lines of ``width`` columns, in order.

    When some are left out, the last line says where they are (report.md).
    """
    text = " ".join(headline(records, paired))
    sentences = [x for x in re.split(r"(?<=\.) (?=[A-Z])", text) if x]
    out: list[str] = []
    used = 0
    for i, sentence in enumerate(sentences):
        lines = len(textwrap.wrap(sentence, max(width, 20)))
        if used + lines > budget - (i < len(sentences) - 1):
            out.append("(the rest of the findings: report.md, What it found)")
            break
        out.append(sentence)
        used += lines
    return out


def print_compare_summary(result, console: Console) -> None:
    """Compare at a glance, in a few lines (the full tables: :func:`print_compare`).

    Each family's mean failure-aware score and success rate per contender (the lowest
    marked), the headline's sentences that fit, and whether the intervals are reliable.
    """
    columns, rows = overview_rows(result.records)
    table = Table(title=escape(f"quadfibs compare ({result.elapsed:.0f} s): mean "
                               "failure-aware score [m] and success rate"),
                  caption="* the family's lowest score (lower is better)", box=box.SIMPLE_HEAD,
                  show_edge=False, pad_edge=False, collapse_padding=True, title_justify="left",
                  caption_justify="left")
    for col in columns:
        table.add_column(escape(col), justify="left" if col == "family" else "right")
    for row in rows:
        table.add_row(*map(escape, row))
    console.print(table)
    beyond = [s for s in dict.fromkeys(r["scenario"] for r in result.records)
              if s in BEYOND_SCENARIOS]
    if beyond:
        console.print(f"{', '.join(beyond)}: beyond the IBS's authority by construction "
                      "(reported apart; every contender is expected to fail).", markup=False)
    for line in headline_lines(result.records, result.paired, console.width):
        console.print(line, markup=False, highlight=False)
    if any(not r.get("deterministic") and 1 < r["episodes"] < MIN_RELIABLE
           for r in result.records):
        console.print(f"Fewer than {MIN_RELIABLE} episodes per family: the intervals are "
                      "unreliable.")


def print_compare(result, console: Console) -> None:
    """The full tables of :func:`experiments.evaluation.runner.compare` (``--tables``)."""
    console.print(rich_table(f"quadfibs compare ({result.elapsed:.0f} s)", SUMMARY_COLUMNS,
                             summary_rows(result.records)))
    console.print(rich_table("paired differences, two-part verdict (negative Δ = "
                             "better)", PAIRED_COLUMNS, paired_rows(result.paired)))
    if result.harm:
        console.print(rich_table("do no harm (paper-nominal; smoothness also on train)",
                                 HARM_COLUMNS, harm_rows(result.harm)))


def print_learning_curve(result, console: Console) -> None:
    """Terminal summary of :func:`experiments.evaluation.runner.learning_curve`."""
    scen = result.records[0]["scenario"] if result.records else ""
    table = Table(title=f"checkpoints on {scen}")
    for col in ("run", "steps", "score mean [m]", "success"):
        table.add_column(col)
    for r in result.records:
        table.add_row(r["run"], f"{r['steps']:,}", f"{r['score_3d_mean']:.4f}",
                      f"{100 * r['success_rate']:.1f} %")
    console.print(table)
    refs = result.references
    console.print(f"zero: {refs['zero']['score_3d_mean']:.4f} m, fuzzy: "
                  f"{refs['fuzzy']['score_3d_mean']:.4f} m")
