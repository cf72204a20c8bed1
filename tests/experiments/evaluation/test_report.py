"""The report's opening answer: generated from the numbers, with the verdicts they support."""

from __future__ import annotations

from experiments.evaluation.report import headline, paired_rows


def _rec(scen, comp, mean, n=256):
    return {"scenario": scen, "compensator": comp, "episodes": n, "score_3d_mean": mean,
            "success_rate": 1.0}


def _pair(scen, a, b, d, lo, hi, success=0.0, p_holm=1.0, word=None):
    word = word or ("better" if hi < 0 else "worse" if lo > 0 else "not distinguishable")
    return {"scenario": scen, "compensator": a, "against": b, "tracking_diff_mean": d,
            "tracking_diff_mean_ci95": [lo, hi], "success_rate_diff": success,
            "mcnemar_p_holm": p_holm, "safety_verdict": "not distinguishable",
            "tracking_verdict": word, "verdict": word}


def test_the_headline_answers_who_wins_where_and_with_what_certainty():
    records = [_rec("a", "zero", 1.0), _rec("a", "fuzzy", 0.5), _rec("a", "ppo", 0.3),
               _rec("b", "zero", 1.0), _rec("b", "fuzzy", 0.4), _rec("b", "ppo", 0.6),
               _rec("c", "zero", 1.0), _rec("c", "fuzzy", 0.5), _rec("c", "ppo", 0.52),
               _rec("paper-nominal", "zero", 1.0, n=1), _rec("paper-nominal", "ppo", 0.1, n=1)]
    paired = [_pair("a", "ppo", "fuzzy", -0.2, -0.3, -0.1),
              _pair("b", "fuzzy", "ppo", -0.2, -0.3, -0.1),  # stored the other way round
              _pair("c", "ppo", "fuzzy", 0.02, -0.01, 0.05),
              _pair("b", "ppo", "zero", -0.4, -0.5, -0.3, success=-0.05, p_holm=0.001),
              _pair("c", "ppo", "zero", -0.5, -0.6, -0.4, success=-0.01, p_holm=0.4)]
    [text] = headline(records, paired)
    assert text.startswith("On the 3 randomised families")  # the single episode is left out
    assert "goes to fuzzy on 2 (b, c) and PPO on 1 (a)" in text
    assert ("better on a (vs fuzzy: +0.0 pp success, -0.200 m [-0.300, -0.100] tracking; "
            "safety not distinguishable, tracking better)") in text
    # the mirror: signs and words flipped
    assert "worse on b (vs fuzzy: -0.0 pp success, +0.200 m [+0.100, +0.300] tracking; " \
        "safety not distinguishable, tracking worse)" in text
    assert "not distinguishable on c" in text
    assert "less often than bare IBS (Holm-adjusted exact McNemar p < 0.05) on b (-5.0 pp)." \
        in text


def test_a_trade_off_is_reported_in_those_words():
    records = [_rec("a", "zero", 1.0), _rec("a", "ppo", 0.3)]
    paired = [_pair("a", "ppo", "zero", 0.01, 0.005, 0.015, success=0.05, word="trade-off")]
    [text] = headline(records, paired)
    assert "trade-off on a" in text


def test_success_differences_print_in_percentage_points_and_unadjusted_pairs_say_so():
    row = {**_pair("a", "ppo", "zero", -0.1, -0.2, 0.0, success=-0.023), "pairs": 256,
           "unreliable": False, "score_3d_diff_mean": -0.1, "score_3d_diff_mean_ci95": [-1, 0],
           "probability_of_improvement": 0.5, "success_rate_diff_ci95": [-0.04, -0.01],
           "mcnemar_p": 0.03, "both_completed": 250, "tracking_diff_iqm": 0.0,
           "tracking_p": 0.2, "tracking_p_holm": None, "holm": False,
           "both_completed_unreliable": False}
    cells = paired_rows([row])[0]
    assert "-2.3 pp" in cells and "[-4.0, -1.0]" in cells
    assert "0.03 (unadj.)" in cells and "0.20 (unadj.)" in cells
