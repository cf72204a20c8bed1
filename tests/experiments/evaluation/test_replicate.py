"""experiments.evaluation.replicate: a difference is a finding only where both streams agree."""

from __future__ import annotations

import json

import pytest

from experiments.evaluation import replicate as rep


@pytest.mark.parametrize(("test", "replication", "want"), [
    ("better", "better", "finding"),
    ("worse", "worse", "finding"),
    ("trade-off", "trade-off", "finding"),
    ("better", "not distinguishable", "not distinguishable"),
    ("not distinguishable", "not distinguishable", "not distinguishable"),
    ("better", "worse", "contradicts"),
    ("worse", "better", "contradicts"),
    ("trade-off", "better", "not distinguishable"),
])
def test_verdict(test, replication, want):
    assert rep.verdict(test, replication) == want


def _folder(tmp_path, name, diff_ci, mean, tracking="worse", safety="not distinguishable"):
    folder = tmp_path / name
    folder.mkdir()
    summary = [{"scenario": "train", "compensator": c, "episodes": 256, "score_3d_mean": m,
                "score_3d_mean_ci95": [m - 0.05, m + 0.05]} for c, m in mean.items()]
    summary.append({"scenario": "paper-wind", "compensator": "zero", "episodes": 1,
                    "score_3d_mean": 1.0, "score_3d_mean_ci95": [None, None]})
    paired = [{"scenario": "train", "compensator": "ppo", "against": "zero", "pairs": 256,
               "holm": True, "score_3d_diff_mean": sum(diff_ci) / 2,
               "score_3d_diff_mean_ci95": diff_ci, "success_rate_diff": 0.0,
               "success_rate_diff_ci95": [-0.0148, 0.0148], "tracking_diff_mean": 0.003,
               "tracking_diff_mean_ci95": [0.001, 0.005], "safety_verdict": safety,
               "tracking_verdict": tracking, "verdict": tracking}]
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "paired.json").write_text(json.dumps(paired))
    return folder


def test_replicate_writes_the_verdicts_per_part_and_the_scores(tmp_path, capsys):
    a = _folder(tmp_path, "test", [-0.4, -0.2], {"zero": 1.0, "ppo": 0.7})
    b = _folder(tmp_path, "rep", [-0.35, 0.1], {"zero": 1.02, "ppo": 0.9})
    out = tmp_path / "out"
    assert rep.main([str(a), str(b), "--out", str(out)]) == 0
    result = json.loads((out / "replication.json").read_text())
    one = {"finding": 1, "not distinguishable": 0, "contradicts": 0}
    none = {"finding": 0, "not distinguishable": 1, "contradicts": 0}
    assert result["verdicts"] == {"safety": none, "tracking": one, "verdict": one,
                                  "summary": none}
    inside = {s["compensator"]: s["inside"] for s in result["scores"]}
    assert inside == {"zero": True, "ppo": False}      # 0.9 is outside [0.65, 0.75]
    text = (out / "replication.md").read_text()
    assert "tracking: 1 findings, 0 not distinguishable, 0 contradicting" in text
    assert "safety: 0 findings, 1 not distinguishable" in text
    assert "| train | ppo − zero | yes | +0.0 [-1.5, +1.5] / +0.0 [-1.5, +1.5] | " in text
    assert "| **worse** | **worse** | better / not distinguishable |" in text
    assert "1 of 2 mean scores" in text and "| train | ppo | " in text
    assert "tracking: 1 findings" in capsys.readouterr().out


def test_opposite_words_contradict(tmp_path):
    a = _folder(tmp_path, "test", [-0.4, -0.2], {"zero": 1.0}, tracking="better")
    b = _folder(tmp_path, "rep", [-0.4, -0.2], {"zero": 1.0}, tracking="worse")
    result = rep.replicate(a, b)
    assert result["verdicts"]["tracking"]["contradicts"] == 1


def test_replicate_refuses_mismatched_or_missing_sets(tmp_path, capsys):
    a = _folder(tmp_path, "test", [-0.4, -0.2], {"zero": 1.0, "fuzzy": 0.7})
    b = _folder(tmp_path, "rep", [-0.4, -0.2], {"zero": 1.0})
    assert rep.main([str(a), str(b), "--out", str(tmp_path / "o")]) == 2
    assert "different contenders" in capsys.readouterr().err
    assert rep.main([str(a), str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "not found" in capsys.readouterr().err
