"""The shipped policy: small, weights-only, made by the documented config, chosen on validation
seeds (behaviour); what it does and does not beat, on the failure-aware score — the README's
claims, in the ``results`` tier (``python -m pytest -m results``): a better policy changes
the claim and its test together."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.policy import WEIGHTS_FORMAT, PPOCompensator
from experiments import stats
from experiments.compensators import make_compensator, shipped_policy
from quad_env.rollout import rollout
from quad_env.seeds import TEST_SEED, VALIDATION_SEED

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = shipped_policy()
SEEDS = list(range(TEST_SEED, TEST_SEED + 64))  # test seeds, never seen in selection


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


def test_shipped_policy_was_made_by_the_documented_config_and_chosen_on_validation():
    documented = tomllib.loads((ROOT / "experiments/configs/ppo_shipped.toml").read_text())["train"]
    meta = json.loads(SHIPPED.with_suffix(".json").read_text())["meta"]
    for key, value in documented.items():
        assert meta["config"][key] == value, key
    assert meta["trained_steps"] >= documented["total_timesteps"]
    assert 0 < meta["steps"] <= meta["trained_steps"]
    assert f"validation episodes (seeds {VALIDATION_SEED}" in meta["selected_by"]
    manifest = json.loads((ROOT / "agents/shipped/manifest.json").read_text())
    assert manifest["shipped"]["steps"] == meta["steps"]


def _scores(comp, scenario, seeds):
    roll = rollout(comp, scenario, seeds)
    return roll.score(2.0), roll.completed


@pytest.mark.results
@pytest.mark.parametrize("scenario,margin", [("eval-heavy", 0.2), ("paper-wind", 0.02)])
def test_shipped_policy_beats_the_fuzzy_compensator(scenario, margin):
    """Failure-aware score, mean paired difference: the whole interval below −margin [m].

    Measured (README): −0.27 m on eval-heavy (256 test seeds, interval ±0.004 m) — the margin
    leaves room for a harmless change of the random stream — and −0.047 m on the
    deterministic paper-wind run.
    """
    seeds = SEEDS if scenario.startswith("eval") else SEEDS[:1]
    ppo, ppo_ok = _scores(make_compensator("ppo"), scenario, seeds)
    fuzzy, fuzzy_ok = _scores(make_compensator("fuzzy"), scenario, seeds)
    diff = stats.paired_difference(ppo, fuzzy, "mean", n_boot=2000, seed=0)
    if len(seeds) > 1:
        assert diff["ci95"][1] < -margin, diff
        assert ppo_ok.sum() >= fuzzy_ok.sum()
    else:  # paper-wind is deterministic: one episode, no interval
        assert diff["estimate"] < -margin, diff


@pytest.mark.results
def test_shipped_policy_wins_most_train_episodes_but_fails_some_that_fuzzy_completes():
    """What the README reports on `train`: PPO scores better on most paired episodes, yet it
    tilts out of a few that fuzzy and bare IBS complete (256 test seeds: 3 of 256)."""
    ppo, ppo_ok = _scores(make_compensator("ppo"), "train", SEEDS)
    fuzzy, fuzzy_ok = _scores(make_compensator("fuzzy"), "train", SEEDS)
    poi = stats.paired_probability_of_improvement(ppo, fuzzy, n_boot=2000)
    assert poi["ci95"][0] > 0.8, poi
    assert fuzzy_ok.all()
    # The README's claim, both halves: a few failures (not many) where fuzzy has none.
    assert 0.9 <= ppo_ok.mean() < 1.0
