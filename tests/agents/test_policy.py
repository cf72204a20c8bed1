"""PPOCompensator: both checkpoint forms act alike and as SB3 does; bad checkpoints fail clearly."""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from agents.policy import CheckpointError, PPOCompensator, save_weights, vecnormalize_path
from agents.train import TrainConfig, make_env, make_model
from baselines.compensator import Compensator
from quad_env import Scenario
from tests.conftest import TINY_TRAIN

TINY = Scenario("tiny", duration=1.0, trajectories=("hover",))


def _obs(n: int = 32, dim: int = 24, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=2.0, size=(n, dim)).astype(np.float32)


def _last_zip(run: Path) -> Path:
    return run / "rl_model_1024_steps.zip"


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    """A freshly built model (no training), its VecNormalize, exported weights-only."""
    cfg = TrainConfig(n_envs=2, n_steps=64, batch_size=64, scenario="hover")
    env = make_env(cfg)
    model = make_model(cfg, env, None)
    out = tmp_path_factory.mktemp("untrained")
    pt, js = save_weights(model, env, out / "policy.pt", "full", env.venv.action_scale.tolist())
    return model, env, pt, js


@pytest.fixture(scope="module")
def errors_policy(tmp_path_factory) -> Path:
    """A weights-only policy of the 8-entry ``errors`` observation mode."""
    cfg = TrainConfig(n_envs=2, n_steps=64, batch_size=64, scenario="hover", observation="errors")
    env = make_env(cfg)
    model = make_model(cfg, env, None)
    out = tmp_path_factory.mktemp("errors_policy")
    pt, _ = save_weights(model, env, out / "policy.pt", "errors", env.venv.action_scale.tolist())
    return pt


def test_vecnormalize_path():
    assert vecnormalize_path(Path("r/rl_model_512_steps.zip")) == Path(
        "r/rl_model_vecnormalize_512_steps.pkl")
    assert vecnormalize_path(Path("r/my_run_7_steps.zip")) == Path(
        "r/my_run_vecnormalize_7_steps.pkl")
    assert vecnormalize_path(Path("r/final.zip")) == Path("r/final_vecnormalize.pkl")


def test_weights_and_zip_act_alike_and_match_sb3_predict(tiny_run):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policy import _DummyVec

    from_pt = PPOCompensator.load(tiny_run / "policy.pt")
    from_zip = PPOCompensator.load(_last_zip(tiny_run))
    from_dir = PPOCompensator.load(tiny_run)
    assert isinstance(from_pt, Compensator)
    obs = _obs()
    a_pt, a_zip, a_dir = from_pt(obs), from_zip(obs), from_dir(obs)
    assert a_pt.shape == (32, 4) and a_pt.dtype == np.float32
    np.testing.assert_allclose(a_pt, a_zip, atol=1e-6)
    np.testing.assert_array_equal(a_pt, a_dir)
    assert np.abs(a_pt).max() > 0  # trained: no longer the zero action
    # SB3's own deterministic prediction on VecNormalize-normalised observations.
    model = PPO.load(_last_zip(tiny_run), device="cpu")
    norm = VecNormalize.load(str(vecnormalize_path(_last_zip(tiny_run))), _DummyVec(model))
    expected, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(a_pt, expected, atol=1e-6)
    # A single observation gives a single action.
    np.testing.assert_allclose(from_pt(obs[0]), a_pt[0], atol=1e-7)
    assert from_pt.obs_dim == 24 and from_pt.observation == "full"
    np.testing.assert_array_equal(from_pt.action_scale, [5.0, 5.0, 5.0, 0.1])


def test_first_checkpoint_is_the_untrained_policy(tiny_run):
    """SB3 semantics: the 512-step checkpoint is saved in the first rollout, before any update."""
    early = PPOCompensator.load(tiny_run / "rl_model_512_steps.zip")
    np.testing.assert_array_equal(early(_obs()), np.zeros((32, 4), dtype=np.float32))


def test_untrained_model_acts_exactly_zero(untrained):
    from agents.policy import export_config, policy_layers

    model, env, pt, _ = untrained
    obs = _obs()
    comp = PPOCompensator(policy_layers(model),
                          export_config(model, env, "full", env.venv.action_scale.tolist()))
    np.testing.assert_array_equal(comp(obs), np.zeros((32, 4), dtype=np.float32))
    np.testing.assert_array_equal(PPOCompensator.load(pt)(obs), np.zeros((32, 4)))
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, np.zeros((32, 4)))
    # Low initial exploration noise: log-std -2.
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), -2.0)


def test_weights_file_is_not_a_pickle_of_objects(tiny_run):
    import torch

    state = torch.load(tiny_run / "policy.pt", weights_only=True)
    assert set(state) == {"hidden0.weight", "hidden0.bias", "hidden1.weight", "hidden1.bias",
                          "action.weight", "action.bias"}
    config = json.loads((tiny_run / "policy.json").read_text())
    assert config["format"] == "quadfibs-ppo-weights/1"
    assert config["obs_dim"] == 24 and len(config["obs_mean"]) == 24
    assert config["meta"]["steps"] == 1024


# --------------------------------------------------------------------------- bad checkpoints


def _copy_pt(src: Path, dst: Path) -> Path:
    shutil.copy(src / "policy.pt", dst / "policy.pt")
    shutil.copy(src / "policy.json", dst / "policy.json")
    return dst / "policy.pt"


def _expect_checkpoint_error(path, *fragments: str, one_line: bool = True) -> str:
    """Loading ``path`` raises CheckpointError (not a torch/json/pickle error) naming it."""
    with pytest.raises(CheckpointError) as info:
        PPOCompensator.load(path)
    msg = str(info.value)
    if one_line:
        assert "\n" not in msg, msg
    for f in fragments:
        assert f in msg, msg
    return msg


def test_missing_checkpoint(tmp_path):
    _expect_checkpoint_error(tmp_path / "nope.pt", "not found")
    _expect_checkpoint_error(tmp_path / "nope.zip", "not found")
    _expect_checkpoint_error(tmp_path, "not found")  # a folder without policy.pt
    assert issubclass(CheckpointError, ValueError)


def test_missing_config_beside_weights(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    pt.with_suffix(".json").unlink()
    _expect_checkpoint_error(pt, "policy.json", "not found")


def test_unknown_file_type(tmp_path):
    p = tmp_path / "policy.onnx"
    p.write_bytes(b"\0" * 16)
    _expect_checkpoint_error(p, "unknown file type")


def test_random_bytes_weights(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    pt.write_bytes(np.random.default_rng(0).bytes(4096))
    _expect_checkpoint_error(pt, "not a weights-only policy", one_line=False)


def test_random_bytes_weights_message_is_one_clear_line(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    pt.write_bytes(np.random.default_rng(0).bytes(4096))
    msg = _expect_checkpoint_error(pt, "not a weights-only policy")
    assert "weights_only" not in msg  # never advise unpickling a bad file


def test_a_text_file_named_pt_says_it_is_no_torch_file(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    pt.write_text("hello, I am a text file\n" * 10)
    msg = _expect_checkpoint_error(pt, "not a torch file")
    assert "KeyError" not in msg


def test_an_sb3_zip_of_another_algorithm_is_named(tmp_path):
    from stable_baselines3 import SAC

    from agents.policy import sb3_algorithm

    model = SAC("MlpPolicy", "Pendulum-v1", learning_starts=4, buffer_size=64, batch_size=4,
                policy_kwargs={"net_arch": [8]})
    model.learn(8)
    path = tmp_path / "sac.zip"
    model.save(path)
    assert sb3_algorithm(path) == "sac"
    _expect_checkpoint_error(path, "is an SB3 SAC model; this loader reads PPO")


def test_truncated_weights(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    data = pt.read_bytes()
    pt.write_bytes(data[: len(data) // 2])
    _expect_checkpoint_error(pt, "corrupted")


@pytest.mark.parametrize("text", ["{not json", "", "[1, 2, 3]", '{"format": "other/9"}'],
                         ids=["garbage", "empty", "list", "wrong-format"])
def test_garbage_config(tiny_run, tmp_path, text):
    pt = _copy_pt(tiny_run, tmp_path)
    pt.with_suffix(".json").write_text(text)
    _expect_checkpoint_error(pt)


def test_config_missing_a_key(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    config = json.loads(pt.with_suffix(".json").read_text())
    del config["obs_mean"]
    pt.with_suffix(".json").write_text(json.dumps(config))
    _expect_checkpoint_error(pt, "obs_mean")


def test_config_without_layers(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    config = json.loads(pt.with_suffix(".json").read_text())
    config["layers"] = []
    pt.with_suffix(".json").write_text(json.dumps(config))
    _expect_checkpoint_error(pt)


def test_config_obs_dim_disagrees_with_weights(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    config = json.loads(pt.with_suffix(".json").read_text())
    config["obs_dim"] = 8
    pt.with_suffix(".json").write_text(json.dumps(config))
    _expect_checkpoint_error(pt, "obs_dim")
    # Statistics consistent with obs_dim 8 but the network still takes 24 inputs.
    config["obs_mean"] = config["obs_mean"][:8]
    config["obs_var"] = config["obs_var"][:8]
    pt.with_suffix(".json").write_text(json.dumps(config))
    _expect_checkpoint_error(pt, "network shape", "obs_dim 8")


def test_config_layer_names_not_in_weights(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    config = json.loads(pt.with_suffix(".json").read_text())
    config["layers"] = ["hidden0", "hidden7", "action"]
    pt.with_suffix(".json").write_text(json.dumps(config))
    _expect_checkpoint_error(pt, "corrupted", "hidden7")


def test_unsupported_activation(tiny_run, tmp_path):
    pt = _copy_pt(tiny_run, tmp_path)
    config = json.loads(pt.with_suffix(".json").read_text())
    config["activation"] = "gelu"
    pt.with_suffix(".json").write_text(json.dumps(config))
    _expect_checkpoint_error(pt, "activation", "gelu")


def test_random_bytes_zip(tmp_path):
    z = tmp_path / "rl_model_5_steps.zip"
    z.write_bytes(np.random.default_rng(1).bytes(2048))
    _expect_checkpoint_error(z, "corrupted")


def test_truncated_zip(tiny_run, tmp_path):
    src = _last_zip(tiny_run)
    z = tmp_path / src.name
    z.write_bytes(src.read_bytes()[:3000])
    _expect_checkpoint_error(z, "corrupted")


def test_zip_with_a_damaged_member(tiny_run, tmp_path):
    src = _last_zip(tiny_run)
    z = tmp_path / src.name
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(z, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "policy.pth":
                data = data[: len(data) // 3]
            zout.writestr(item, data)
    _expect_checkpoint_error(z, "corrupted")


def test_zip_with_garbage_normalisation(tiny_run, tmp_path):
    src = _last_zip(tiny_run)
    z = tmp_path / src.name
    shutil.copy(src, z)
    vecnormalize_path(z).write_bytes(b"garbage, not a pickle")
    _expect_checkpoint_error(z, "normalisation")


def test_errors_policy_fed_full_observations(errors_policy):
    comp = PPOCompensator.load(errors_policy)
    assert comp.obs_dim == 8 and comp.observation == "errors"
    assert comp(_obs(dim=8)).shape == (32, 4)
    with pytest.raises(CheckpointError, match="expects 8 observation entries"):
        comp(_obs(dim=24))


def test_errors_policy_rolls_out_in_its_own_mode(errors_policy):
    from quad_env.runs.rollout import rollout

    roll = rollout(PPOCompensator.load(errors_policy), TINY, [0])
    assert not roll.failed.any()


def test_loaded_policy_evaluates(tiny_run):
    from quad_env.runs.rollout import rollout

    comp = PPOCompensator.load(tiny_run / "policy.pt")
    roll = rollout(comp, TINY, [0])
    assert roll.compensator == "ppo"
    assert roll.errors.shape == (1, 50, 4)
    assert np.isfinite(roll.metrics()["rmse_3d"]).all()


@pytest.fixture(scope="module")
def errors_zip(tmp_path_factory) -> Path:
    """An SB3 zip + VecNormalize stats of an ``errors``-mode model, with no manifest beside."""
    cfg = TrainConfig(n_envs=2, n_steps=64, batch_size=64, scenario="hover", observation="errors")
    env = make_env(cfg)
    model = make_model(cfg, env, None)
    out = tmp_path_factory.mktemp("errors_zip")
    z = out / "rl_model_64_steps.zip"
    model.save(z)
    env.save(str(vecnormalize_path(z)))
    return z


def test_zip_observation_mode_comes_from_the_manifest(errors_zip, tmp_path):
    from agents.train import write_manifest

    for p in errors_zip.parent.iterdir():
        shutil.copy(p, tmp_path / p.name)
    write_manifest(tmp_path, TrainConfig(scenario="hover", observation="errors"))
    comp = PPOCompensator.load(tmp_path / errors_zip.name)
    assert (comp.obs_dim, comp.observation) == (8, "errors")
    assert comp(_obs(dim=8)).shape == (32, 4)


def test_zip_without_manifest_infers_the_observation_mode(errors_zip):
    comp = PPOCompensator.load(errors_zip)
    assert comp.obs_dim == 8
    assert comp.observation == "errors"


@pytest.fixture(scope="module")
def stacked_run(tmp_path_factory) -> Path:
    """A tiny run with an observation history of 3 on the extended observation."""
    from agents.train import train

    out = tmp_path_factory.mktemp("stacked_run")
    train(TrainConfig(**{**TINY_TRAIN, "observation": "extended", "history": 3}), out)
    return out


def test_a_policy_with_history_acts_as_sb3_does_behind_vecframestack(stacked_run):
    """Fed one observation per step, the compensator stacks as VecFrameStack does (zeros
    before the first, oldest first) and acts as SB3's predict on the stacked, normalised rows."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = TrainConfig(**{**TINY_TRAIN, "observation": "extended", "history": 3})
    zip_path = _last_zip(stacked_run)
    model = PPO.load(zip_path, device="cpu")
    norm = VecNormalize.load(str(vecnormalize_path(zip_path)), make_env(cfg).venv)
    norm.training = False
    comp = PPOCompensator.load(stacked_run / "policy.pt")
    assert (comp.obs_dim, comp.history, comp.input_dim) == (28, 3, 84)
    stacked = norm.venv.reset()
    assert stacked.shape == (cfg.n_envs, 84) and not stacked[:, :56].any()
    comp.reset()
    for step in range(12):
        expected, _ = model.predict(norm.normalize_obs(stacked), deterministic=True)
        action = comp(stacked[:, -28:])
        np.testing.assert_allclose(action, expected, atol=1e-5, err_msg=f"step {step}")
        stacked, _, dones, _ = norm.venv.step(action)
        assert not dones.any()
    assert np.abs(action).max() > 0  # trained, and the history reaches the network
    comp.reset()  # a new batch: history empty again, so the first action repeats
    first = comp(norm.venv.reset()[:, -28:])
    comp.reset()
    np.testing.assert_array_equal(comp(norm.venv.reset()[:, -28:]), first)
    norm.venv.close()


def test_a_policy_with_history_refuses_a_new_batch_without_reset(stacked_run):
    comp = PPOCompensator.load(stacked_run / "policy.pt")
    comp(np.zeros((4, 28)))
    with pytest.raises(ValueError, match="call reset"):
        comp(np.zeros((3, 28)))
    with pytest.raises(CheckpointError, match="expects 28 observation entries"):
        comp.reset() or comp(np.zeros((4, 84)))


def test_a_zip_with_history_loads_its_history_from_the_manifest(stacked_run):
    comp = PPOCompensator.load(_last_zip(stacked_run))
    assert (comp.obs_dim, comp.history, comp.observation) == (28, 3, "extended")


def test_a_config_whose_history_does_not_divide_the_input_is_refused(stacked_run, tmp_path):
    pt = _copy_pt(stacked_run, tmp_path)
    config = json.loads(pt.with_suffix(".json").read_text())
    config["history"] = 5
    pt.with_suffix(".json").write_text(json.dumps(config))
    _expect_checkpoint_error(pt, "history 5 is invalid", "dividing obs_dim (84)")


def test_an_untrained_residual_on_the_observer_flies_as_the_observer(tmp_path):
    """A residual policy records its base; untrained (zero output) it is the observer."""
    from baselines.dob import default_observer
    from quad_env.runs.rollout import rollout_many

    cfg = TrainConfig(n_envs=2, n_steps=64, batch_size=64, scenario="train-air",
                      observation="base", base="dob")
    env = make_env(cfg)
    assert env.venv.venv.task.base == "dob"
    model = make_model(cfg, env, None)
    pt, js = save_weights(model, env, tmp_path / "policy.pt", "base",
                          env.venv.action_scale.tolist(), base=cfg.base_spec())
    assert json.loads(js.read_text())["base"] == cfg.base_spec()
    residual = PPOCompensator.load(pt)
    assert residual.base == "dob" and residual.base_gains == default_observer().gains
    out = rollout_many({"dob": default_observer(), "residual": residual}, "train-air",
                       [2_000_000, 2_000_001])
    np.testing.assert_array_equal(out["residual"].errors, out["dob"].errors)


@pytest.mark.parametrize("base, fragment", [
    ({"name": "pid", "gains": {}}, "base invalid (observer base 'pid' is unknown; valid: dob"),
    ({"name": "dob", "gains": {"tau_xy": -1}}, "base invalid (DOBGains.tau_xy"),
    ("dob", "base invalid (observer base 'dob' is invalid; valid"),
])
def test_a_config_with_a_bad_base_is_refused(untrained, base, fragment):
    from agents.policy import export_config, policy_layers

    model, env, _, _ = untrained
    config = export_config(model, env, "full", env.venv.action_scale.tolist())
    config["base"] = base
    with pytest.raises(CheckpointError, match=re.escape(fragment)):
        PPOCompensator(policy_layers(model), config)
