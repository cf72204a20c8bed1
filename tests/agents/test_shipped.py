"""The shipped policies: small, weights-only, made by their documented configs, chosen on
validation seeds (behaviour); and, in the ``results`` tier (``python -m pytest -m results``),
the committed result sets that every README number is made from are what the shipped
contenders fly today, episode by episode."""

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.policy import WEIGHTS_FORMAT, PPOCompensator
from experiments.compensators import DEFAULT_CONTENDERS, make_compensator, shipped_policy
from quad_env.envs.task import OBSERVATION_MODES
from quad_env.episodes.seeds import TEST_SEED, VALIDATION_SEED
from quad_env.runs.rollout import rollout_many

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = shipped_policy()


def test_shipped_policy_is_small_and_weights_only():
    assert SHIPPED.exists(), f"{SHIPPED} missing"
    size = SHIPPED.stat().st_size + SHIPPED.with_suffix(".json").stat().st_size
    assert size < 5 * 2**20
    config = json.loads(SHIPPED.with_suffix(".json").read_text())
    assert config["format"] == WEIGHTS_FORMAT
    comp = PPOCompensator.load(SHIPPED)
    trained = config["meta"]["config"]
    assert comp.observation == trained["observation"]
    assert comp.obs_dim == OBSERVATION_MODES[trained["observation"]]
    assert comp.history == trained.get("history", 1)
    out = comp(np.zeros((3, comp.obs_dim), dtype=np.float32))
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


SHIPPED_DOB = shipped_policy("ppo-dob")


def test_the_residual_on_the_observer_was_made_by_its_sweep_and_flies_on_the_observer():
    """Issue 33: agents/shipped/ppo-dob/ is a run of experiments/configs/sweep-dob.toml with
    the air-dob variant, chosen on validation seeds; it records its base, and an all-zero
    residual of it would be the observer."""
    from experiments.study.sweep import VARIANTS

    sweep = tomllib.loads((ROOT / "experiments/configs/sweep-dob.toml").read_text())["train"]
    meta = json.loads(SHIPPED_DOB.with_suffix(".json").read_text())["meta"]
    documented = {**sweep, **VARIANTS["air-dob"]}
    for key, value in documented.items():
        if key != "seed":
            assert meta["config"][key] == value, key
    assert f"validation episodes (seeds {VALIDATION_SEED}" in meta["selected_by"]
    comp = PPOCompensator.load(SHIPPED_DOB)
    assert comp.base == "dob" and comp.observation == "base"
    size = SHIPPED_DOB.stat().st_size + SHIPPED_DOB.with_suffix(".json").stat().st_size
    assert size < 5 * 2**20
    manifest = json.loads((SHIPPED_DOB.parent / "manifest.json").read_text())
    assert manifest["shipped"]["steps"] == meta["steps"]


def test_the_shipped_asymmetric_actor_is_the_documented_run_and_reads_the_base_observation():
    """Issue 34: agents/shipped/ppo-asym/ is a run of experiments/configs/sweep-asym.toml with
    the air-asym-imu variant, chosen on validation seeds; its critic read the privileged
    observation, the shipped actor reads the base observation on dob-imu."""
    from experiments.study.sweep import VARIANTS

    path = shipped_policy("ppo-asym")
    sweep = tomllib.loads((ROOT / "experiments/configs/sweep-asym.toml").read_text())["train"]
    meta = json.loads(path.with_suffix(".json").read_text())["meta"]
    for key, value in {**sweep, **VARIANTS["air-asym-imu"]}.items():
        if key != "seed":
            assert meta["config"][key] == value, key
    assert f"validation episodes (seeds {VALIDATION_SEED}" in meta["selected_by"]
    comp = PPOCompensator.load(path)
    assert (comp.base, comp.observation, comp.obs_dim) == ("dob-imu", "base", 39)
    assert meta["config"]["observation"] == "privileged" and meta["config"]["asymmetric_critic"]


FAMILIES = ("train", "train-air", "eval-storm", "eval-heavy", "eval-mismatch", "air-breeze",
            "air-turbulent", "sense-onboard", "sense-latency")
STREAMS = {"test": (ROOT / "results/compare", TEST_SEED),
           "replication": (ROOT / "results/compare-replication", 7_800_000)}
"""The committed result sets the README's tables are made from (experiments.evaluation.claims),
and the first seed of each."""


def _committed(folder: Path, scenario: str) -> dict[tuple[str, int], dict[str, str]]:
    with (folder / "episodes.csv").open() as f:
        return {(r["compensator"], int(r["seed"])): r for r in csv.DictReader(f)
                if r["scenario"] == scenario}


@pytest.mark.results
@pytest.mark.parametrize("stream", list(STREAMS))
@pytest.mark.parametrize("scenario", FAMILIES)
def test_the_shipped_contenders_fly_the_committed_episodes(stream, scenario):
    """Every README number comes from results/compare*/ (tests/test_readme_claims.py); here the
    shipped contenders — both policies, the tuned gains, the defaults — fly the first 32
    episodes of each stream again and must give what those files hold, episode by episode
    (scores to the files' 6 significant digits, success and reason exactly). A better policy
    or a changed default changes the files, the README and this together."""
    folder, first = STREAMS[stream]
    committed = _committed(folder, scenario)
    names = sorted({name for name, _ in committed})
    assert set(DEFAULT_CONTENDERS) <= set(names), names
    seeds = list(range(first, first + 32))
    rolls = rollout_many({n: make_compensator(n) for n in DEFAULT_CONTENDERS}, scenario, seeds)
    for name, roll in rolls.items():
        score = roll.score(2.0)
        for i, seed in enumerate(seeds):
            row = committed[(name, seed)]
            assert float(row["score_3d"]) == pytest.approx(score[i], rel=1e-5, abs=1e-9), (
                name, seed)
            assert int(row["success"]) == int(roll.completed[i]), (name, seed)
            assert row["termination_reason"] == roll.reasons[i], (name, seed)
