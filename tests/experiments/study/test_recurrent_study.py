"""The RecurrentPPO study: a tiny one trains, validates through the slot and chooses."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("sb3_contrib")

from agents.sb3_policy import load_sb3  # noqa: E402
from experiments.study import recurrent  # noqa: E402


def test_a_tiny_study_trains_validates_and_chooses(tmp_path):
    result = recurrent.run(tmp_path / "out", tmp_path / "runs", seeds=[0], steps=64, every=32,
                           episodes=2, n_envs=2, n_steps=16, log=lambda s: None)
    assert [r["steps"] for r in result["curves"]["0"]] == [32, 64]
    assert result["chosen"][0]["steps"] in (32, 64)
    assert (tmp_path / "out" / "seed-0" / "eval.csv").read_text().startswith("seed,steps")
    assert json.loads((tmp_path / "out" / "study.json").read_text())["budget"]["n_envs"] == 2
    # The checkpoint flies as a residual on the observer through the slot's sb3: path.
    comp = load_sb3(tmp_path / "runs" / "seed-0" / "step-64" / "model.zip")
    assert (comp.algorithm, comp.base, comp.observation) == ("recurrentppo", "dob", "base")
