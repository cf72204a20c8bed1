"""The two-part verdict: its intervals against independent references and by their coverage,
its words by their rules, and one clear error for bad input."""

import math

import numpy as np
import pytest
from rliable import library as rly_library
from rliable import metrics as rly_metrics
from scipy import stats as sps

from experiments.evaluation import coverage, stats, verdict
from experiments.evaluation.verdict import BETTER, OPEN, TRADE_OFF, WORSE


def _newcombe_by_hand(a_only, b_only, both, neither):
    """Newcombe (1998) method 10 from scipy's Wilson limits, written out step by step."""
    n = a_only + b_only + both + neither
    p1, p2 = (both + a_only) / n, (both + b_only) / n
    ci1 = sps.binomtest(both + a_only, n).proportion_ci(0.95, "wilson")
    ci2 = sps.binomtest(both + b_only, n).proportion_ci(0.95, "wilson")
    rows = (both + a_only, b_only + neither)
    cols = (both + b_only, a_only + neither)
    cross = both * neither - a_only * b_only
    if 0 in rows or 0 in cols:
        phi = 0.0
    elif cross > n / 2:
        phi = (cross - n / 2) / math.sqrt(rows[0] * rows[1] * cols[0] * cols[1])
    elif cross >= 0:
        phi = 0.0
    else:
        phi = cross / math.sqrt(rows[0] * rows[1] * cols[0] * cols[1])
    dl1, du1 = p1 - ci1.low, ci1.high - p1
    dl2, du2 = p2 - ci2.low, ci2.high - p2
    return (p1 - p2 - math.sqrt(dl1**2 + du2**2 - 2 * phi * dl1 * du2),
            p1 - p2 + math.sqrt(dl2**2 + du1**2 - 2 * phi * dl2 * du1))


@pytest.mark.parametrize("table", [(1, 7, 1, 12), (6, 16, 59, 80), (12, 2, 36, 0),
                                   (10, 6, 230, 10), (0, 0, 256, 0), (3, 0, 253, 0),
                                   (0, 29, 220, 7)])
def test_newcombe_interval_equals_an_independent_build_from_scipys_wilson(table):
    np.testing.assert_allclose(stats.newcombe_paired_interval(*table), _newcombe_by_hand(*table),
                               rtol=0, atol=1e-12)


def test_the_safety_part_reads_only_the_discordant_pairs():
    a = np.array([True] * 240 + [True] * 10 + [False] * 6)
    b = np.array([True] * 240 + [False] * 10 + [True] * 6)
    s = stats.paired_success_difference(a, b)
    assert (s["a_only"], s["b_only"], s["both"], s["neither"]) == (10, 6, 240, 0)
    assert s["estimate"] == 4 / 256
    assert s["p_value"] == pytest.approx(sps.binomtest(6, 16).pvalue)
    assert s["ci95"][0] < s["estimate"] < s["ci95"][1]


def test_the_tracking_part_is_over_the_pairs_both_completed():
    rng = np.random.default_rng(3)
    b = rng.lognormal(-0.8, 0.4, 300)
    a = b + 0.004 + 0.002 * rng.standard_normal(300)
    a_ok = np.ones(300, bool)
    a_ok[:20] = False
    a = np.where(a_ok, a, 4.0)  # failed episodes' scores must not enter
    t = stats.paired_tracking_difference(a, b, a_ok, np.ones(300, bool), n_boot=1000)
    d = (a - b)[a_ok]
    assert t["n"] == 280 and t["estimate"] == pytest.approx(d.mean(), rel=1e-12)
    assert t["p_value"] == pytest.approx(sps.ttest_1samp(d, 0).pvalue)
    assert t["ci95"][0] < 0.004 < t["ci95"][1]
    assert t["iqm"] == pytest.approx(sps.trim_mean(d, 0.25))


def test_the_tracking_iqm_interval_matches_rliable():
    """rliable's stratified bootstrap of the IQM on one task, the pairs as its runs, is our
    percentile interval of the IQM of the differences (Monte-Carlo sd ~2.5 % of the width)."""
    rng = np.random.default_rng(5)
    d = 0.003 + 0.01 * rng.standard_t(4, 256)
    ok = np.ones(256, bool)
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(0)  # noqa: NPY002
    try:
        point, interval = rly_library.get_interval_estimates(
            {"x": d[:, None]}, lambda x: np.array([rly_metrics.aggregate_iqm(x)]), reps=5000)
    finally:
        np.random.set_state(state)  # noqa: NPY002
    t = stats.paired_tracking_difference(d, np.zeros(256), ok, ok, n_boot=20_000, seed=1)
    assert t["iqm"] == pytest.approx(point["x"][0], rel=1e-12)
    lo, hi = interval["x"][:, 0]
    np.testing.assert_allclose(t["iqm_ci95"], (lo, hi), atol=0.1 * (hi - lo))


@pytest.mark.parametrize(("row", "p_a", "p_b"),
                         [(i, *rates) for i, rates in enumerate(coverage.RATES)])
def test_each_part_covers_at_nominal_95(row, p_a, p_b):
    """600 synthetic sets per row of docs/evaluation.md's table (which uses 2,000, the same
    seeds): each part covers >= 92 % (93 % less about one Monte-Carlo sd at 600 sets), both at
    once >= 87 % (two parts at 95 % give about 90 %)."""
    c = coverage.coverage(p_a, p_b, reps=600, seed=40 + row)
    assert c["safety"] >= 0.92 and c["tracking"] >= 0.92, c
    assert c["joint"] >= 0.87, c
    if p_a == 0.002:
        # The summary adds no phantom where the pair shows no failure, so on the ~60 % of
        # sets where A's rare failures do not show it misses them: safety is where they count.
        assert c["summary"] < 0.8, c


def test_the_summary_interval_is_never_wider_than_the_family_wide_phantom():
    """With the pair's own failure cost, or none without a failure in the pair, the summary's
    interval lies inside the one a family-wide cost gave, resample by resample (same seed)."""
    sets = coverage.synthetic_sets(np.random.default_rng(9), 40, 0.01, 0.0)
    for k in range(40):
        a, b, a_ok, b_ok = sets.a[k], sets.b[k], sets.a_ok[k], sets.b_ok[k]
        new = stats.paired_score_difference(a, b, a_ok, b_ok, coverage.LIMIT, n_boot=300,
                                            seed=k)["ci95"]
        old = stats.paired_score_difference(a, b, a_ok, b_ok, coverage.LIMIT, n_boot=300,
                                            seed=k, failure_scores=[4.9],
                                            unseen_failures=True)["ci95"]
        assert old[0] <= new[0] <= new[1] <= old[1]


@pytest.mark.parametrize(("safety", "tracking", "ci", "want"), [
    (BETTER, OPEN, (0.01, 0.05), BETTER),
    (BETTER, BETTER, (0.01, 0.05), BETTER),
    (OPEN, BETTER, (-0.0148, 0.0148), BETTER),     # safety non-inferior within 1.5 points
    (OPEN, BETTER, (-0.021, 0.021), OPEN),         # not shown non-inferior
    (BETTER, WORSE, (0.01, 0.05), TRADE_OFF),
    (WORSE, BETTER, (-0.05, -0.01), TRADE_OFF),
    (OPEN, WORSE, (-0.0148, 0.0148), WORSE),
    (OPEN, WORSE, (-0.021, 0.021), OPEN),
    (WORSE, OPEN, (-0.05, -0.01), WORSE),
    (OPEN, OPEN, (-0.01, 0.01), OPEN),
])
def test_the_joint_word_and_its_mirror(safety, tracking, ci, want):
    assert verdict.joint_word(safety, tracking, ci) == want
    flip = {BETTER: WORSE, WORSE: BETTER}
    assert verdict.joint_word(flip.get(safety, safety), flip.get(tracking, tracking),
                              (-ci[1], -ci[0])) == flip.get(want, want)


def test_part_words_need_p_below_alpha_and_take_the_sign():
    assert verdict.part_word(0.02, 0.01, higher_is_better=True) == BETTER
    assert verdict.part_word(0.02, 0.01, higher_is_better=False) == WORSE
    assert verdict.part_word(0.02, 0.05, higher_is_better=False) == OPEN
    assert verdict.part_word(float("nan"), 0.0, higher_is_better=False) == OPEN


def test_holm_runs_within_the_claims_family_only():
    def rec(scen, a, b, p):
        return {"scenario": scen, "compensator": a, "against": b, "success_rate_diff": 0.0,
                "success_rate_diff_ci95": [-0.01, 0.01], "mcnemar_p": 1.0,
                "tracking_diff_mean": -0.01, "tracking_p": p}

    paired = [rec("train", "ppo", "dob", 0.02), rec("train", "ppo-asym", "dob-imu", 0.02),
              rec("train", "dob", "zero", 0.02), rec("beyond-authority", "ppo", "zero", 0.02),
              rec("paper-nominal", "ppo", "zero", 0.02)]
    verdict.judge(paired, {"train": True, "beyond-authority": True, "paper-nominal": False})
    assert [r["holm"] for r in paired] == [True, True, False, False, False]
    assert [r["tracking_p_holm"] for r in paired] == [0.04, 0.04, None, None, None]
    assert all(r["tracking_verdict"] == BETTER for r in paired)  # 0.04 and 0.02 < 0.05
    verdict.judge(paired[:2] + [rec("eval-heavy", "ppo", "fuzzy", 0.02)],
                  {"train": True, "eval-heavy": True})
    assert paired[0]["tracking_p_holm"] == pytest.approx(0.06)
    assert paired[0]["tracking_verdict"] == OPEN


@pytest.mark.parametrize(("call", "match"), [
    (lambda: stats.paired_success_difference([True, False], [True]), "equal length"),
    (lambda: stats.paired_success_difference([0.5, 1.0], [1, 1]), "boolean success flags"),
    (lambda: stats.paired_success_difference([], []), "empty"),
    (lambda: stats.paired_tracking_difference([0.1, np.nan], [0.1, 0.2], [1, 1], [1, 1]),
     "NaN or inf"),
    (lambda: stats.paired_tracking_difference([0.1, 0.2], [0.1, 0.2], [1, 1, 1], [1, 1, 1]),
     "match the scores' length"),
    (lambda: verdict.check_margin(1.5), r"margin must be .* in \[0, 1\]"),
    (lambda: verdict.check_margin(float("nan")), r"margin must be .* in \[0, 1\]"),
    (lambda: verdict.check_margin("x"), r"margin must be .* in \[0, 1\]"),
    (lambda: verdict.joint_word(BETTER, OPEN, (0, 0), margin=-0.1), "margin must be"),
])
def test_bad_input_gets_one_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()
