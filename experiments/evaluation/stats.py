"""Aggregate statistics over episodes (docs/evaluation.md): IQM, bootstrap CIs, paired comparisons.

Pure numpy and seeded: the same inputs and seed always give the same numbers. Bootstrap
intervals are percentile intervals over resamples drawn with replacement from the sample
(vectorised as an index matrix shaped ``(n_boot, n)``, processed in memory-bounded chunks).

Conventions:

* Samples are 1-D and must be finite; NaN or inf raises ``ValueError`` (drop or impute them
  first, e.g. metrics of episodes with no sample left after ``t_skip``).
* With fewer than two samples a bootstrap interval is undefined and returned as
  ``(nan, nan)``; point estimates are still computed (NaN for an empty sample).
"""

from __future__ import annotations

from collections.abc import Callable
from math import comb
from statistics import NormalDist
from typing import Any, Literal

import numpy as np

Statistic = Literal["mean", "iqm"] | Callable[..., Any]
"""``"mean"``, ``"iqm"`` or a callable ``f(samples, axis=...)`` reducing along ``axis``."""

_CHUNK_ELEMENTS = 1 << 22


def iqm(x: Any, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle 50 % of the values along ``axis``.

    Same rule and the same arithmetic as ``scipy.stats.trim_mean(x, 0.25)`` (used by rliable):
    ``floor(n / 4)`` values are cut from each end, found with the same ``np.partition`` call,
    so a 1-D result equals scipy's bit for bit (a full sort gives the same values in another
    order, and their mean can differ in the last bit). Slices containing NaN give NaN, as do
    empty slices.

    Args:
        x: Array-like of real numbers.
        axis: Axis to reduce.

    Returns:
        A float for 1-D input, otherwise an array with ``axis`` removed.
    """
    arr = np.moveaxis(np.asarray(x, dtype=np.float64), axis, -1)
    n = arr.shape[-1]
    if n == 0:
        out = np.full(arr.shape[:-1], np.nan)
    else:
        cut = int(0.25 * n)
        out = np.partition(arr, (cut, n - cut - 1), axis=-1)[..., cut : n - cut].mean(axis=-1)
        out = np.where(np.isnan(arr).any(axis=-1), np.nan, out)
    return float(out) if out.ndim == 0 else out


def _as_sample(x: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of real numbers") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf ({int((~np.isfinite(arr)).sum())} values)")
    return arr


def _check_boot(n_boot: int, confidence: float) -> tuple[int, float]:
    if isinstance(n_boot, bool) or not isinstance(n_boot, int | np.integer) or n_boot < 1:
        raise ValueError(f"n_boot must be a positive integer, got {n_boot!r}")
    conf = float(confidence)
    if not 0.0 < conf < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    return int(n_boot), conf


def _resolve_statistic(statistic: Statistic) -> Callable[[np.ndarray, int], Any]:
    if callable(statistic):
        return lambda v, axis: statistic(v, axis=axis)
    if statistic == "mean":
        return lambda v, axis: np.mean(v, axis=axis)
    if statistic == "iqm":
        return lambda v, axis: iqm(v, axis=axis)
    raise ValueError(f"statistic must be 'mean', 'iqm' or a callable, got {statistic!r}")


def _percentile_interval(values: np.ndarray, confidence: float) -> tuple[float, float]:
    alpha = 1.0 - confidence
    low, high = np.quantile(values, [alpha / 2.0, 1.0 - alpha / 2.0])
    return float(low), float(high)


def _bootstrap_values(
    x: np.ndarray, stat: Callable[[np.ndarray, int], Any], n_boot: int, rng: np.random.Generator
) -> np.ndarray:
    n = x.shape[0]
    chunk = max(1, _CHUNK_ELEMENTS // n)
    parts = []
    for start in range(0, n_boot, chunk):
        rows = min(chunk, n_boot - start)
        idx = rng.integers(0, n, size=(rows, n))
        values = np.asarray(stat(x[idx], 1), dtype=np.float64)
        if values.shape != (rows,):
            raise ValueError(
                f"statistic must reduce (n_boot, n) resamples along axis=1 to shape ({rows},), "
                f"got {values.shape}"
            )
        parts.append(values)
    return np.concatenate(parts)


def bootstrap_ci(
    x: Any,
    statistic: Statistic = "mean",
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of a statistic of a 1-D sample.

    Args:
        x: 1-D finite sample.
        statistic: ``"mean"``, ``"iqm"`` or a callable called as ``f(resamples, axis=1)`` on
            a ``(rows, n)`` matrix and returning ``(rows,)`` (``np.median`` works).
        n_boot: Number of bootstrap resamples.
        confidence: Coverage of the interval, in (0, 1).
        seed: Seed (or generator) for the resampling.

    Returns:
        ``(low, high)``; ``(nan, nan)`` when ``x`` has fewer than two samples.

    Raises:
        ValueError: If ``x`` is not 1-D or holds NaN/inf, or on bad ``statistic``,
            ``n_boot`` or ``confidence``.
    """
    arr = _as_sample(x, "x")
    n_boot, confidence = _check_boot(n_boot, confidence)
    stat = _resolve_statistic(statistic)
    if arr.shape[0] < 2:
        return (float("nan"), float("nan"))
    values = _bootstrap_values(arr, stat, n_boot, np.random.default_rng(seed))
    return _percentile_interval(values, confidence)


def paired_difference(
    a: Any,
    b: Any,
    statistic: Statistic = "mean",
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
) -> dict[str, Any]:
    """Statistic of the paired differences ``a - b`` with a bootstrap CI over the pairs.

    ``a[i]`` and ``b[i]`` must come from the same episode conditions (same scenario and seed).
    Note that the IQM of the differences is not the difference of the IQMs.

    Args:
        a: 1-D finite sample of method A.
        b: 1-D finite sample of method B, same length as ``a``.
        statistic: ``"mean"``, ``"iqm"`` or a callable, as in :func:`bootstrap_ci`.
        n_boot: Number of bootstrap resamples.
        confidence: Coverage of the interval, in (0, 1).
        seed: Seed (or generator) for the resampling.

    Returns:
        ``{"estimate": float, "ci95": (low, high), "confidence": float, "n": int}``; ``ci95``
        holds the interval at ``confidence`` (named after the default), ``(nan, nan)`` for
        fewer than two pairs.

    Raises:
        ValueError: On length mismatch, non-1-D or non-finite input, or bad options.
    """
    a_arr = _as_sample(a, "a")
    b_arr = _as_sample(b, "b")
    if a_arr.shape != b_arr.shape:
        raise ValueError(
            f"a and b must be paired samples of equal length, got {a_arr.size} and {b_arr.size}"
        )
    diff = a_arr - b_arr
    n_boot, confidence = _check_boot(n_boot, confidence)
    stat = _resolve_statistic(statistic)
    estimate = float(stat(diff, 0)) if diff.size else float("nan")
    ci = bootstrap_ci(diff, statistic, n_boot=n_boot, confidence=confidence, seed=seed)
    return {"estimate": estimate, "ci95": ci, "confidence": confidence, "n": int(diff.size)}


def _as_flags(x: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(x)
    if arr.shape != shape:
        raise ValueError(f"{name} must match the scores' shape {shape}, got {arr.shape}")
    if arr.dtype == np.bool_:
        return arr
    if arr.dtype.kind in "iuf" and np.isin(arr, (0, 1)).all():
        return arr.astype(bool)
    raise ValueError(f"{name} must be boolean success flags (True = ran to its end)")


def _check_limit(limit: Any) -> float:
    try:
        lim = float(limit)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"limit must be a positive number [m], got {limit!r}") from exc
    if not np.isfinite(lim) or lim <= 0.0:
        raise ValueError(f"limit must be a finite positive number [m], got {limit!r}")
    return lim


def _check_scores(x: np.ndarray, name: str, lim: float) -> None:
    # A failed episode scores at most L; allow the round-off of sqrt(mean(L**2)).
    if x.size and (x.min() < 0.0 or x.max() > lim * (1.0 + 1e-9)):
        raise ValueError(f"{name} must lie in [0, limit = {lim:g} m], got values in "
                         f"[{x.min():g}, {x.max():g}]")


def paired_score_difference(
    a: Any,
    b: Any,
    a_success: Any,
    b_success: Any,
    limit: float,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
    failure_scores: Any = None,
    unseen_failures: bool = False,
) -> dict[str, Any]:
    """Mean paired score difference A − B [m], with an interval allowing for unseen failures.

    A failed episode is charged the termination limit L for the rest of its horizon, so it
    scores up to L where completed ones score a fraction of a metre. The plain paired
    bootstrap (:func:`paired_difference`) only resamples what was observed: when a contender
    fails rarely, most episode sets hold none of its failures and their intervals cannot reach
    the failures' share of the mean (256 pairs, one contender failing 0.2 % of episodes: 44 %
    coverage at nominal 95 % in the simulation of tests/experiments/test_stats.py, where this
    interval covers 100 %; docs/evaluation.md).

    Method: a Bayesian bootstrap of the differences (Dirichlet(1, …, 1) weights over the
    pairs) with one phantom pair added for each limit: for the upper limit a pair in which A
    failed alone, d = +c; for the lower limit one in which B failed alone, d = −c. The cost c
    is the largest failed score observed (in ``a``, ``b`` and ``failure_scores``), L if none
    was observed (a phantom moves further out if an observed d lies beyond ±c, so it bounds
    the sample on its side). With k of the n pairs failed by A
    alone, A's failures then weigh Beta(k + 1, n − k) in the upper limit's resampling and
    Beta(k, n + 1 − k) in the lower one's: the distributions whose quantiles are the exact
    (Clopper–Pearson) limits of A's discordant failure rate (likewise for B, mirrored). With
    k = 0 the upper limit therefore allows a failure rate 1 − (α/2)^(1/n) (1.4 % for n = 256)
    at cost c. Per side this is the mean bound of Learned-Miller & Thomas (2019,
    arXiv:1905.06208) for a variable bounded above by c (a true bound when c = L), which they
    conjecture to have guaranteed coverage; here coverage is measured by simulation
    (tests/experiments/test_stats.py). As failures become common the phantom's
    weight (about 1/n) is small against the spread of the differences and the interval tends
    to the bootstrap of the differences. Combining a Clopper–Pearson interval per failure rate
    with a bootstrap of the completed part and a range for the cost, at Bonferroni-split
    levels, covers too but is wider in every regime (docs/evaluation.md).

    Where the pair shows no failure (neither A nor B failed an episode) the default adds no
    phantom (``unseen_failures=False``): the interval is then the Bayesian bootstrap of the
    differences alone, the same Dirichlet weights renormalised over the n pairs, so it lies
    inside the phantom interval of the same seed resample by resample. Unseen failures are the
    safety part's question (:func:`paired_success_difference`), not this summary's; with
    ``unseen_failures=True`` each limit still moves out by about c·(1 − (α/2)^(1/n)) (0.072 m
    for c = L = 5 m, n = 256), since 256 failure-free episodes do not rule out a 1.4 % failure
    rate. The cost c is taken from the pair's own failed scores (``failure_scores`` can add
    others, e.g. every contender's on the scenario, as the head-to-head did before the
    two-part verdict: a family-wide c widened every pair's interval to the worst contender's
    failures).

    No such treatment is needed for the IQM: the IQM of the differences trims a quarter of
    the pairs from each end, so failures in fewer than a quarter of the pairs do not enter it;
    use ``paired_difference(a, b, "iqm")``.

    Args:
        a: Failure-aware scores [m] of method A, shape ``(n,)``, in [0, ``limit``].
        b: Scores [m] of method B on the same episodes, shape ``(n,)``, in [0, ``limit``].
        a_success: Success flags of A, shape ``(n,)`` (True = the episode ran to its end).
        b_success: Success flags of B, shape ``(n,)``.
        limit: The scenario's termination limit L [m], the largest score a failure can have.
        n_boot: Number of bootstrap resamples (each limit uses the same weights).
        confidence: Coverage of the interval, in (0, 1).
        seed: Seed (or generator) for the resampling.
        failure_scores: Optional 1-D failed-episode scores [m] from the same scenario (e.g.
            of the other compensators compared there), pooled with the failures in ``a`` and
            ``b`` to bound the cost c.
        unseen_failures: Add the phantom pairs even where neither A nor B failed (cost
            ``failure_scores``' largest, else L); False (the default) adds them only where
            the pair shows a failure.

    Returns:
        ``{"estimate", "ci95": (low, high), "confidence", "n", "method", "a_only_failures",
        "b_only_failures", "both_failed", "failure_cost"}``: ``estimate`` is mean(a − b) [m]
        (that of :func:`paired_difference`), ``ci95`` the interval at ``confidence``
        (``(nan, nan)`` for fewer than two pairs), the counts are of pairs, and
        ``failure_cost`` is c [m] (None where no phantom was added).

    Raises:
        ValueError: On unequal shapes, non-1-D or non-finite scores, scores outside [0, L],
            non-boolean flags, ``limit`` not finite and positive, or bad options.
    """
    a_arr = _as_sample(a, "a")
    b_arr = _as_sample(b, "b")
    if a_arr.shape != b_arr.shape:
        raise ValueError(
            f"a and b must be paired samples of equal length, got {a_arr.size} and {b_arr.size}"
        )
    a_ok = _as_flags(a_success, "a_success", a_arr.shape)
    b_ok = _as_flags(b_success, "b_success", a_arr.shape)
    lim = _check_limit(limit)
    _check_scores(a_arr, "a", lim)
    _check_scores(b_arr, "b", lim)
    extra = np.empty(0) if failure_scores is None else _as_sample(failure_scores,
                                                                  "failure_scores")
    _check_scores(extra, "failure_scores", lim)
    n_boot, confidence = _check_boot(n_boot, confidence)

    diff = a_arr - b_arr
    n = int(diff.size)
    failed = np.concatenate([a_arr[~a_ok], b_arr[~b_ok], extra])
    phantom = bool(unseen_failures) or not (a_ok.all() and b_ok.all())
    cost = (float(failed.max()) if failed.size else lim) if phantom else None
    result: dict[str, Any] = {
        "estimate": float(diff.mean()) if n else float("nan"),
        "ci95": (float("nan"), float("nan")),
        "confidence": confidence,
        "n": n,
        "method": ("Bayesian bootstrap with a phantom failure per limit" if phantom
                   else "Bayesian bootstrap (no failure in the pair: no phantom)"),
        "a_only_failures": int((~a_ok & b_ok).sum()),
        "b_only_failures": int((a_ok & ~b_ok).sum()),
        "both_failed": int((~a_ok & ~b_ok).sum()),
        "failure_cost": cost,
    }
    if n < 2:
        return result
    if phantom:
        up = max(cost, float(diff.max()))      # A failed alone: a <= c, b >= 0
        down = min(-cost, float(diff.min()))   # B failed alone
    rng = np.random.default_rng(seed)
    upper = np.empty(n_boot)
    lower = np.empty(n_boot)
    chunk = max(1, _CHUNK_ELEMENTS // (n + 1))
    for start in range(0, n_boot, chunk):
        rows = min(chunk, n_boot - start)
        w = rng.standard_exponential((rows, n + 1))
        w /= w.sum(axis=1, keepdims=True)  # Dirichlet(1, ..., 1) over the n pairs + phantom
        observed = w[:, :n] @ diff
        if phantom:
            upper[start:start + rows] = observed + w[:, n] * up
            lower[start:start + rows] = observed + w[:, n] * down
        else:
            # The same draw without the phantom: a weighted mean of the d_i, which lies
            # between the two phantom limits of this resample (so never a wider interval).
            upper[start:start + rows] = observed / (1.0 - w[:, n])
            lower[start:start + rows] = upper[start:start + rows]
    alpha = 1.0 - confidence
    result["ci95"] = (float(np.quantile(lower, alpha / 2.0)),
                      float(np.quantile(upper, 1.0 - alpha / 2.0)))
    return result


def _improvement_matrix(a: np.ndarray, b: np.ndarray, lower_is_better: bool) -> np.ndarray:
    better = a[:, None] < b[None, :] if lower_is_better else a[:, None] > b[None, :]
    return better.astype(np.float64) + 0.5 * (a[:, None] == b[None, :])


def probability_of_improvement(a: Any, b: Any, lower_is_better: bool = True) -> float:
    """Probability that a random episode of A beats a random episode of B.

    The rliable / Mann-Whitney definition: the mean over all pairs ``(a_i, b_j)`` of
    ``1`` if ``a_i`` is better, ``0.5`` on a tie and ``0`` otherwise, i.e. ``U / (n_a n_b)``.
    Works for paired or unpaired samples (the pairing is not used).

    Args:
        a: 1-D finite, non-empty sample of method A.
        b: 1-D finite, non-empty sample of method B.
        lower_is_better: True for costs such as RMSE, False for rewards.

    Returns:
        P(A better than B) in [0, 1].

    Raises:
        ValueError: On empty, non-1-D or non-finite input.
    """
    a_arr = _as_sample(a, "a")
    b_arr = _as_sample(b, "b")
    if a_arr.size == 0 or b_arr.size == 0:
        raise ValueError("a and b must be non-empty")
    b_sorted = np.sort(b_arr)
    below = np.searchsorted(b_sorted, a_arr, side="left")
    not_above = np.searchsorted(b_sorted, a_arr, side="right")
    ties = not_above - below
    wins = (b_arr.size - not_above) if lower_is_better else below
    return float((wins.sum() + 0.5 * ties.sum()) / (a_arr.size * b_arr.size))


def probability_of_improvement_ci(
    a: Any,
    b: Any,
    lower_is_better: bool = True,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
    paired: bool = False,
) -> dict[str, Any]:
    """Probability of improvement with a percentile bootstrap CI.

    By default ``a`` and ``b`` are resampled independently (rliable-style). With
    ``paired=True`` the same indices are drawn for both (requires equal lengths), which keeps
    the common-random-number pairing.

    Args:
        a: 1-D finite, non-empty sample of method A.
        b: 1-D finite, non-empty sample of method B.
        lower_is_better: True for costs such as RMSE, False for rewards.
        n_boot: Number of bootstrap resamples.
        confidence: Coverage of the interval, in (0, 1).
        seed: Seed (or generator) for the resampling.
        paired: Resample pairs ``(a_i, b_i)`` instead of each sample on its own.

    Returns:
        ``{"estimate": float, "ci95": (low, high), "confidence": float}``; ``ci95`` holds the
        interval at ``confidence``, ``(nan, nan)`` if either sample has fewer than two values.

    Raises:
        ValueError: On bad input, bad options, or unequal lengths with ``paired=True``.
    """
    estimate = probability_of_improvement(a, b, lower_is_better)
    a_arr = _as_sample(a, "a")
    b_arr = _as_sample(b, "b")
    n_boot, confidence = _check_boot(n_boot, confidence)
    if paired and a_arr.shape != b_arr.shape:
        raise ValueError(f"paired=True needs equal lengths, got {a_arr.size} and {b_arr.size}")
    result: dict[str, Any] = {"estimate": estimate, "confidence": confidence}
    n_a, n_b = a_arr.size, b_arr.size
    if n_a < 2 or n_b < 2:
        result["ci95"] = (float("nan"), float("nan"))
        return result

    score = _improvement_matrix(a_arr, b_arr, lower_is_better)
    rng = np.random.default_rng(seed)
    chunk = max(1, _CHUNK_ELEMENTS // max(n_a, n_b))
    parts = []
    for start in range(0, n_boot, chunk):
        rows = min(chunk, n_boot - start)
        count_a = rng.multinomial(n_a, np.full(n_a, 1.0 / n_a), size=rows).astype(np.float64)
        if paired:
            count_b = count_a
        else:
            count_b = rng.multinomial(n_b, np.full(n_b, 1.0 / n_b), size=rows).astype(np.float64)
        parts.append(((count_a @ score) * count_b).sum(axis=1) / (n_a * n_b))
    result["ci95"] = _percentile_interval(np.concatenate(parts), confidence)
    return result


def summarize(x: Any, n_boot: int = 2000, seed: int | np.random.Generator = 0) -> dict[str, Any]:
    """Mean and IQM with 95 % bootstrap CIs, standard deviation and count (JSON-friendly).

    Args:
        x: 1-D finite sample (may be empty).
        n_boot: Number of bootstrap resamples per interval.
        seed: Seed for the resampling (the same one for both intervals).

    Returns:
        ``{"mean", "mean_ci95": [low, high], "iqm", "iqm_ci95": [low, high], "std", "n"}``
        with plain floats; ``std`` is the sample standard deviation (ddof = 1). Undefined
        entries (empty sample; std and CIs for one value) are NaN.

    Raises:
        ValueError: If ``x`` is not 1-D or holds NaN/inf, or ``n_boot`` is bad.
    """
    arr = _as_sample(x, "x")
    n = int(arr.size)
    if isinstance(seed, np.random.Generator):
        seed = int(seed.integers(2**63))
    mean_ci = bootstrap_ci(arr, "mean", n_boot=n_boot, seed=seed)
    iqm_ci = bootstrap_ci(arr, "iqm", n_boot=n_boot, seed=seed)
    return {
        "mean": float(arr.mean()) if n else float("nan"),
        "mean_ci95": list(mean_ci),
        "iqm": float(iqm(arr)),
        "iqm_ci95": list(iqm_ci),
        "std": float(arr.std(ddof=1)) if n > 1 else float("nan"),
        "n": n,
    }


def _z(confidence: float) -> float:

    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / n``.

    (p̂ + z²/2n ± z·sqrt(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n): unlike the normal (Wald)
    interval it stays inside [0, 1] and keeps its coverage at p̂ = 0 or 1.

    Returns:
        ``(low, high)``; ``(nan, nan)`` for ``n = 0``.
    """
    k, n = int(successes), int(n)
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return (float("nan"), float("nan"))
    conf = float(confidence)
    if not 0.0 < conf < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    z = _z(conf)
    p = k / n
    centre = p + z * z / (2 * n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    denom = 1 + z * z / n
    # The bounds are exactly 0 at k = 0 and 1 at k = n (no round-off either side).
    low = 0.0 if k == 0 else max(0.0, float((centre - half) / denom))
    high = 1.0 if k == n else min(1.0, float((centre + half) / denom))
    return (low, high)


def mcnemar_exact(a_success: Any, b_success: Any) -> dict[str, Any]:
    """Exact McNemar test of paired successes: does A succeed where B fails more often?

    Only discordant pairs carry information: ``a_only`` (A succeeded, B failed) and
    ``b_only``. Under H0 both are equally likely, so ``a_only ~ Binomial(a_only + b_only, ½)``;
    the two-sided p-value is min(1, 2·P(X ≤ min(a_only, b_only))), 1 with no discordant pair.

    Returns:
        ``{"a_only", "b_only", "p_value", "success_diff", "n"}`` with ``success_diff`` the
        paired difference of success rates (a_only − b_only) / n.
    """
    a = np.asarray(a_success, dtype=bool)
    b = np.asarray(b_success, dtype=bool)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"need paired 1-D success masks of equal length, got {a.shape}, {b.shape}")
    a_only = int((a & ~b).sum())
    b_only = int((b & ~a).sum())
    m = a_only + b_only
    if m == 0:
        p = 1.0
    else:
        tail = sum(comb(m, i) for i in range(min(a_only, b_only) + 1)) / 2.0**m
        p = min(1.0, 2.0 * tail)
    n = int(a.size)
    return {"a_only": a_only, "b_only": b_only, "p_value": float(p),
            "success_diff": (a_only - b_only) / n if n else float("nan"), "n": n}


def _paired_flags(a_success: Any, b_success: Any) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a_success)
    b = np.asarray(b_success)
    if a.ndim != 1 or b.ndim != 1:
        raise ValueError(f"success flags must be 1-D, got shapes {a.shape} and {b.shape}")
    if a.shape != b.shape:
        raise ValueError(f"a_success and b_success must be paired flags of equal length, got "
                         f"{a.size} and {b.size}")
    return _as_flags(a, "a_success", a.shape), _as_flags(b, "b_success", a.shape)


def newcombe_paired_interval(a_only: int, b_only: int, both: int, neither: int,
                             confidence: float = 0.95) -> tuple[float, float]:
    """Newcombe's hybrid score interval (1998, method 10) of a paired difference p_A − p_B.

    From the 2 × 2 table of paired outcomes: ``both`` succeeded, ``a_only`` (A succeeded, B
    failed), ``b_only``, ``neither``; n their sum. The Wilson limits (l_i, u_i) of each rate
    are combined with the table's phi coefficient φ (its cross product ad − bc less n/2
    where that is positive, floored at 0; φ = 0 where a margin is empty):
    δ = √((p_A − l_A)² − 2φ(p_A − l_A)(u_B − p_B) + (u_B − p_B)²) below the estimate and
    ε = √((u_A − p_A)² − 2φ(u_A − p_A)(p_B − l_B) + (p_B − l_B)²) above it. It stays in
    [−1, 1], needs no continuity correction and keeps its coverage near rates of 0 or 1,
    where the Wald interval collapses (Newcombe, Stat. Med. 17:2635; Fagerland et al. 2014
    recommend it).

    Returns:
        ``(low, high)``; ``(nan, nan)`` for an empty table.
    """
    counts = [int(x) for x in (a_only, b_only, both, neither)]
    if min(counts) < 0:
        raise ValueError(f"table counts must be non-negative, got {counts}")
    n = sum(counts)
    if n == 0:
        return (float("nan"), float("nan"))
    p_a, p_b = (both + a_only) / n, (both + b_only) / n
    l_a, u_a = wilson_interval(both + a_only, n, confidence)
    l_b, u_b = wilson_interval(both + b_only, n, confidence)
    margins = (both + a_only) * (b_only + neither) * (both + b_only) * (a_only + neither)
    cross = both * neither - a_only * b_only
    # Newcombe's corrected phi: a positive cross product is reduced by n/2 (and floored at 0).
    cross = cross - n / 2 if cross > n / 2 else min(cross, 0)
    phi = cross / np.sqrt(float(margins)) if margins > 0 else 0.0
    d = p_a - p_b
    below = (p_a - l_a) ** 2 - 2 * phi * (p_a - l_a) * (u_b - p_b) + (u_b - p_b) ** 2
    above = (u_a - p_a) ** 2 - 2 * phi * (u_a - p_a) * (p_b - l_b) + (p_b - l_b) ** 2
    return (max(-1.0, d - float(np.sqrt(max(below, 0.0)))),
            min(1.0, d + float(np.sqrt(max(above, 0.0)))))


def paired_success_difference(a_success: Any, b_success: Any,
                              confidence: float = 0.95) -> dict[str, Any]:
    """Safety: the paired difference of success rates A − B, exact McNemar and Newcombe.

    Only the discordant pairs move it: (a_only − b_only) / n. The test is the exact McNemar
    (:func:`mcnemar_exact`), the interval Newcombe's (:func:`newcombe_paired_interval`).

    Args:
        a_success: Success flags of A, shape ``(n,)`` (True = the episode ran to its end).
        b_success: Success flags of B on the same episodes, shape ``(n,)``.
        confidence: Coverage of the interval, in (0, 1).

    Returns:
        ``{"estimate", "ci95": (low, high), "p_value", "a_only", "b_only", "both",
        "neither", "n"}`` (rates as fractions, not points).

    Raises:
        ValueError: On flags that are not boolean (or 0/1), not 1-D, of unequal length, or
            empty, or a bad ``confidence``.
    """
    a, b = _paired_flags(a_success, b_success)
    if a.size == 0:
        raise ValueError("success flags are empty: no pair to compare")
    _check_boot(1, confidence)
    mc = mcnemar_exact(a, b)
    both, neither = int((a & b).sum()), int((~a & ~b).sum())
    return {"estimate": mc["success_diff"],
            "ci95": newcombe_paired_interval(mc["a_only"], mc["b_only"], both, neither,
                                             confidence),
            "p_value": mc["p_value"], "a_only": mc["a_only"], "b_only": mc["b_only"],
            "both": both, "neither": neither, "n": mc["n"]}


def paired_tracking_difference(a: Any, b: Any, a_success: Any, b_success: Any,
                               n_boot: int = 2000, confidence: float = 0.95,
                               seed: int | np.random.Generator = 0) -> dict[str, Any]:
    """Tracking: the paired RMSE difference A − B [m] over the episodes both completed.

    The mean of the differences with a percentile bootstrap interval over those pairs
    (:func:`paired_difference`), the IQM of the differences beside it with its own, and the
    two-sided p-value of the paired t-test of a zero mean (as scipy's ``ttest_1samp``; the
    Holm adjustment needs p-values finer than 1/``n_boot``, which a bootstrap p cannot give).

    Args:
        a: RMSE [m] of A per episode, shape ``(n,)`` (a failed episode's value is ignored,
            but must still be finite: pass the failure-aware score).
        b: RMSE [m] of B on the same episodes, shape ``(n,)``.
        a_success: Success flags of A, shape ``(n,)``.
        b_success: Success flags of B, shape ``(n,)``.
        n_boot: Number of bootstrap resamples.
        confidence: Coverage of the intervals, in (0, 1).
        seed: Seed (or generator) for the resampling.

    Returns:
        ``{"estimate", "ci95", "iqm", "iqm_ci95", "p_value", "n"}`` with ``n`` the pairs both
        completed; intervals ``(nan, nan)`` and ``p_value`` NaN for fewer than two, the
        estimates NaN for none.

    Raises:
        ValueError: On non-finite scores, shapes that differ, bad flags or bad options.
    """
    a_arr, b_arr = _as_sample(a, "a"), _as_sample(b, "b")
    if a_arr.shape != b_arr.shape:
        raise ValueError(
            f"a and b must be paired samples of equal length, got {a_arr.size} and {b_arr.size}"
        )
    a_ok, b_ok = _paired_flags(a_success, b_success)
    if a_ok.shape != a_arr.shape:
        raise ValueError(f"success flags must match the scores' length {a_arr.size}, got "
                         f"{a_ok.size}")
    n_boot, confidence = _check_boot(n_boot, confidence)
    both = a_ok & b_ok
    da, db = a_arr[both], b_arr[both]
    mean = paired_difference(da, db, "mean", n_boot=n_boot, confidence=confidence, seed=seed)
    mid = paired_difference(da, db, "iqm", n_boot=n_boot, confidence=confidence, seed=seed)
    diff = da - db
    if diff.size < 2:
        p = float("nan")
    else:
        from scipy.stats import t as student_t  # lazy: scipy only where a verdict is made

        se = float(diff.std(ddof=1)) / np.sqrt(diff.size)
        d = float(diff.mean())
        if se > 0.0:
            p = float(2.0 * student_t.sf(abs(d) / se, diff.size - 1))
        else:  # every difference equal: certain, and p is 1 only if they are all zero
            p = 1.0 if d == 0.0 else 0.0
    return {"estimate": mean["estimate"], "ci95": mean["ci95"], "iqm": mid["estimate"],
            "iqm_ci95": mid["ci95"], "p_value": p, "n": int(diff.size)}


def paired_probability_of_improvement(
    a: Any,
    b: Any,
    lower_is_better: bool = True,
    n_boot: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
) -> dict[str, Any]:
    """Share of paired episodes on which A beats B (ties count ½), with a bootstrap CI over pairs.

    P = mean_i [1(a_i better than b_i) + ½·1(a_i = b_i)]. Unlike rliable's unpaired
    P(X > Y) (:func:`probability_of_improvement`, every ``a_i`` against every ``b_j``), it
    compares each episode only with itself under the other compensator: the question is "on
    how many of the same episodes does A do better", not "how do the two score distributions
    overlap".

    Returns:
        ``{"estimate", "ci95": (low, high), "confidence", "n"}``; ``ci95`` is ``(nan, nan)``
        for fewer than two pairs.
    """
    a_arr = _as_sample(a, "a")
    b_arr = _as_sample(b, "b")
    if a_arr.shape != b_arr.shape or a_arr.size == 0:
        raise ValueError(f"a and b must be non-empty paired samples, got {a_arr.size} and "
                         f"{b_arr.size}")
    better = a_arr < b_arr if lower_is_better else a_arr > b_arr
    wins = better.astype(np.float64) + 0.5 * (a_arr == b_arr)
    n_boot, confidence = _check_boot(n_boot, confidence)
    ci = bootstrap_ci(wins, "mean", n_boot=n_boot, confidence=confidence, seed=seed)
    return {"estimate": float(wins.mean()), "ci95": ci, "confidence": confidence,
            "n": int(wins.size)}


def performance_profile(scores: Any, success: Any, taus: Any) -> np.ndarray:
    """P(success and score ≤ τ) for every τ of ``taus``, shaped ``(len(taus),)``.

    rliable's performance profile for a cost; a failed episode never reaches any τ.
    """
    s = _as_sample(scores, "scores")
    ok = np.asarray(success, dtype=bool)
    if ok.shape != s.shape:
        raise ValueError(f"success must match scores, got {ok.shape} and {s.shape}")
    t = np.asarray(taus, dtype=np.float64)
    return ((s[None, :] <= t[:, None]) & ok[None, :]).mean(axis=1)


def _check_runs(scores: Any, name: str = "scores") -> np.ndarray:
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] < 1 or s.shape[1] < 1:
        raise ValueError(f"{name} must be shaped (runs, episodes) with both >= 1, got {s.shape}")
    if not np.isfinite(s).all():
        raise ValueError(f"{name} contain NaN or inf")
    return s


def run_level_iqm(scores: Any, n_boot: int = 2000, confidence: float = 0.95,
                  seed: int | np.random.Generator = 0,
                  resample_episodes: bool = True) -> dict[str, Any]:
    """IQM over training runs of each run's mean episode score, with a crossed bootstrap.

    ``scores`` is ``(runs, episodes)``: one row per training run (the unit of replication),
    the *same* episodes in every row — a crossed design. The point estimate is the IQM over
    runs of the row means (rliable's aggregate, with runs as the samples). Each bootstrap
    replicate draws runs with replacement and one set of episode indices with replacement,
    used for every drawn run (the episodes are shared, so an episode that is hard for one run
    is hard for all: resampling them independently per run would average that common
    variation away and give intervals about half as wide, covering 58 % at a nominal 95 %).
    With one run it reduces to the episode bootstrap of the mean.

    With ``resample_episodes=False`` only runs are resampled (the episode set is held fixed):
    the percentile interval of the IQM of resampled run means, which is rliable's stratified
    bootstrap over runs on a single task (``get_interval_estimates`` with ``aggregate_iqm`` on
    the ``(runs, 1)`` matrix of run means). It leaves out the episode-sampling uncertainty and
    is there for that comparison, not for reporting.

    Args:
        scores: ``(runs, episodes)`` finite scores [m].
        n_boot: Number of bootstrap replicates.
        confidence: Coverage of the interval, in (0, 1).
        seed: Seed (or generator) for the resampling.
        resample_episodes: Resample the shared episodes jointly with the runs (the default);
            False resamples runs only.

    Returns:
        ``{"estimate", "ci95": (low, high), "run_means": [...], "runs", "episodes"}``;
        ``ci95`` is ``(nan, nan)`` with fewer than two resampling units (one score, or one
        run with ``resample_episodes=False``).
    """
    s = _check_runs(scores)
    n_boot, confidence = _check_boot(n_boot, confidence)
    runs, episodes = s.shape
    means = s.mean(axis=1)
    estimate = float(iqm(means))
    if (runs * episodes if resample_episodes else runs) < 2:
        return {"estimate": estimate, "ci95": (float("nan"), float("nan")),
                "run_means": means.tolist(), "runs": runs, "episodes": episodes}
    rng = np.random.default_rng(seed)
    values = np.empty(n_boot)
    chunk = max(1, _CHUNK_ELEMENTS // (runs * episodes))
    for start in range(0, n_boot, chunk):
        rows = min(chunk, n_boot - start)
        r = rng.integers(0, runs, size=(rows, runs))
        if resample_episodes:
            e = rng.integers(0, episodes, size=(rows, episodes))
            boot_means = s[r[..., None], e[:, None, :]].mean(axis=-1)
        else:
            boot_means = means[r]
        values[start:start + rows] = iqm(boot_means, axis=-1)
    return {"estimate": estimate, "ci95": _percentile_interval(values, confidence),
            "run_means": means.tolist(), "runs": runs, "episodes": episodes}


def run_level_iqm_difference(a: Any, b: Any, n_boot: int = 2000, confidence: float = 0.95,
                             seed: int | np.random.Generator = 0) -> dict[str, Any]:
    """IQM over runs of variant A minus that of variant B: different runs, the same episodes.

    ``a`` ``(runs_a, episodes)`` and ``b`` ``(runs_b, episodes)``. Runs are resampled within
    each variant, episodes jointly (one set of indices for both, as :func:`run_level_iqm`).

    Returns:
        ``{"estimate", "ci95": (low, high)}``.
    """
    a, b = _check_runs(a, "a"), _check_runs(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"a and b must score the same episodes; got {a.shape} and {b.shape}")
    n_boot, confidence = _check_boot(n_boot, confidence)
    rng = np.random.default_rng(seed)
    est = float(iqm(a.mean(axis=1)) - iqm(b.mean(axis=1)))
    values = np.empty(n_boot)
    episodes = a.shape[1]
    for k in range(n_boot):
        e = rng.integers(0, episodes, size=episodes)
        ra = rng.integers(0, a.shape[0], size=a.shape[0])
        rb = rng.integers(0, b.shape[0], size=b.shape[0])
        values[k] = iqm(a[ra][:, e].mean(axis=1)) - iqm(b[rb][:, e].mean(axis=1))
    return {"estimate": est, "ci95": _percentile_interval(values, confidence)}


def holm(p_values: Any) -> np.ndarray:
    """Holm's step-down adjustment of a family of p-values (same order), capped at 1.

    The k-th smallest p is multiplied by (m − k + 1) and the sequence made non-decreasing:
    rejecting where the adjusted p < α controls the family-wise error rate at α. NaN entries
    (no test) stay NaN and do not count in m.
    """
    p = np.asarray(p_values, dtype=np.float64).reshape(-1)
    if np.any((p < 0) | (p > 1)):
        raise ValueError(f"p-values must lie in [0, 1]; got {p[(p < 0) | (p > 1)][:3]}")
    out = np.full(p.shape, np.nan)
    idx = np.flatnonzero(~np.isnan(p))
    m = idx.size
    if m == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    adjusted = np.maximum.accumulate(p[order] * (m - np.arange(m)))
    out[order] = np.minimum(adjusted, 1.0)
    return out
