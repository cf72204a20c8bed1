"""Every README table is regenerated from the committed result files (results/compare/, the
test stream, and results/compare-replication/, the replication stream) and must match; every
verdict a sentence of the README or docs/results.md states (its tag) must hold on both."""

import json
from pathlib import Path

import pytest

from experiments.evaluation import claims

ROOT = Path(__file__).resolve().parents[1]


def _summary(scenario, name, score, success):
    return {"scenario": scenario, "compensator": name, "score_3d_mean": score,
            "success_rate": success}


def _pair(scenario, a, b, tracking="better", safety="not distinguishable", joint=None):
    return {"scenario": scenario, "compensator": a, "against": b,
            "success_rate_diff": 0.0, "success_rate_diff_ci95": [-0.0148, 0.0148],
            "tracking_diff_mean": -0.0051, "tracking_diff_mean_ci95": [-0.0072, -0.0030],
            "safety_verdict": safety, "tracking_verdict": tracking,
            "verdict": joint or tracking}


def test_the_scores_table_marks_the_lowest_and_states_success():
    table = claims.scores_table([_summary("train", "zero", 1.2, 1.0),
                                 _summary("train", "dob", 0.7, 0.99609375)], ["train"])
    assert table.splitlines()[2] == "| `train` | 1.200 (100.0 %) | **0.700** (99.6 %) |"


def test_a_word_is_bold_only_when_both_streams_agree_on_a_finding():
    better = _pair("train", "ppo-dob", "dob")
    open_ = _pair("train", "ppo-dob", "dob", tracking="not distinguishable")
    assert claims.both_streams(better, better, "tracking_verdict") == "**better**"
    assert claims.both_streams(better, open_, "tracking_verdict") == \
        "better / not distinguishable"
    assert claims.both_streams(open_, open_, "tracking_verdict") == "not distinguishable"
    table = claims.learned_table([better], [open_], [("ppo-dob", "dob")], ["train"])
    assert ("| `train` | `ppo-dob` − `dob` | +0.0 [-1.5, +1.5] / +0.0 [-1.5, +1.5] | "
            "not distinguishable | -5.1 [-7.2, -3.0] / -5.1 [-7.2, -3.0] | better / not "
            "distinguishable |") in table


def _streams(tmp_path, test, repl):
    for name, recs in (("t", test), ("r", repl)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "paired.json").write_text(json.dumps(recs))
    return tmp_path / "t", tmp_path / "r"


def test_a_prose_claim_is_checked_against_both_streams_and_its_mirror(tmp_path):
    t, r = _streams(tmp_path, [_pair("eval-heavy", "ppo-asym", "dob-imu", "worse")],
                    [_pair("eval-heavy", "ppo-asym", "dob-imu", "worse")])
    ok = "<!-- verdict: eval-heavy ppo-asym dob-imu tracking=worse -->"
    mirrored = "<!-- verdict: eval-heavy dob-imu ppo-asym tracking=better -->"
    wrong = "<!-- verdict: eval-heavy ppo-asym dob-imu tracking=better -->"
    assert claims.wrong_claims(ok + mirrored, t, r) == []
    [bad] = claims.wrong_claims(wrong, t, r)
    assert "test: worse, replication: worse" in bad
    (tmp_path / "x").mkdir()
    t2, r2 = _streams(tmp_path / "x", [_pair("a", "ppo", "zero")],
                      [_pair("a", "ppo", "zero", "not distinguishable")])
    assert claims.wrong_claims("<!-- verdict: a ppo zero tracking=better -->", t2, r2) != []
    assert claims.wrong_claims("<!-- verdict: a ppo zero safety=not distinguishable -->",
                               t2, r2) == []


def test_the_readme_tables_equal_the_committed_result_files():
    readme = (ROOT / "README.md").read_text()
    names = [m["name"] for m in claims.BLOCK.finditer(readme)]
    assert {"scores", "learned"} <= set(names), names
    assert claims.differences(readme, ROOT / claims.TEST, ROOT / claims.REPLICATION) == [], (
        "regenerate: python -m experiments.evaluation.claims README.md --write")


@pytest.mark.parametrize("page", ["README.md", "docs/results.md"])
def test_every_stated_verdict_holds_on_both_streams(page):
    text = (ROOT / page).read_text()
    assert claims.CLAIM.search(text), f"{page} states no tagged verdict"
    assert claims.wrong_claims(text, ROOT / claims.TEST, ROOT / claims.REPLICATION) == []


def test_an_unknown_table_is_named():
    with pytest.raises(ValueError, match="unknown claims table 'nope'"):
        claims.render("<!-- claims:nope -->\nx\n<!-- /claims -->")
