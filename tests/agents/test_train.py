"""Training: config validation, checkpoints + manifest, evaluation rows, resume."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

from agents.policy import PPOCompensator
from agents.train import (
    TrainConfig,
    linear_schedule,
    list_checkpoints,
    load_toml,
    make_env,
    make_model,
    train,
)
from agents.validation import PHASE_COLUMNS
from quad_env.io import sha256
from tests.conftest import TINY_TRAIN

RUN_FILES = ("rl_model_512_steps.zip", "rl_model_vecnormalize_512_steps.pkl",
             "rl_model_1024_steps.zip", "rl_model_vecnormalize_1024_steps.pkl",
             "manifest.json", "eval.csv", "policy.pt", "policy.json", "references.json")


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize("field,value", [
    ("total_timesteps", 0), ("n_envs", -1), ("n_steps", 1.5), ("batch_size", True),
    ("checkpoint_every", 0), ("eval_episodes", 0), ("learning_rate", 0.0),
    ("learning_rate", float("nan")), ("gamma", 1.5), ("gae_lambda", 0.0),
    ("observation", "pixels"), ("net_arch", ()), ("net_arch", (64, 0)), ("base", "pid"),
])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        TrainConfig(**{field: value})


def test_a_residual_on_the_observer_needs_its_observation():
    with pytest.raises(ValueError, match="reads 28 observation entries.*valid: extended"):
        TrainConfig(base="dob", observation="full")
    with pytest.raises(ValueError, match="reads 31 observation entries.*valid: imu"):
        TrainConfig(base="dob-imu", observation="extended")
    assert TrainConfig(base="dob-imu", observation="base").task_kwargs()["base"] == "dob-imu"
    cfg = TrainConfig(base="dob", observation="base")
    assert cfg.task_kwargs()["base"] == "dob" and cfg.base_spec()["name"] == "dob"
    assert TrainConfig().task_kwargs() == {} and TrainConfig().base_spec() is None


def test_config_round_trips_through_a_dict():
    cfg = TrainConfig(net_arch=(32, 16), seed=3, observation="errors")
    d = cfg.to_dict()
    assert d["net_arch"] == [32, 16]
    json.dumps(d)
    assert TrainConfig.from_dict(d) == cfg
    with pytest.raises(ValueError, match="unknown training option"):
        TrainConfig.from_dict({"n_env": 4})


def test_the_base_observers_gains_come_from_the_config(tmp_path):
    from quad_env.envs.observer import DEFAULT_DOB_GAINS, DOBGains

    p = tmp_path / "c.toml"
    p.write_text('base = "dob-imu"\nobservation = "base"\n[base_gains]\ntau_xy = 0.3\n')
    cfg = TrainConfig.from_dict(load_toml(p))
    gains = cfg.task_kwargs()["base_gains"]
    assert gains == DOBGains(tau_xy=0.3) and gains != DEFAULT_DOB_GAINS
    assert cfg.base_spec() == {"name": "dob-imu", "gains": gains.to_dict()}
    assert TrainConfig(base="dob", observation="base").base_spec()["gains"] == \
        DEFAULT_DOB_GAINS.to_dict()  # nothing given: the shipped defaults, stored whole
    with pytest.raises(ValueError, match="unknown observer gains \\['tau'\\]"):
        TrainConfig(base="dob", observation="base", base_gains={"tau": 0.3})
    with pytest.raises(ValueError, match="tau_xy"):
        TrainConfig(base="dob", observation="base", base_gains={"tau_xy": -1.0})
    with pytest.raises(ValueError, match="needs a base"):
        TrainConfig(base_gains={"tau_xy": 0.3})


def test_load_toml(tmp_path):
    p = tmp_path / "train.toml"
    p.write_text("[train]\nn_envs = 4\nnet_arch = [8, 8]\n")
    assert TrainConfig.from_dict(load_toml(p)) == TrainConfig(n_envs=4, net_arch=(8, 8))
    p.write_text("n_envs = 2\n")
    assert load_toml(p) == {"n_envs": 2}
    p.write_text("n_envs = \n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_toml(p)
    with pytest.raises(ValueError, match="not found"):
        load_toml(tmp_path / "missing.toml")


def test_linear_schedule():
    lr = linear_schedule(3e-4)
    assert lr(1.0) == pytest.approx(3e-4)
    assert lr(0.5) == pytest.approx(1.5e-4)
    assert lr(0.0) == 0.0


def test_list_checkpoints_in_step_order(tmp_path):
    for name in ("rl_model_1024_steps.zip", "rl_model_512_steps.zip",
                 "rl_model_vecnormalize_512_steps.zip", "other_99_steps.zip",
                 "rl_model_final.zip", "rl_model_64_steps.pkl", "rl_model_2048_steps.zip",
                 "rl_model_vecnormalize_512_steps.pkl", "rl_model_vecnormalize_1024_steps.pkl",
                 "other_vecnormalize_99_steps.pkl"):
        (tmp_path / name).write_bytes(b"")
    found = list_checkpoints(tmp_path)
    # rl_model_2048_steps.zip has no statistics beside it: incomplete, skipped.
    assert [(s, p.name) for s, p in found] == [
        (99, "other_99_steps.zip"), (512, "rl_model_512_steps.zip"),
        (1024, "rl_model_1024_steps.zip")]
    assert list_checkpoints(tmp_path / "empty") == []


def test_make_env_and_model():
    cfg = TrainConfig(n_envs=2, n_steps=32, batch_size=32, scenario="hover", net_arch=(16,))
    env = make_env(cfg)
    assert env.num_envs == 2 and env.norm_obs and env.norm_reward
    model = make_model(cfg, env, None)
    assert model.n_envs == 2 and model.n_steps == 32
    assert model.policy.action_net.weight.abs().max().item() == 0.0
    assert model.policy.action_net.bias.abs().max().item() == 0.0
    assert model.lr_schedule(1.0) == pytest.approx(cfg.learning_rate)
    assert model.lr_schedule(0.25) == pytest.approx(cfg.learning_rate / 4)
    env.close()


# --------------------------------------------------------------------------- a tiny run


def test_run_writes_checkpoints_manifest_and_eval(tiny_run):
    for name in RUN_FILES:
        assert (tiny_run / name).is_file(), name
    assert [s for s, _ in list_checkpoints(tiny_run)] == [512, 1024]
    assert list((tiny_run / "tb").iterdir()), "no TensorBoard log"
    assert not list(tiny_run.glob(".*.tmp")), "temporary files left behind"

    manifest = json.loads((tiny_run / "manifest.json").read_text())
    assert manifest["seed"] == 0
    cfg = dict(manifest["config"])
    assert cfg.pop("action_scale") == [5.0, 5.0, 5.0, 0.1]
    assert TrainConfig.from_dict(cfg) == TrainConfig(**TINY_TRAIN)
    for pkg in ("python", "numpy", "torch", "stable-baselines3", "gymnasium"):
        assert manifest["versions"][pkg]
    assert "commit" in manifest
    files = manifest["files"]
    for name in RUN_FILES:
        if name.endswith((".zip", ".pkl", ".pt")) or name in ("policy.json",):
            assert name in files, name
    for name, digest in files.items():
        assert sha256(tiny_run / name) == digest, name

    with open(tiny_run / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["steps"]) for r in rows] == [512, 1024]
    for r in rows:
        assert float(r["score_3d"]) > 0.0
        assert float(r["success_rate"]) == 1.0
        # Where the wall time went; together the phases are not more than it.
        phases = [float(r[k]) for k in PHASE_COLUMNS]
        assert min(phases) >= 0.0 and sum(phases) < float(r["wall_s"])
    # A row is written as its checkpoint is, during a rollout: before that rollout's update
    # (512 steps: collected, validated, not yet updated on). Cumulative: the second row's
    # validation is both rows'.
    assert float(rows[0]["update_s"]) == 0.0 < float(rows[1]["update_s"])
    assert float(rows[0]["collect_s"]) > 0.0
    first, second = (float(r["validate_s"]) for r in rows)
    assert first < second
    refs = json.loads((tiny_run / "references.json").read_text())
    assert set(refs) == {f"{n}_{k}" for n in ("zero", "fuzzy", "dob", "dob-imu")
                         for k in ("score_3d", "success_rate")}
    for key, value in refs.items():
        assert float(rows[0][key]) == pytest.approx(value), key
    # The 512-step checkpoint is the untrained policy: zero compensation = the bare IBS.
    assert float(rows[0]["score_3d"]) == pytest.approx(refs["zero_score_3d"], rel=1e-9)


def test_final_checkpoint_holds_the_trained_steps(tiny_run):
    from stable_baselines3 import PPO

    model = PPO.load(tiny_run / "rl_model_1024_steps.zip", device="cpu")
    assert model.num_timesteps == 1024
    config = json.loads((tiny_run / "policy.json").read_text())
    assert config["meta"]["steps"] == 1024
    assert config["meta"]["config"]["scenario"] == "hover"


@pytest.mark.parametrize("base", ["dob", "dob-imu"])
def test_a_residual_on_the_observer_starts_at_the_observers_score(tmp_path, base):
    """Issue 33: the last layer starts at zero, so the first (untrained) checkpoint of a
    ``base="dob"`` (``"dob-imu"``) run scores that observer's validation score exactly, not
    bare IBS's."""
    cfg = TrainConfig(**{**TINY_TRAIN, "total_timesteps": 256, "n_steps": 64,
                         "batch_size": 64, "checkpoint_every": 256, "scenario": "train-air",
                         "eval_episodes": 2, "base": base, "observation": "base"})
    out = tmp_path / "residual"
    policy = PPOCompensator.load(train(cfg, out))
    assert policy.base == base and policy.observation == "base"
    refs = json.loads((out / "references.json").read_text())
    with open(out / "eval.csv", newline="") as f:
        first = next(csv.DictReader(f))
    assert int(first["steps"]) == 256
    assert float(first["score_3d"]) == pytest.approx(refs[f"{base}_score_3d"], rel=1e-9)
    assert refs[f"{base}_score_3d"] != pytest.approx(refs["zero_score_3d"], rel=1e-3)


def test_the_batched_bookkeeping_keeps_what_sb3s_does():
    """BatchedPPO scans only the ended sub-envs' infos: the same episode and success buffers
    as SB3's own scan of all of them."""
    from collections import deque

    from stable_baselines3 import PPO

    from agents.train import BatchedPPO

    rng = np.random.default_rng(0)
    dones = rng.random(1000) < 0.01
    infos = [{} for _ in dones]
    for i in np.flatnonzero(dones):
        infos[i] = {"episode": {"r": float(i), "l": 3, "t": 0.0}, "is_success": bool(i % 2)}
    infos[5]["is_success"] = True  # a flag on a running sub-env counts for neither
    buffers = {}
    for cls in (PPO, BatchedPPO):
        stub = cls.__new__(cls)
        stub.ep_info_buffer, stub.ep_success_buffer = deque(maxlen=100), deque(maxlen=100)
        cls._update_info_buffer(stub, infos, dones)
        buffers[cls.__name__] = (list(stub.ep_info_buffer), list(stub.ep_success_buffer))
    assert buffers["PPO"] == buffers["BatchedPPO"] and len(buffers["PPO"][0]) == dones.sum()


def test_seeded_runs_reproduce(tmp_path):
    """Same config and seed → bit-identical weights (the run is a function of its config)."""
    cfg = TrainConfig(**{**TINY_TRAIN, "total_timesteps": 256, "n_steps": 64,
                         "batch_size": 64, "checkpoint_every": 256})
    a = PPOCompensator.load(train(cfg, tmp_path / "a"))
    b = PPOCompensator.load(train(cfg, tmp_path / "b"))
    for (wa, ba), (wb, bb) in zip(a.layers, b.layers, strict=True):
        np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(ba, bb)


def test_resume_continues_steps_and_schedule(tiny_run, tmp_path):
    from stable_baselines3 import PPO

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    before = PPO.load(run / "rl_model_1024_steps.zip", device="cpu")
    policy = train(TrainConfig(**TINY_TRAIN), run, resume=True,
                   overrides={"total_timesteps": 2048})
    assert [s for s, _ in list_checkpoints(run)] == [512, 1024, 1536, 2048]
    for steps in (1536, 2048):
        assert (run / f"rl_model_vecnormalize_{steps}_steps.pkl").is_file()
    # The old checkpoints are untouched.
    old = json.loads((tiny_run / "manifest.json").read_text())["files"]
    for name in ("rl_model_512_steps.zip", "rl_model_1024_steps.zip"):
        assert sha256(run / name) == old[name]

    after = PPO.load(run / "rl_model_2048_steps.zip", device="cpu")
    assert after.num_timesteps == 2048
    assert after._total_timesteps == 2048  # not 1024 (a restart) nor 3072 (double counting)
    # The schedule continued: the 2048 checkpoint is taken in the last rollout, after the
    # update at 1536 of 2048 steps (progress remaining 1/4), below the first run's 1/2.
    assert before._current_progress_remaining == pytest.approx(0.5)
    assert after._current_progress_remaining == pytest.approx(0.25)
    assert after.lr_schedule(after._current_progress_remaining) < before.lr_schedule(
        before._current_progress_remaining)
    # The run really trained further.
    a0 = PPOCompensator.load(run / "rl_model_1024_steps.zip")
    a1 = PPOCompensator.load(policy)
    assert not np.array_equal(a0.layers[-1][0], a1.layers[-1][0])

    with open(run / "eval.csv", newline="") as f:
        assert [int(r["steps"]) for r in csv.DictReader(f)] == [512, 1024, 1536, 2048]
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["config"]["total_timesteps"] == 2048
    assert manifest["resume_overrides"] == {"total_timesteps": 2048}
    assert manifest["resumed_at_steps"] == [1024]
    for name, digest in manifest["files"].items():
        assert sha256(run / name) == digest, name
    assert json.loads((run / "policy.json").read_text())["meta"]["steps"] == 2048
    # A second resume adds its point to the record.
    train(TrainConfig(**TINY_TRAIN), run, resume=True, overrides={"total_timesteps": 2560})
    assert json.loads((run / "manifest.json").read_text())["resumed_at_steps"] == [1024, 2048]


@pytest.mark.parametrize("folder", ["empty", "missing"])
def test_resume_with_nothing_to_resume_is_an_error(tmp_path, folder):
    out = tmp_path / "run"
    if folder == "empty":
        out.mkdir()
    with pytest.raises(ValueError, match="--resume: no checkpoint in .*leave out --resume"):
        train(TrainConfig(**TINY_TRAIN), out, resume=True)
    assert not out.exists() or not any(out.iterdir())


def test_resume_past_the_target_trains_no_more(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    train(TrainConfig(**TINY_TRAIN), run, resume=True)
    assert [s for s, _ in list_checkpoints(run)] == [512, 1024]
    with open(run / "eval.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 2


# --------------------------------------------------------------------------- interrupted saves


def _interrupt_vecnormalize_save(monkeypatch):
    """VecNormalize.save writes half a file, then the run is interrupted."""
    from stable_baselines3.common.vec_env import VecNormalize

    def half(self, path):
        with open(path, "wb") as f:
            f.write(b"\x80\x04half a pickle")
        raise KeyboardInterrupt

    monkeypatch.setattr(VecNormalize, "save", half)


def _load_run(run, steps: int):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = TrainConfig(**TINY_TRAIN)
    norm = VecNormalize.load(str(run / f"rl_model_vecnormalize_{steps}_steps.pkl"),
                             make_env(cfg).venv)
    return cfg, PPO.load(run / f"rl_model_{steps}_steps.zip", env=norm, device="cpu"), norm


def test_interrupted_checkpoint_leaves_no_half_file(tiny_run, tmp_path, monkeypatch):
    from agents.train import save_checkpoint

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    manifest = (run / "manifest.json").read_bytes()
    cfg, model, norm = _load_run(run, 1024)
    _interrupt_vecnormalize_save(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(model, norm, run, cfg, 1536)
    assert not (run / "rl_model_vecnormalize_1536_steps.pkl").exists()
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]
    assert (run / "manifest.json").read_bytes() == manifest


def test_resume_after_an_interrupted_checkpoint(tiny_run, tmp_path, monkeypatch):
    from agents.train import save_checkpoint

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    cfg, model, norm = _load_run(run, 1024)
    with monkeypatch.context() as m:
        _interrupt_vecnormalize_save(m)
        with pytest.raises(KeyboardInterrupt):
            save_checkpoint(model, norm, run, cfg, 1536)
    train(cfg, run, resume=True, overrides={"total_timesteps": 2048})
    assert [s for s, _ in list_checkpoints(run)][-1] == 2048


def test_resume_validates_a_checkpoint_whose_row_was_never_written(tiny_run, tmp_path, capsys):
    """Killed between a checkpoint and its eval.csv row: the resume validates it first, with
    the row it would have had, and keeps the rows in step order."""
    import csv

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    with open(run / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["steps"] for r in rows] == ["512", "1024"]
    with open(run / "eval.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerow(rows[1])  # the 512-step row is lost
    train(TrainConfig(**TINY_TRAIN), run, resume=True, overrides={"total_timesteps": 1536})
    assert "validated checkpoint(s) at 512 steps" in capsys.readouterr().err
    with open(run / "eval.csv", newline="") as f:
        after = list(csv.DictReader(f))
    assert [r["steps"] for r in after] == ["512", "1024", "1536"]
    # The same validation row; its training wall time and phases are unknown once lost (nan).
    timed = ("wall_s", *PHASE_COLUMNS)
    assert {k: v for k, v in after[0].items() if k not in timed} == {
        k: v for k, v in rows[0].items() if k not in timed}
    assert all(after[0][k] == "nan" for k in timed)
    for k in ("wall_s", "collect_s", "validate_s"):  # they go on from the first process's
        assert float(after[2][k]) > float(rows[1][k]), k
    # The resumed 1536-step row is written before that rollout's update: none yet in it.
    assert float(after[2]["update_s"]) == float(rows[1]["update_s"])


def test_resume_keeps_the_saved_budget_and_settings(tiny_run, tmp_path, capsys):
    """A default config passed on resume does not turn a 1,024-step run into 3 M steps."""
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    train(TrainConfig(), run, resume=True)
    assert [s for s, _ in list_checkpoints(run)] == [512, 1024]
    assert json.loads((run / "manifest.json").read_text())["config"]["total_timesteps"] == 1024
    assert "saved config" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"keeps its own \['n_envs'\]"):
        train(TrainConfig(), run, resume=True, overrides={"n_envs": 8})


def test_a_resumed_run_names_the_step_it_really_ends_at(tiny_run, tmp_path, capsys,
                                                        monkeypatch):
    """Resumed at 1,024 with a budget of 1,600: whole rollouts of 512 end it at 2,048, and the
    message and the progress bar's total say so (not 1,600, nor 576 left)."""
    import importlib

    train_module = importlib.import_module("agents.train")
    totals = []
    real = train_module._progress_bar

    def spy(end):
        totals.append(end)
        return real(end)

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    monkeypatch.setattr(train_module, "_progress_bar", spy)
    train(TrainConfig(**TINY_TRAIN), run, resume=True,
          overrides={"total_timesteps": 1600, "progress": True})
    assert "this run ends at 2,048 steps (budget 1,600)" in capsys.readouterr().err
    assert totals == [2048] and list_checkpoints(run)[-1][0] == 2048
    assert train_module.run_end(TrainConfig(**TINY_TRAIN), 0) == 1024


def test_budget_below_one_rollout_is_an_error():
    with pytest.raises(ValueError, match="below one rollout"):
        TrainConfig(**{**TINY_TRAIN, "total_timesteps": 1})


def test_unknown_scenario_fails_when_the_config_is_built():
    """Before any folder exists (the CLI test checks that none is left behind)."""
    with pytest.raises(ValueError, match="unknown scenario 'nosuch'"):
        TrainConfig(**{**TINY_TRAIN, "scenario": "nosuch"})


def test_a_fresh_run_into_a_run_folder_is_refused(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    before = sorted(p.name for p in run.iterdir())
    with pytest.raises(ValueError, match="already holds a training run.*--resume"):
        train(TrainConfig(**TINY_TRAIN), run)
    assert sorted(p.name for p in run.iterdir()) == before


def test_resume_rejects_unknown_options_and_the_validation_set(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    with pytest.raises(ValueError, match="unknown training option"):
        train(TrainConfig(), run, resume=True, overrides={"total_timestep": 9})
    with pytest.raises(ValueError, match="keeps its own \\['eval_episodes'\\]"):
        train(TrainConfig(), run, resume=True, overrides={"eval_episodes": 5})


def test_validation_seeds_may_not_be_test_seeds():
    with pytest.raises(ValueError, match="eval_seed"):
        TrainConfig(**{**TINY_TRAIN, "eval_seed": 1_000_000})


def test_ctrl_c_writes_a_checkpoint_that_resumes(tmp_path, monkeypatch, capsys):
    from stable_baselines3 import PPO

    calls = []
    real = PPO.train

    def interrupted_after_one_update(self):
        real(self)
        calls.append(self.num_timesteps)
        if len(calls) == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(PPO, "train", interrupted_after_one_update)
    cfg = TrainConfig(**{**TINY_TRAIN, "checkpoint_every": 1024})
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path)
    assert [s for s, _ in list_checkpoints(tmp_path)] == [512]  # not lost: saved on Ctrl-C
    assert "interrupted" in capsys.readouterr().err
    train(cfg, tmp_path, resume=True)
    assert [s for s, _ in list_checkpoints(tmp_path)] == [512, 1024]
