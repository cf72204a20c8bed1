"""The two-part verdict of a pair (A, B) on a family: safety and tracking apart.

* **Safety**: the paired success difference A − B over the discordant episodes, exact McNemar
  test and Newcombe's paired interval (:func:`stats.paired_success_difference`).
* **Tracking**: the paired RMSE difference A − B [m] over the episodes both completed,
  percentile bootstrap interval, paired t-test p, the IQM difference beside it
  (:func:`stats.paired_tracking_difference`).
* **Family-wise error**: Holm within each part over the comparisons the README's claims rest
  on (:func:`in_claims_family`: each learned contender against each hand-designed one, on
  every randomised family inside the IBS's authority). Every other pair is judged on its
  unadjusted p and marked so (``holm: false``).
* **Words**: a part is ``better`` or ``worse`` where its p (Holm-adjusted in the claims
  family) is below :data:`ALPHA`, signed by its estimate; else ``not distinguishable``. The
  pair is ``better`` where one part is better and the other not worse — for safety, not
  worse means also non-inferior: the Newcombe interval's lower limit at or above
  −:data:`MARGIN`; ``worse`` mirrors it (B better than A); one part better and the other
  worse is a ``trade-off``; anything else is ``not distinguishable`` (the part words say
  what each part found).

The margin and α were fixed before the two-part verdict scored any pair (docs/evaluation.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments.evaluation import stats

ALPHA = 0.05
"""Family-wise error rate of each part (Holm within the claims family)."""
MARGIN = 0.015
"""Non-inferiority margin for success: 1.5 points of success rate, fixed before scoring."""
BETTER, WORSE, OPEN, TRADE_OFF = "better", "worse", "not distinguishable", "trade-off"
WORDS = (BETTER, WORSE, TRADE_OFF, OPEN)
"""Every verdict word, in the order reports list them."""


def mirror(word: str | None) -> str | None:
    """The word of B − A given A − B's: better and worse swap, the others stay."""
    return {BETTER: WORSE, WORSE: BETTER}.get(word, word)


def check_margin(margin: Any) -> float:
    """``margin`` as a float in [0, 1] (a success-rate difference), or one clear error."""
    try:
        m = float(margin)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"margin must be a success-rate difference in [0, 1], got "
                         f"{margin!r}") from exc
    if not 0.0 <= m <= 1.0:  # NaN fails this too
        raise ValueError(f"margin must be a success-rate difference in [0, 1], got {margin!r}")
    return m


def part_word(estimate: float, p_value: float, higher_is_better: bool,
              alpha: float = ALPHA) -> str:
    """``better``, ``worse`` or ``not distinguishable`` for one part of A − B."""
    if p_value is None or estimate is None or not math.isfinite(p_value) \
            or not math.isfinite(estimate) or p_value >= alpha or estimate == 0:
        return OPEN
    return BETTER if (estimate > 0) == higher_is_better else WORSE


def joint_word(safety: str, tracking: str, success_ci: Sequence[float | None],
               margin: float = MARGIN) -> str:
    """The pair's verdict from its two part words and the success interval (A − B)."""
    margin = check_margin(margin)
    lo, hi = (math.nan if x is None else float(x) for x in success_ci)
    if {safety, tracking} == {BETTER, WORSE}:
        return TRADE_OFF
    if safety == BETTER or (tracking == BETTER and safety == OPEN and lo >= -margin):
        return BETTER
    if safety == WORSE or (tracking == WORSE and safety == OPEN and hi <= margin):
        return WORSE
    return OPEN


def in_claims_family(scenario: str, a: str, b: str, randomised: bool) -> bool:
    """Whether (A, B) on ``scenario`` is one of the comparisons the README's claims rest on."""
    from experiments.compensators import is_learned
    from quad_env.episodes.scenarios import BEYOND_SCENARIOS

    return (randomised and scenario not in BEYOND_SCENARIOS
            and is_learned(a) != is_learned(b))


def parts(a_scores: np.ndarray, b_scores: np.ndarray, a_success: np.ndarray,
          b_success: np.ndarray, n_boot: int = 2000, seed: int = 0) -> dict[str, Any]:
    """Both parts of A − B unadjusted: the safety fields, then the ``tracking_*`` ones.

    ``a_scores``, ``b_scores`` are failure-aware scores [m] shaped ``(n,)`` (over the pairs
    both completed they are the plain RMSE); the success flags are shaped ``(n,)``.
    """
    s = stats.paired_success_difference(a_success, b_success)
    t = stats.paired_tracking_difference(a_scores, b_scores, a_success, b_success,
                                         n_boot=n_boot, seed=seed)
    return {"success_rate_diff": s["estimate"], "success_rate_diff_ci95": list(s["ci95"]),
            "success_only_compensator": s["a_only"], "success_only_against": s["b_only"],
            "mcnemar_p": s["p_value"], "both_completed": t["n"],
            "tracking_diff_mean": t["estimate"], "tracking_diff_mean_ci95": list(t["ci95"]),
            "tracking_diff_iqm": t["iqm"], "tracking_diff_iqm_ci95": list(t["iqm_ci95"]),
            "tracking_p": t["p_value"]}


def judge(paired: list[dict], randomised: dict[str, bool], margin: float = MARGIN,
          alpha: float = ALPHA) -> None:
    """Add the adjusted p-values and the words to every record of ``paired``, in place.

    ``randomised`` maps each scenario to whether it draws its episodes (a deterministic one,
    one episode, is never in the claims family). Per part, Holm runs over the records in the
    claims family (``mcnemar_p_holm``, ``tracking_p_holm``); the others keep their raw p
    (both ``*_p_holm`` null, ``holm`` false), and their words rest on it.
    """
    margin = check_margin(margin)
    family = [in_claims_family(r["scenario"], r["compensator"], r["against"],
                               randomised[r["scenario"]]) for r in paired]
    for raw_key in ("mcnemar_p", "tracking_p"):
        raw = np.array([r[raw_key] if f else np.nan for r, f in zip(paired, family,
                                                                    strict=True)],
                       dtype=np.float64)
        for r, f, q in zip(paired, family, stats.holm(raw), strict=True):
            r[f"{raw_key}_holm"] = float(q) if f and math.isfinite(q) else None
    for r, f in zip(paired, family, strict=True):
        r["holm"] = f
        p_s = r["mcnemar_p_holm"] if f else r["mcnemar_p"]
        p_t = r["tracking_p_holm"] if f else r["tracking_p"]
        r["safety_verdict"] = part_word(r["success_rate_diff"], p_s, True, alpha)
        r["tracking_verdict"] = part_word(r["tracking_diff_mean"], p_t, False, alpha)
        r["verdict"] = joint_word(r["safety_verdict"], r["tracking_verdict"],
                                  r["success_rate_diff_ci95"], margin)
