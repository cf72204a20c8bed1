"""The one selection rule: which checkpoint, trial or setting a study keeps.

Training runs (their checkpoints), the tuners (their trials), the defaults grid and the
studies (their settings), and shipping all pick with :func:`select`; its rule is
:data:`RULE`, written here once (docs/evaluation.md links to it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")

RULE = ("guard first: among the candidates whose validation success is not below bare "
        "IBS's on the same episodes (all of them if none is, or if bare IBS's success is "
        "unknown), the lowest mean failure-aware score; "
        "ties: the earlier checkpoint or trial; "
        "a NaN score is never chosen")
"""The rule :func:`select` applies, fixed before any held-out scoring."""


def _number(value: Any, what: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a number, got {value!r}") from exc


def passes_guard(success: Any, reference_success: float) -> bool:
    """Whether a candidate's success passes the guard (always, where the reference is NaN)."""
    return math.isnan(reference_success) or _number(success, "a success rate") >= \
        reference_success


def common_reference(values: Iterable[Any], where: str) -> float:
    """Bare IBS's one validation success among ``values`` (NaN where none is known).

    Raises:
        ValueError: naming ``where`` if the known values differ (not validated alike).
    """
    known = {x for x in (_number(v, "a reference success") for v in values) if not math.isnan(x)}
    if len(known) > 1:
        raise ValueError(f"{where}: bare IBS's validation success differs ({sorted(known)}): "
                         "the candidates were not validated alike")
    return known.pop() if known else math.nan


def select(candidates: Sequence[T], reference_success: float,
           score: Callable[[T], Any], success: Callable[[T], Any]) -> T:
    """The candidate :data:`RULE` picks, in the candidates' order (earliest first).

    Args:
        candidates: Checkpoints, trials or settings, earliest first.
        reference_success: Bare IBS's success rate on the same validation episodes; NaN
            turns the guard off (every candidate passes).
        score: The candidate's mean failure-aware score [m] (lower is better).
        success: The candidate's success rate on those episodes.

    Raises:
        ValueError: With no candidate, or none with a finite score.
    """
    if not candidates:
        raise ValueError("nothing to select from: no candidate")
    ref = _number(reference_success, "reference_success")
    scored = [(c, _number(score(c), "a score")) for c in candidates]
    scored = [(c, s) for c, s in scored if not math.isnan(s)]
    if not scored:
        raise ValueError("no candidate has a score (every one is NaN)")
    passed = [(c, s) for c, s in scored if passes_guard(success(c), ref)]
    pool = passed or scored
    best = min(range(len(pool)), key=lambda i: (pool[i][1], i))
    return pool[best][0]
