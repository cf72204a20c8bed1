"""Statistics records of evaluated rollouts: one per compensator and scenario, one per pair.

Scoring (docs/evaluation.md):

* **Headline**: the failure-aware 3-D RMSE (:func:`quad_env.runs.metrics.failure_aware_rmse`)
  over *all* episodes, the same ones for every compensator; mean and IQM with 95 % bootstrap
  intervals (paired intervals for differences).
* **Success** (the episode ran to its end): rate with a Wilson 95 % interval.
* **The two-part verdict of each pair** (:mod:`experiments.evaluation.verdict`): safety, the
  paired success difference (exact McNemar, Newcombe's interval), and tracking, the paired
  RMSE difference over the episodes both completed (bootstrap interval, t-test p), each
  Holm-adjusted over the claims family, and the pair's word.
* **Paired probability of improvement**: the share of the same episodes on which A scores
  better than B, with a bootstrap interval over episodes.
* **Secondary**: tracking metrics over the episodes *every* compared compensator completed
  (``*_common_*``) — never means over different completed sets.

Intervals from fewer than :data:`MIN_RELIABLE` episodes or pairs are flagged ``unreliable``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from experiments.evaluation import stats, verdict
from quad_env.runs.metrics import PAPER_T_SKIP
from quad_env.runs.rollout import Rollout

T_SKIP = PAPER_T_SKIP
MIN_RELIABLE = 10
"""Intervals from fewer episodes (or pairs) than this are flagged as unreliable."""
COMMON_METRICS = ("rmse_3d", "rmse_x", "rmse_y", "rmse_z", "max_abs_error_xyz", "itae",
                  "control_effort", "saturation_fraction")
"""Metrics reported over the episodes every compensator completed."""
NAN2 = [math.nan, math.nan]


def _summary(values: np.ndarray, prefix: str, n_boot: int, seed: int) -> dict:
    s = stats.summarize(values, n_boot=n_boot, seed=seed) if values.size else None
    return {f"{prefix}_mean": s["mean"] if s else math.nan,
            f"{prefix}_mean_ci95": s["mean_ci95"] if s else NAN2,
            f"{prefix}_iqm": s["iqm"] if s else math.nan,
            f"{prefix}_iqm_ci95": s["iqm_ci95"] if s else NAN2}


def common_completed(rolls: Sequence[Rollout]) -> np.ndarray:
    """Episodes every rollout (same scenario and seeds) ran to the end ``(n,)`` bool."""
    masks = [r.completed for r in rolls]
    return np.logical_and.reduce(masks) if masks else np.zeros(0, dtype=bool)


def summary_record(roll: Rollout, common: np.ndarray | None = None, n_boot: int = 2000,
                   seed: int = 0) -> dict:
    """One compensator on one scenario: headline score, success, secondary metrics.

    ``common`` marks the episodes every compared compensator completed (default: this
    rollout's completed episodes); the ``*_common_*`` fields are taken over them.
    """
    m = roll.metrics(t_skip=T_SKIP)
    n = int(roll.seeds.size)
    done = roll.completed
    common = done if common is None else np.asarray(common, dtype=bool)
    successes = int(done.sum())
    rec: dict = {"compensator": roll.compensator, "scenario": roll.scenario, "episodes": n,
                 "successes": successes, "success_rate": successes / n,
                 "success_ci95": list(stats.wilson_interval(successes, n)),
                 "failures": _count(roll.reasons), "error_limit_m": roll.error_limit,
                 "deterministic": roll.deterministic,
                 "unreliable": n < MIN_RELIABLE}
    rec.update(_summary(m["score_3d"], "score_3d", n_boot, seed))
    if roll.action_scale is not None:
        for key, values in roll.smoothness().items():
            rec[key] = float(np.nanmean(values)) if np.isfinite(values).any() else math.nan
    rec["episodes_common"] = int(common.sum())
    rec["common_unreliable"] = rec["episodes_common"] < MIN_RELIABLE
    for key in COMMON_METRICS:
        values = m[key][common & np.isfinite(m[key])]
        s = _summary(values, f"{key}_common", n_boot, seed)
        rec[f"{key}_common_mean"] = s[f"{key}_common_mean"]
        rec[f"{key}_common_mean_ci95"] = s[f"{key}_common_mean_ci95"]
        if key == "rmse_3d":
            rec["rmse_3d_common_iqm"] = s["rmse_3d_common_iqm"]
            rec["rmse_3d_common_iqm_ci95"] = s["rmse_3d_common_iqm_ci95"]
    rec["distinct_episodes"] = int(np.unique(np.round(m["score_3d"], 12)).size)
    return rec


def _count(reasons: Sequence[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in reasons:
        if r:
            out[r] = out.get(r, 0) + 1
    return out


def paired_record(a: Rollout, b: Rollout, n_boot: int = 2000) -> dict:
    """A against B on the same episodes: both parts of the verdict, the summary differences.

    Safety and tracking (:func:`experiments.evaluation.verdict.parts`; the words come with
    :func:`paired_records`), then the failure-aware mean difference as a summary, its
    interval allowing for failures only where the pair shows one, at the pair's own failure
    cost (:func:`~experiments.evaluation.stats.paired_score_difference`), and the IQM
    difference with the plain paired bootstrap, which failures in under a quarter of the
    pairs do not enter.
    """
    if a.scenario != b.scenario or not np.array_equal(a.seeds, b.seeds):
        raise ValueError("paired records need the same scenario and seeds for both rollouts")
    sa, sb = a.score(T_SKIP), b.score(T_SKIP)
    n = int(sa.size)
    d_mean = stats.paired_score_difference(sa, sb, a.completed, b.completed, a.error_limit,
                                           n_boot=n_boot)
    d_iqm = stats.paired_difference(sa, sb, "iqm", n_boot=n_boot)
    poi = stats.paired_probability_of_improvement(sa, sb, n_boot=n_boot)
    rec = {"scenario": a.scenario, "compensator": a.compensator, "against": b.compensator,
           "pairs": n, "unreliable": n < MIN_RELIABLE,
           **verdict.parts(sa, sb, a.completed, b.completed, n_boot=n_boot),
           "score_3d_diff_mean": d_mean["estimate"],
           "score_3d_diff_mean_ci95": list(d_mean["ci95"]),
           "score_3d_diff_iqm": d_iqm["estimate"], "score_3d_diff_iqm_ci95": list(d_iqm["ci95"]),
           "probability_of_improvement": poi["estimate"],
           "probability_of_improvement_ci95": list(poi["ci95"])}
    rec["both_completed_unreliable"] = rec["both_completed"] < MIN_RELIABLE
    return rec


def paired_records(rolls: Mapping[tuple[str, str], Rollout], n_boot: int = 2000,
                   margin: float = verdict.MARGIN) -> list[dict]:
    """Each pair once per scenario: every compensator against each one listed before it.

    For zero, fuzzy, ppo: fuzzy − zero, ppo − zero, ppo − fuzzy. Each record carries the
    two-part verdict (:func:`experiments.evaluation.verdict.judge`): Holm-adjusted p-values
    of both parts over the claims family (each learned contender against each hand-designed
    one on the randomised families), the words of each part and of the pair.
    """
    margin = verdict.check_margin(margin)
    out = []
    names = list(dict.fromkeys(c for _, c in rolls))
    randomised = {}
    for scen in dict.fromkeys(s for s, _ in rolls):
        here = [r for (s, _), r in rolls.items() if s == scen]
        randomised[scen] = not here[0].deterministic and here[0].seeds.size > 1
        for i, a in enumerate(names):
            for b in names[:i]:
                out.append(paired_record(rolls[(scen, a)], rolls[(scen, b)], n_boot))
    verdict.judge(out, randomised, margin)
    return out


def compare_records(rolls: Mapping[tuple[str, str], Rollout], n_boot: int = 2000) -> list[dict]:
    """Summary records of every rollout, secondary metrics over each scenario's common set."""
    out = []
    for scen in dict.fromkeys(s for s, _ in rolls):
        group = [r for (s, _), r in rolls.items() if s == scen]
        common = common_completed(group)
        out += [summary_record(r, common, n_boot) for r in group]
    return out
