"""``quadfibs tune-fuzzy``: a tiny study writes gains that `fuzzy-tuned` then loads."""

from __future__ import annotations

import json

import pytest

from experiments.cli import EXIT_USAGE, main


def test_tiny_study_writes_gains_no_worse_than_the_default(tmp_path, monkeypatch):
    out = tmp_path / "fuzzy_tuned.json"
    assert main(["tune-fuzzy", "--budget-s", "60", "--max-trials", "6", "--episodes", "2",
                 "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["study"]["trials"] == 6 and result["study"]["sampler"].startswith("optuna")
    # The first trial is the hand-tuned default, so the best can only be as good or better.
    assert result["best_score_3d_mean"] <= result["default_score_3d_mean"]
    assert out.with_suffix(".trials.csv").read_text().count("\n") == 7
    from experiments import tune_fuzzy
    from experiments.compensators import make_compensator

    monkeypatch.setattr(tune_fuzzy, "TUNED", out)
    monkeypatch.setattr(tune_fuzzy.load_tuned, "__defaults__", (out,))
    comp = make_compensator("fuzzy-tuned")
    assert comp.name == "fuzzy-tuned" and list(comp.gains.g1) == result["gains"]["g1"]
    # Its score on the same validation episodes is the study's best.
    score = tune_fuzzy.objective_score(comp.gains, tune_fuzzy.TuneConfig(episodes=2))
    assert score == pytest.approx(result["best_score_3d_mean"], rel=1e-12)


def test_bad_budget_exits_2(tmp_path, capsys):
    assert main(["tune-fuzzy", "--budget-s", "0", "--out", str(tmp_path / "x.json")]) == EXIT_USAGE
    assert "budget" in capsys.readouterr().err


def test_the_shipped_tuned_gains_load_and_evaluate(tmp_path):
    from baselines.fuzzy import RETUNED_FUZZY_GAINS
    from experiments.tune_fuzzy import TUNED, load_tuned

    result = json.loads(TUNED.read_text())
    assert result["study"]["trials"] > 100 and result["study"]["scenario"] == "train"
    assert result["study"]["validation_seeds"][0] == 2_000_000  # never the test stream
    assert result["best_score_3d_mean"] < result["default_score_3d_mean"]
    assert load_tuned() != RETUNED_FUZZY_GAINS
    assert main(["evaluate", "--compensator", "fuzzy-tuned", "--scenario", "hover",
                 "--episodes", "1", "--out", str(tmp_path / "ev")]) == 0
    rec = json.loads((tmp_path / "ev" / "summary.json").read_text())[0]
    assert rec["compensator"] == "fuzzy-tuned"
