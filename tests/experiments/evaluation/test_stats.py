import json
import math

import numpy as np
import pytest
from rliable import library as rly_library
from rliable import metrics as rly_metrics
from scipy import stats as sps

from experiments.evaluation import stats
from experiments.evaluation.stats import (
    bootstrap_ci,
    iqm,
    paired_difference,
    probability_of_improvement,
    probability_of_improvement_ci,
    summarize,
)


def test_iqm_hand_computed():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)
    assert iqm([0, 0, 0, 0, 1, 2, 3, 100]) == pytest.approx(0.75)  # mean of 0, 0, 1, 2
    assert iqm([1, 2, 3, 4, 100]) == pytest.approx(3.0)  # floor(5/4) = 1 cut per end


def test_iqm_axis_and_scipy_agreement():
    x = np.stack([np.arange(1, 9), 10 * np.arange(1, 9)]).astype(float)
    np.testing.assert_allclose(iqm(x, axis=1), [4.5, 45.0])
    np.testing.assert_allclose(iqm(x.T, axis=0), [4.5, 45.0])
    rng = np.random.default_rng(1)
    for n in (4, 5, 7, 13, 50):
        y = rng.standard_exponential((3, n))
        np.testing.assert_allclose(iqm(y, axis=1), sps.trim_mean(y, 0.25, axis=1))


def test_iqm_equals_scipy_trim_mean_bit_for_bit():
    # The same np.partition call as scipy's trim_mean: equal to the last bit (a full sort gives
    # the kept values in another order, and their mean then differed in the last bit for 7 % of
    # random samples of 3 to 50 values), so run-level IQMs equal rliable's exactly.
    rng = np.random.default_rng(2)
    for n in (1, 2, 3, 5, 7, 8, 10, 13, 257):
        for _ in range(200):
            x = rng.lognormal(0.0, 1.0, n) * rng.random()
            assert iqm(x) == sps.trim_mean(x, 0.25)
    y = rng.random((7, 13))
    assert np.array_equal(iqm(y, axis=0), sps.trim_mean(y, 0.25, axis=0))


def test_iqm_nan_slice_gives_nan():
    out = iqm(np.array([[1.0, 2.0, np.nan, 4.0], [1.0, 2.0, 3.0, 4.0]]), axis=1)
    assert np.isnan(out[0])
    assert out[1] == pytest.approx(2.5)


def test_bootstrap_ci_coverage_of_the_mean():
    rng = np.random.default_rng(12345)
    mu, hits, trials = 1.0, 0, 300
    for i in range(trials):
        x = rng.normal(mu, 1.0, size=50)
        low, high = bootstrap_ci(x, "mean", n_boot=500, seed=i)
        hits += low <= mu <= high
    assert 0.90 <= hits / trials <= 0.99


def test_bootstrap_ci_brackets_estimate_and_shrinks_with_confidence():
    x = np.random.default_rng(0).normal(size=40)
    for stat, value in (("mean", x.mean()), ("iqm", iqm(x))):
        low95, high95 = bootstrap_ci(x, stat, n_boot=1000)
        low50, high50 = bootstrap_ci(x, stat, n_boot=1000, confidence=0.5)
        assert low95 < low50 < value < high50 < high95


def test_bootstrap_ci_deterministic():
    x = np.random.default_rng(3).normal(size=30)
    assert bootstrap_ci(x, seed=7) == bootstrap_ci(x, seed=7)
    assert bootstrap_ci(x, "iqm", seed=7) == bootstrap_ci(x, "iqm", seed=7)
    assert bootstrap_ci(x, seed=7) != bootstrap_ci(x, seed=8)


def test_bootstrap_ci_callable_and_degenerate_cases():
    x = np.random.default_rng(4).normal(size=25)
    low, high = bootstrap_ci(x, np.median, n_boot=500)
    assert low < np.median(x) < high
    assert bootstrap_ci(np.full(10, 2.5)) == (2.5, 2.5)
    assert all(math.isnan(v) for v in bootstrap_ci([1.0]))
    assert all(math.isnan(v) for v in bootstrap_ci([]))


@pytest.mark.parametrize(
    "x, kwargs",
    [
        ([1.0, np.nan, 2.0], {}),
        ([1.0, np.inf, 2.0], {}),
        (np.ones((3, 3)), {}),
        ([1.0, 2.0, 3.0], {"statistic": "median"}),
        ([1.0, 2.0, 3.0], {"statistic": lambda v, axis: v}),
        ([1.0, 2.0, 3.0], {"n_boot": 0}),
        ([1.0, 2.0, 3.0], {"confidence": 1.0}),
        ([1.0, 2.0, 3.0], {"confidence": 0.0}),
    ],
)
def test_bootstrap_ci_bad_inputs(x, kwargs):
    with pytest.raises(ValueError):
        bootstrap_ci(x, **kwargs)


def test_paired_difference_known_shift():
    rng = np.random.default_rng(5)
    base = rng.normal(0.0, 10.0, size=60)  # large between-episode spread, shared by a and b
    b = base
    a = base + 0.5 + rng.normal(0.0, 0.05, size=60)
    for stat in ("mean", "iqm"):
        out = paired_difference(a, b, statistic=stat, n_boot=1000)
        assert out["estimate"] == pytest.approx(0.5, abs=0.03)
        low, high = out["ci95"]
        assert low < 0.5 < high
        assert high - low < 0.1  # pairing removes the between-episode spread
        assert out["n"] == 60
    exact = paired_difference(base + 2.0, base, n_boot=200)
    assert exact["estimate"] == pytest.approx(2.0)
    assert exact["ci95"] == pytest.approx((2.0, 2.0))
    assert paired_difference(a, b, seed=1) == paired_difference(a, b, seed=1)


def test_paired_difference_bad_inputs():
    with pytest.raises(ValueError, match="length"):
        paired_difference([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError):
        paired_difference([1.0, np.nan], [1.0, 2.0])


# ------------------------------------------------------------- rare failures, paired means

_N, _L = 256, 5.0                          # episodes per set, termination limit L [m]
_MU, _SIGMA = math.log(0.45), 0.4          # B's completed scores: lognormal, median 0.45 m
_SHIFT, _NOISE, _COST = 0.02, 0.04, 3.0    # A = B * exp(0.02 + 0.04 z); a failure scores 3 m


def _score_sets(rng, reps, p_a, p_b=0.0, cost=_COST):
    """``reps`` synthetic paired sets of 256 episodes and the true mean difference E[a - b].

    Completed scores: b ~ lognormal (median 0.45 m, mean 0.49 m, 99.9 % below 1.6 m; never
    above L in these draws), a = b * exp(0.02 + 0.04 z) (A about 2 % worse on the same
    episode, 0.010 m on average; sd of a - b about 0.02 m). A fails with
    probability ``p_a`` and B with ``p_b``, independently of each other and of the episode;
    a failure scores ``cost``."""
    b_done = rng.lognormal(_MU, _SIGMA, (reps, _N))
    a_done = b_done * np.exp(_SHIFT + _NOISE * rng.standard_normal((reps, _N)))
    a_ok = rng.random((reps, _N)) >= p_a
    b_ok = rng.random((reps, _N)) >= p_b
    a = np.where(a_ok, a_done, cost)
    b = np.where(b_ok, b_done, cost)
    mean_b = math.exp(_MU + _SIGMA**2 / 2)
    true = ((1 - p_a) * mean_b * math.exp(_SHIFT + _NOISE**2 / 2) + p_a * cost
            - (1 - p_b) * mean_b - p_b * cost)
    return a, b, a_ok, b_ok, true


def _coverage(label, p_a, p_b, reps, seed, cost=_COST, n_boot=400):
    """Coverage and mean width [m] of paired_score_difference and of the plain paired bootstrap
    (paired_difference) at nominal 95 %, each interval from ``n_boot`` resamples (400, not the
    default 2,000, to keep the loop short: it leaves the coverage unbiased, the endpoints a
    little noisier)."""
    a, b, a_ok, b_ok, true = _score_sets(np.random.default_rng(seed), reps, p_a, p_b, cost)
    new, plain = np.empty((reps, 2)), np.empty((reps, 2))
    for k in range(reps):
        new[k] = stats.paired_score_difference(a[k], b[k], a_ok[k], b_ok[k], _L,
                                               unseen_failures=True,
                                               n_boot=n_boot, seed=k)["ci95"]
        plain[k] = paired_difference(a[k], b[k], "mean", n_boot=n_boot, seed=k)["ci95"]
    out = {}
    for name, ci in (("new", new), ("plain", plain)):
        out[name] = float(np.mean((ci[:, 0] <= true) & (true <= ci[:, 1])))
        out[name + "_width"] = float(np.mean(ci[:, 1] - ci[:, 0]))
    print(f"{label:<28} reps {reps:5d}  coverage {out['new']:.3f} (plain {out['plain']:.3f})  "
          f"mean width {out['new_width']:.4f} m (plain {out['plain_width']:.4f} m)")
    return out


def test_paired_score_difference_covers_rare_failures():
    """Nominal 95 %, 2,000 sets each, A failing 0.2 % and 0.5 % of episodes at 3 m: the new
    interval covers >= 93 % (measured 100 % and 100 %); the plain paired bootstrap covers
    clearly less (measured 43.5 % and 70 %), as most sets hold no failure or one. Run with
    ``-s`` to print coverage and mean widths."""
    for p_a, seed in ((0.002, 21), (0.005, 22)):
        res = _coverage(f"A fails {100 * p_a:.1f} %", p_a, 0.0, 2000, seed)
        assert res["new"] >= 0.93, res
        assert res["plain"] < 0.80 and res["new"] - res["plain"] >= 0.15, res


def test_paired_score_difference_without_and_with_common_failures():
    """No failures: conservative (measured 100 %) and wider than the plain bootstrap by about
    the allowance for unseen failures, 2 L (1 - 0.025^(1/256)) = 0.143 m (measured 0.141 m
    against 0.005 m). Common failures: near nominal and at most 1.3 times the plain width
    (measured 97.6 %, 96.7 %, 96.2 % at 1.25, 1.16, 1.08 times). A failure rate near the
    k = 0 Clopper–Pearson limit at the worst cost (1.5 % at L): >= 93 % (measured 99.2 %;
    plain 87.4 %). Run with ``-s`` to print coverage and mean widths."""
    allowance = 2 * _L * sps.binomtest(0, _N).proportion_ci(0.95, "exact").high
    none = _coverage("no failures", 0.0, 0.0, 1000, 31)
    assert none["new"] >= 0.93 and none["plain"] >= 0.90, none
    extra = none["new_width"] - none["plain_width"]
    assert 0.8 * allowance <= extra <= 1.05 * allowance, (extra, allowance)
    for label, p_a, p_b, reps, seed in (("A fails 5 %", 0.05, 0.0, 500, 32),
                                        ("A fails 10 %", 0.10, 0.0, 1000, 33),
                                        ("A 20 %, B 10 %", 0.20, 0.10, 500, 34)):
        res = _coverage(label, p_a, p_b, reps, seed)
        assert 0.93 <= res["new"] <= 0.99, res
        assert res["new_width"] <= 1.3 * res["plain_width"], res
    worst = _coverage("A fails 1.5 % at L = 5 m", 0.015, 0.0, 1000, 35, cost=_L)
    assert worst["new"] >= 0.93, worst


def test_paired_score_difference_known_answers():
    n = 20
    ok = np.ones(n, dtype=bool)
    # Constant differences d and no failure: the upper limit is d + (L - d) w with w the
    # phantom's Beta(1, n) weight, i.e. d + (L - d) times the exact binomial upper limit for
    # 0 failures in n; the lower limit mirrors it.
    cp0 = sps.binomtest(0, n).proportion_ci(0.95, "exact").high   # 1 - 0.025^(1/20)
    res = stats.paired_score_difference(np.full(n, 0.3), np.full(n, 0.2), ok, ok, 5.0,
                                        n_boot=100_000, unseen_failures=True)
    d = 0.3 - 0.2
    assert res["estimate"] == pytest.approx(d)
    assert res["ci95"] == pytest.approx((d - (5.0 + d) * cp0, d + (5.0 - d) * cp0), rel=0.01)
    assert res["failure_cost"] == 5.0
    # By default a pair without a failure gets no phantom: the constant difference is all.
    plain = stats.paired_score_difference(np.full(n, 0.3), np.full(n, 0.2), ok, ok, 5.0)
    assert plain["ci95"] == pytest.approx((d, d), abs=1e-12)
    assert plain["failure_cost"] is None and "no phantom" in plain["method"]
    assert (res["a_only_failures"], res["b_only_failures"], res["both_failed"]) == (0, 0, 0)
    # k failures of A alone at cost c, every other score 0: the upper limit is c times the
    # Clopper-Pearson upper limit of k / n (A's weight with the phantom is Beta(k + 1, n - k)).
    for k, c in ((1, 2.0), (3, 2.0), (7, 4.5)):
        a = np.zeros(n)
        a[:k] = c
        a_ok = a == 0
        res = stats.paired_score_difference(a, np.zeros(n), a_ok, ok, 5.0, n_boot=100_000)
        cp = sps.binomtest(k, n).proportion_ci(0.95, "exact")
        assert res["failure_cost"] == c and res["a_only_failures"] == k
        assert res["estimate"] == pytest.approx(c * k / n)
        assert res["ci95"][1] == pytest.approx(c * cp.high, rel=0.01)
        assert res["ci95"][0] <= c * cp.low  # B's phantom failure pulls the lower limit down
    # The cost bound pools every failure seen: in a, in b, and failure_scores.
    a, b = np.full(n, 0.5), np.full(n, 0.4)
    a_ok, b_ok = ok.copy(), ok.copy()
    a[0], a_ok[0] = 1.5, False
    b[1], b_ok[1] = 2.5, False
    a[2], a_ok[2], b[2], b_ok[2] = 0.7, False, 0.9, False
    res = stats.paired_score_difference(a, b, a_ok, b_ok, 5.0, n_boot=500)
    assert res["failure_cost"] == 2.5
    assert (res["a_only_failures"], res["b_only_failures"], res["both_failed"]) == (1, 1, 1)
    more = stats.paired_score_difference(a, b, a_ok, b_ok, 5.0, n_boot=500,
                                         failure_scores=[4.0, 1.0])
    assert more["failure_cost"] == 4.0
    assert more["ci95"][0] < res["ci95"][0] and more["ci95"][1] > res["ci95"][1]
    # The estimate is paired_difference's; fewer than two pairs give no interval.
    plain = paired_difference(a, b, n_boot=200)
    assert res["estimate"] == plain["estimate"] and res["n"] == plain["n"] == n
    one = stats.paired_score_difference([0.2], [0.1], [True], [True], 5.0)
    assert one["estimate"] == pytest.approx(0.1) and all(math.isnan(v) for v in one["ci95"])
    empty = stats.paired_score_difference([], [], [], [], 5.0)
    assert math.isnan(empty["estimate"]) and empty["n"] == 0


def test_paired_score_difference_is_antisymmetric_deterministic_and_tends_to_the_bootstrap():
    rng = np.random.default_rng(40)
    a, b, a_ok, b_ok, _ = _score_sets(rng, 1, 0.03, 0.01)
    a, b, a_ok, b_ok = a[0], b[0], a_ok[0], b_ok[0]
    ab = stats.paired_score_difference(a, b, a_ok, b_ok, _L, n_boot=1000, seed=3)
    ba = stats.paired_score_difference(b, a, b_ok, a_ok, _L, n_boot=1000, seed=3)
    assert ba["estimate"] == pytest.approx(-ab["estimate"])
    assert ba["ci95"] == pytest.approx((-ab["ci95"][1], -ab["ci95"][0]), abs=1e-12)
    assert ab == stats.paired_score_difference(a, b, a_ok, b_ok, _L, n_boot=1000, seed=3)
    assert ab["ci95"] != stats.paired_score_difference(a, b, a_ok, b_ok, _L, n_boot=1000,
                                                       seed=4)["ci95"]
    assert ab["ci95"][0] < ab["estimate"] < ab["ci95"][1]
    # 4,000 pairs with 20 % failures: the phantom weighs ~1/4000, so the interval is the
    # bootstrap of the differences to within a few per cent of its width.
    a, b, a_ok, b_ok, _ = _score_sets(rng, 1, 0.2, 0.0)
    a, b = np.tile(a[0], 16)[:4000], np.tile(b[0], 16)[:4000]
    a_ok, b_ok = np.tile(a_ok[0], 16)[:4000], np.tile(b_ok[0], 16)[:4000]
    new = stats.paired_score_difference(a, b, a_ok, b_ok, _L, n_boot=4000)["ci95"]
    plain = paired_difference(a, b, n_boot=4000)["ci95"]
    width = plain[1] - plain[0]
    np.testing.assert_allclose(new, plain, atol=0.06 * width)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"a": [0.1, 0.2, 0.3]}, "equal length"),
        ({"a": [0.1, np.nan]}, "NaN"),
        ({"a": [[0.1, 0.2]]}, "1-D"),
        ({"a": [0.1, -0.01]}, r"\[0, limit"),
        ({"b": [0.1, 5.5]}, r"\[0, limit"),
        ({"a_success": [True]}, "a_success must match"),
        ({"b_success": [0.5, 1.0]}, "boolean"),
        ({"b_success": ["yes", "no"]}, "boolean"),
        ({"limit": 0.0}, "limit"),
        ({"limit": -5.0}, "limit"),
        ({"limit": float("nan")}, "limit"),
        ({"limit": "five"}, "limit"),
        ({"failure_scores": [6.0]}, "failure_scores"),
        ({"failure_scores": [np.inf]}, "failure_scores"),
        ({"n_boot": 0}, "n_boot"),
        ({"confidence": 1.0}, "confidence"),
    ],
)
def test_paired_score_difference_bad_inputs(kwargs, match):
    args = {"a": [0.1, 0.2], "b": [0.2, 0.1], "a_success": [True, True],
            "b_success": [1, 0], "limit": 5.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        stats.paired_score_difference(**args)


def test_probability_of_improvement_literals():
    assert probability_of_improvement([1, 2, 3], [10, 11]) == 1.0
    assert probability_of_improvement([1, 2, 3], [10, 11], lower_is_better=False) == 0.0
    assert probability_of_improvement([10, 11], [1, 2, 3]) == 0.0
    same = [1.0, 2.0, 3.0, 4.0]
    assert probability_of_improvement(same, same) == 0.5
    assert probability_of_improvement([2.0, 2.0], [2.0, 2.0, 2.0]) == 0.5
    # pairs won (1 = win, 0.5 = tie): a=1 -> 3; a=2 -> 2.5; a=3 -> 1.5; total 7 of 9
    assert probability_of_improvement([1, 2, 3], [2, 3, 4]) == pytest.approx(7 / 9)


def test_probability_of_improvement_matches_mann_whitney():
    rng = np.random.default_rng(6)
    a = rng.integers(0, 10, size=23).astype(float)  # many ties
    b = rng.integers(0, 10, size=17).astype(float)
    u_b_greater = sps.mannwhitneyu(b, a).statistic  # counts b > a, ties 0.5
    assert probability_of_improvement(a, b) == pytest.approx(u_b_greater / (23 * 17))
    u_a_greater = sps.mannwhitneyu(a, b).statistic
    assert probability_of_improvement(a, b, lower_is_better=False) == pytest.approx(
        u_a_greater / (23 * 17)
    )


def test_probability_of_improvement_bad_inputs():
    with pytest.raises(ValueError):
        probability_of_improvement([], [1.0])
    with pytest.raises(ValueError):
        probability_of_improvement([1.0, np.nan], [1.0])
    with pytest.raises(ValueError):
        probability_of_improvement_ci([1.0, 2.0, 3.0], [1.0, 2.0], paired=True)


def test_probability_of_improvement_ci():
    sep = probability_of_improvement_ci([1.0, 2.0, 3.0], [10.0, 11.0, 12.0], n_boot=200)
    assert sep["estimate"] == 1.0
    assert sep["ci95"] == (1.0, 1.0)
    x = np.random.default_rng(7).normal(size=20)
    same = probability_of_improvement_ci(x, x, n_boot=200, paired=True)
    assert same["estimate"] == 0.5
    assert same["ci95"] == pytest.approx((0.5, 0.5))
    rng = np.random.default_rng(8)
    a = rng.normal(0.0, 1.0, size=30)
    b = rng.normal(0.7, 1.0, size=30)
    out = probability_of_improvement_ci(a, b, n_boot=2000, seed=3)
    assert out == probability_of_improvement_ci(a, b, n_boot=2000, seed=3)
    low, high = out["ci95"]
    assert low < out["estimate"] < high
    # same interval, within Monte-Carlo error, as a plain loop over independent resamples
    brute_rng = np.random.default_rng(99)
    brute = [
        probability_of_improvement(
            a[brute_rng.integers(0, 30, 30)], b[brute_rng.integers(0, 30, 30)]
        )
        for _ in range(2000)
    ]
    np.testing.assert_allclose(out["ci95"], np.quantile(brute, [0.025, 0.975]), atol=0.04)
    assert all(math.isnan(v) for v in probability_of_improvement_ci([1.0], [2.0, 3.0])["ci95"])


def test_summarize():
    out = summarize([1.0, 2.0, 3.0, 4.0], n_boot=500)
    assert set(out) == {"mean", "mean_ci95", "iqm", "iqm_ci95", "std", "n"}
    assert out["n"] == 4
    assert out["mean"] == pytest.approx(2.5)
    assert out["iqm"] == pytest.approx(2.5)  # mean of 2, 3
    assert out["std"] == pytest.approx(math.sqrt(5 / 3))  # ddof = 1
    assert isinstance(out["mean_ci95"], list) and len(out["mean_ci95"]) == 2
    assert out["mean_ci95"][0] <= 2.5 <= out["mean_ci95"][1]
    assert out["iqm_ci95"][0] <= 2.5 <= out["iqm_ci95"][1]
    json.dumps(out)
    assert summarize([1.0, 5.0, 2.0], seed=4) == summarize([1.0, 5.0, 2.0], seed=4)


def test_summarize_small_and_bad():
    one = summarize([3.0])
    assert one["mean"] == 3.0 and one["iqm"] == 3.0 and one["n"] == 1
    assert math.isnan(one["std"]) and all(math.isnan(v) for v in one["mean_ci95"])
    empty = summarize([])
    assert empty["n"] == 0 and math.isnan(empty["mean"]) and math.isnan(empty["iqm"])
    with pytest.raises(ValueError):
        summarize([1.0, np.nan])


# --------------------------------------------------------------------------- success, pairs


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (10, 10), (128, 256), (1, 1), (250, 256)])
def test_wilson_interval_by_hand(k, n):
    z = 1.959963984540054
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    lo, hi = stats.wilson_interval(k, n)
    assert lo == pytest.approx(max(0.0, centre - half), abs=1e-12)
    assert hi == pytest.approx(min(1.0, centre + half), abs=1e-12)
    assert 0.0 <= lo <= p <= hi <= 1.0


def test_wilson_interval_matches_scipy_and_rejects_bad_counts():
    from scipy.stats import binomtest

    ci = binomtest(37, 80).proportion_ci(confidence_level=0.95, method="wilson")
    assert stats.wilson_interval(37, 80) == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert all(math.isnan(v) for v in stats.wilson_interval(0, 0))
    for k, n in ((5, 3), (-1, 3)):
        with pytest.raises(ValueError, match="successes"):
            stats.wilson_interval(k, n)


@pytest.mark.parametrize("a_only,b_only,both,neither", [(9, 2, 40, 5), (0, 7, 10, 0),
                                                        (5, 5, 3, 3), (30, 12, 200, 14)])
def test_mcnemar_exact_matches_scipy_binomtest(a_only, b_only, both, neither):
    from scipy.stats import binomtest

    a = np.array([1] * a_only + [0] * b_only + [1] * both + [0] * neither, dtype=bool)
    b = np.array([0] * a_only + [1] * b_only + [1] * both + [0] * neither, dtype=bool)
    perm = np.random.default_rng(0).permutation(a.size)
    res = stats.mcnemar_exact(a[perm], b[perm])
    assert (res["a_only"], res["b_only"]) == (a_only, b_only)
    expected = binomtest(a_only, a_only + b_only, 0.5).pvalue
    assert res["p_value"] == pytest.approx(expected, rel=1e-12)
    assert res["success_diff"] == pytest.approx((a_only - b_only) / a.size)


def test_mcnemar_without_discordant_pairs_and_bad_shapes():
    assert stats.mcnemar_exact([True, False], [True, False])["p_value"] == 1.0
    with pytest.raises(ValueError, match="paired"):
        stats.mcnemar_exact([True], [True, False])


def test_paired_probability_of_improvement_counts_pairs_not_cross_pairs():
    # A beats B on 3 of 4 episodes, one tie... but every a_i beats no b_j across episodes.
    a = np.array([1.0, 2.0, 3.0, 9.0])
    b = np.array([1.5, 2.5, 3.0, 8.0])
    res = stats.paired_probability_of_improvement(a, b, n_boot=500)
    assert res["estimate"] == pytest.approx((1 + 1 + 0.5 + 0) / 4)
    lo, hi = res["ci95"]
    assert 0.0 <= lo <= res["estimate"] <= hi <= 1.0 and res["n"] == 4
    # The unpaired (rliable) statistic differs on the same numbers.
    assert stats.probability_of_improvement(a, b) != pytest.approx(res["estimate"])
    big = np.random.default_rng(1).normal(size=400)
    res = stats.paired_probability_of_improvement(big - 0.1, big, n_boot=200)
    assert res["estimate"] == 1.0  # shifted down on every episode: better on every pair
    with pytest.raises(ValueError, match="paired"):
        stats.paired_probability_of_improvement([1.0, 2.0], [1.0])


def test_performance_profile_counts_only_successes():
    scores = np.array([0.1, 0.2, 0.3, 5.0])
    success = np.array([True, True, False, True])
    prof = stats.performance_profile(scores, success, [0.0, 0.15, 0.3, 10.0])
    np.testing.assert_allclose(prof, [0.0, 0.25, 0.5, 0.75])


def test_performance_profile_equals_rliables_on_negated_scores():
    """rliable's profile is the share of scores above τ (rewards). Negate the cost and score a
    failure -inf (it clears no threshold): P(success and score <= τ) is then rliable's profile
    at the threshold just below -τ (x > nextafter(-τ, -inf) is x >= -τ in floating point),
    exactly, ties included; at thresholds no score equals, at -τ itself."""
    rng = np.random.default_rng(12)
    scores = rng.lognormal(math.log(0.4), 0.6, 300)
    success = rng.random(300) > 0.15
    scores[~success] = rng.uniform(1.0, 5.0, int((~success).sum()))
    grid = np.linspace(0.0, 6.0, 61)
    taus = np.concatenate([grid, scores[:25]])                 # 25 thresholds tied to a score
    rewards = np.where(success, -scores, -np.inf)[:, None]     # (episodes, 1 task)
    ours = stats.performance_profile(scores, success, taus)
    theirs, _ = rly_library.create_performance_profile(
        {"x": rewards}, np.nextafter(-taus, -np.inf), reps=20)
    assert np.array_equal(ours, theirs["x"])
    assert not np.isin(grid, scores).any()
    theirs, _ = rly_library.create_performance_profile({"x": rewards}, -grid, reps=20)
    assert np.array_equal(stats.performance_profile(scores, success, grid), theirs["x"])


def test_run_level_iqm_point_estimate_and_reductions():
    rng = np.random.default_rng(0)
    runs = np.array([0.1, 0.5, 0.2, 0.9, 0.4])[:, None] + rng.normal(0, 0.05, (5, 40))
    res = stats.run_level_iqm(runs, n_boot=500)
    means = runs.mean(axis=1)
    assert res["estimate"] == pytest.approx(sps.trim_mean(means, 0.25))
    lo, hi = res["ci95"]
    assert lo <= res["estimate"] <= hi and res["runs"] == 5 and res["episodes"] == 40
    # One run: the episode bootstrap of its mean.
    one = stats.run_level_iqm(runs[:1], n_boot=2000, seed=3)
    ref = bootstrap_ci(runs[0], "mean", n_boot=2000, seed=3)
    assert one["estimate"] == pytest.approx(runs[0].mean())
    assert one["ci95"] == pytest.approx(ref, abs=0.01)
    # Seed-to-seed spread widens the interval beyond the episode noise of any one run.
    assert hi - lo > 2 * (one["ci95"][1] - one["ci95"][0])
    with pytest.raises(ValueError, match="runs, episodes"):
        stats.run_level_iqm(np.zeros(3))


def _crossed(rng, runs=5, episodes=64, mu=1.0):
    """Synthetic crossed scores: run effect + episode effect shared by every run + noise.
    Every effect is symmetric, so the population IQM over runs of run means is ``mu``."""
    return (mu + rng.normal(0, 0.1, (runs, 1)) + rng.normal(0, 1.0, (1, episodes))
            + rng.normal(0, 0.3, (runs, episodes)))


def _independent_episodes_interval(s, rng, n_boot=400):
    """The old resampling (episodes drawn independently inside each run), for contrast."""
    runs, episodes = s.shape
    r = rng.integers(0, runs, size=(n_boot, runs))
    e = rng.integers(0, episodes, size=(n_boot, runs, episodes))
    values = stats.iqm(s[r[..., None], e].mean(axis=-1), axis=-1)
    return np.quantile(values, [0.025, 0.975])


def test_run_level_iqm_interval_covers_on_crossed_data():
    """Nominal 95 %: the crossed bootstrap covers the true value in ≥ 90 % of 300 synthetic
    sweeps (measured 96 %); resampling episodes per run (the old interval) covers less on the
    same data (measured 75 %)."""
    rng = np.random.default_rng(7)
    trials, crossed, independent = 300, 0, 0
    for k in range(trials):
        s = _crossed(rng)
        lo, hi = stats.run_level_iqm(s, n_boot=400, seed=k)["ci95"]
        crossed += lo <= 1.0 <= hi
        lo, hi = _independent_episodes_interval(s, rng)
        independent += lo <= 1.0 <= hi
    assert crossed / trials >= 0.90, crossed / trials
    assert independent / trials < 0.85, independent / trials


def test_run_level_iqm_matches_rliable_on_run_means():
    """rliable's IQM over runs is trim_mean(run means, 0.25), its interval a stratified bootstrap
    over runs. Ours equals the point estimate exactly; with the episodes held fixed
    (resample_episodes=False) the percentile interval matches within Monte-Carlo error (rliable
    at 5,000 resamples, ours at 20,000); the crossed interval, which also resamples the shared
    episodes, is much wider on data with a strong episode effect."""
    rng = np.random.default_rng(13)
    s = _crossed(rng, runs=10, episodes=64)
    means = s.mean(axis=1)
    # rliable resamples with the global np.random.choice (its random_state is not used there):
    # seed it for a deterministic test and put the global state back afterwards.
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(0)  # noqa: NPY002
    try:
        point, interval = rly_library.get_interval_estimates(
            {"x": means[:, None]}, lambda x: np.array([rly_metrics.aggregate_iqm(x)]),
            reps=5000)
    finally:
        np.random.set_state(state)  # noqa: NPY002
    runs_only = stats.run_level_iqm(s, n_boot=20_000, seed=1, resample_episodes=False)
    assert runs_only["estimate"] == point["x"][0]
    assert stats.run_level_iqm(s, n_boot=10)["estimate"] == point["x"][0]
    lo, hi = interval["x"][:, 0]
    # Monte-Carlo sd of rliable's limits at 5,000 resamples: ~2.5 % of the width.
    np.testing.assert_allclose(runs_only["ci95"], (lo, hi), atol=0.1 * (hi - lo))
    crossed = stats.run_level_iqm(s, n_boot=2000)["ci95"]
    assert crossed[1] - crossed[0] > 2 * (hi - lo)
    one = stats.run_level_iqm(s[:1], resample_episodes=False)
    assert all(math.isnan(v) for v in one["ci95"])


def test_run_level_iqm_difference_covers_and_checks_its_input():
    rng = np.random.default_rng(8)
    hits = 0
    for k in range(200):
        shared = rng.normal(0, 1.0, (1, 48))           # the same episodes for both variants
        a = 1.2 + shared + rng.normal(0, 0.1, (5, 1)) + rng.normal(0, 0.3, (5, 48))
        b = 1.0 + shared + rng.normal(0, 0.1, (4, 1)) + rng.normal(0, 0.3, (4, 48))
        res = stats.run_level_iqm_difference(a, b, n_boot=300, seed=k)
        hits += res["ci95"][0] <= 0.2 <= res["ci95"][1]
    assert hits / 200 >= 0.90
    narrow = stats.run_level_iqm_difference(a, b, n_boot=300, confidence=0.5)
    wide = stats.run_level_iqm_difference(a, b, n_boot=300, confidence=0.99)
    assert wide["ci95"][1] - wide["ci95"][0] > narrow["ci95"][1] - narrow["ci95"][0]
    with pytest.raises(ValueError, match="same episodes"):
        stats.run_level_iqm_difference(a, b[:, :10])


def test_holm_against_statsmodels_formula_by_hand():
    p = [0.01, 0.04, 0.03, 0.005, np.nan]
    # sorted 0.005, 0.01, 0.03, 0.04 (m = 4): ×4, ×3, ×2, ×1 → 0.02, 0.03, 0.06, 0.04 → running
    # max 0.02, 0.03, 0.06, 0.06
    np.testing.assert_allclose(stats.holm(p), [0.03, 0.06, 0.06, 0.02, np.nan])
    assert stats.holm([0.5, 0.9])[1] == 1.0        # capped
    assert np.isnan(stats.holm([np.nan])).all()
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        stats.holm([1.5])
