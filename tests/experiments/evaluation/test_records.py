"""Paired records: both parts of the verdict, and the failure-aware mean as a summary."""

import numpy as np

from baselines import ZeroCompensator
from baselines.dob import default_observer
from experiments.evaluation import stats
from experiments.evaluation.records import T_SKIP, paired_records
from quad_env.runs.rollout import rollout_many


def _pair(scenario, seeds):
    rolls = rollout_many({"zero": ZeroCompensator(), "dob": default_observer()}, scenario, seeds)
    (rec,) = paired_records({(scenario, n): r for n, r in rolls.items()}, n_boot=500)
    assert (rec["compensator"], rec["against"]) == ("dob", "zero")
    return rec, rolls["dob"], rolls["zero"]


def test_without_a_failure_in_the_pair_the_mean_interval_has_no_phantom_and_is_narrower():
    rec, a, b = _pair("train", range(2_000_000, 2_000_008))
    assert a.completed.all() and b.completed.all()
    sa, sb = a.score(T_SKIP), b.score(T_SKIP)
    with_phantom = stats.paired_score_difference(sa, sb, a.completed, b.completed,
                                                 a.error_limit, n_boot=500,
                                                 unseen_failures=True)
    plain = stats.paired_difference(sa, sb, "mean", n_boot=500)
    assert rec["score_3d_diff_mean"] == plain["estimate"]
    lo, hi = rec["score_3d_diff_mean_ci95"]
    old_lo, old_hi = with_phantom["ci95"]
    assert old_lo < lo < hi < old_hi  # never wider than the phantom interval of one seed
    # The Bayesian bootstrap of the differences: about as wide as the ordinary one.
    assert 0.7 < (hi - lo) / (plain["ci95"][1] - plain["ci95"][0]) < 1.4
    iqm = stats.paired_difference(sa, sb, "iqm", n_boot=500)
    assert rec["score_3d_diff_iqm_ci95"] == list(iqm["ci95"])


def test_the_record_carries_both_parts_on_the_same_episodes():
    rec, a, b = _pair("train", range(2_000_000, 2_000_012))
    both = a.completed & b.completed
    ra, rb = a.metrics(T_SKIP)["rmse_3d"][both], b.metrics(T_SKIP)["rmse_3d"][both]
    assert rec["both_completed"] == int(both.sum())
    np.testing.assert_allclose(rec["tracking_diff_mean"], (ra - rb).mean(), rtol=1e-12)
    safety = stats.paired_success_difference(a.completed, b.completed)
    assert rec["success_rate_diff_ci95"] == list(safety["ci95"])
    assert rec["mcnemar_p"] == safety["p_value"]
    # zero and dob are both hand-designed: outside the claims family, judged unadjusted.
    assert rec["holm"] is False and rec["mcnemar_p_holm"] is None
    assert rec["tracking_p_holm"] is None
    assert rec["tracking_verdict"] == ("better" if rec["tracking_p"] < 0.05 else
                                       "not distinguishable")
