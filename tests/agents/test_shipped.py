"""The shipped policy: small, weights-only, made by the documented config, better than fuzzy."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.policy import WEIGHTS_FORMAT, PPOCompensator
from experiments import stats
from experiments.compensators import make_compensator, shipped_policy
from experiments.evaluate import rollout

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = shipped_policy()
SEEDS = list(range(1_000_000, 1_000_032))  # the compare command's held-out seeds


def test_shipped_policy_is_small_and_weights_only():
    assert SHIPPED.exists(), f"{SHIPPED} missing"
    size = SHIPPED.stat().st_size + SHIPPED.with_suffix(".json").stat().st_size
    assert size < 5 * 2**20
    config = json.loads(SHIPPED.with_suffix(".json").read_text())
    assert config["format"] == WEIGHTS_FORMAT
    comp = PPOCompensator.load(SHIPPED)
    assert comp.observation == "full" and comp.obs_dim == 24
    out = comp(np.zeros((3, 24), dtype=np.float32))
    assert out.shape == (3, 4) and out.dtype == np.float32 and np.all(np.abs(out) <= 1)


def test_shipped_policy_was_made_by_the_documented_config():
    documented = tomllib.loads((ROOT / "experiments/configs/ppo_shipped.toml").read_text())["train"]
    meta = json.loads(SHIPPED.with_suffix(".json").read_text())["meta"]
    for key, value in documented.items():
        assert meta["config"][key] == value, key
    assert meta["steps"] >= documented["total_timesteps"]


def _rmse(comp, scenario, seeds):
    roll = rollout(comp, scenario, seeds)
    return roll.metrics(t_skip=2.0)["rmse_3d"], roll.failed


@pytest.mark.parametrize("scenario", ["train", "paper-wind"])
def test_shipped_policy_beats_the_fuzzy_compensator(scenario):
    """Lower 3-D RMSE (IQM of paired differences, 95% CI below zero) and no more failures."""
    seeds = SEEDS if scenario == "train" else SEEDS[:1]
    ppo, ppo_failed = _rmse(make_compensator("ppo"), scenario, seeds)
    fuzzy, fuzzy_failed = _rmse(make_compensator("fuzzy"), scenario, seeds)
    assert ppo_failed.sum() <= fuzzy_failed.sum()
    ok = np.isfinite(ppo) & np.isfinite(fuzzy)
    diff = stats.paired_difference(ppo[ok], fuzzy[ok], "iqm", n_boot=2000, seed=0)
    if ok.sum() > 1:
        assert diff["ci95"][1] < 0.0, diff
    else:  # paper-wind is deterministic: one episode, no interval
        assert diff["estimate"] < 0.0, diff
