"""The basis study: a tiny one runs end to end; the shipped basis is the committed choice."""

from __future__ import annotations

import json
from pathlib import Path

from agents.basis import SHIPPED
from baselines.adaptive import Basis
from experiments.study import basis as study

COMMITTED = Path(__file__).resolve().parents[3] / "results" / "basis" / "study.json"


def test_a_tiny_study_trains_flies_and_chooses(tmp_path):
    result = study.run(tmp_path, seeds=[0, 1], episodes=3, train_episodes=3, iterations=3,
                       log=lambda s: None)
    settings = {r["setting"] for r in result["rows"]}
    assert {"zero", "dob", "dob-imu"} <= settings
    assert result["chosen"]["setting"] in settings and result["chosen"]["setting"].startswith(
        "basis seed=")
    assert {f.get("ablation") for f in result["fits"]} == {None, "state", "state+command"}
    assert len(result["budget"]["wall_s_per_seed"]) == 2 and result["budget"]["iterations"] == 3
    assert (tmp_path / "study.md").read_text().startswith("# Learned basis")
    assert json.loads((tmp_path / "study.json").read_text())["chosen"] == result["chosen"]


def test_the_shipped_basis_is_what_the_committed_study_chose():
    chosen = json.loads(COMMITTED.read_text())["chosen"]
    meta = Basis.load(SHIPPED).meta
    assert (meta["seed"], meta["flight"]["shape_rate"]) == (chosen["seed"],
                                                            chosen["shape_rate"])
