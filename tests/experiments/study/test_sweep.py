"""``quadfibs sweep`` on a local Ray cluster with tiny budgets: trials are run folders,
finished ones are skipped, a failing one is reported and the others still finish."""

from __future__ import annotations

import json

import pytest

from experiments.cli.main import EXIT_USAGE, main

# One local Ray cluster at a time: every test of this module runs on one xdist worker.
pytestmark = pytest.mark.xdist_group("ray")

TOML = ('[train]\nscenario = "hover"\ntotal_timesteps = 256\nn_envs = 2\nn_steps = 64\n'
        'batch_size = 64\nn_epochs = 1\neval_episodes = 1\ncheckpoint_every = 128\n'
        'net_arch = [8]\n')


@pytest.fixture(scope="module", autouse=True)
def _ray_workers_at_normal_priority():
    """Ray starts its workers at niceness 15: beside the other xdist worker's tests (nice 0)
    on two cores they got a few per cent of a core, and a 4-trial sweep took minutes."""
    import os

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAY_worker_niceness", os.environ.get("RAY_worker_niceness", "0"))
        yield


@pytest.fixture(scope="module")
def _ray_down_after_this_module():
    yield
    import ray

    ray.shutdown()


@pytest.fixture
def shared_ray(_ray_down_after_this_module, tiny_run):
    """A local Ray cluster kept for the tests of this module that only run trials on one.

    Started as :func:`experiments.study.sweep.sweep` would start it (two workers), so a sweep finds
    Ray initialised and uses it; its idle worker processes, torch and the kernels loaded, are
    reused by the next trial. The tests with ``own_ray`` check a sweep that starts and stops
    its own cluster. ``tiny_run`` (a training run on hover, as the trials are) has compiled
    the simulation kernels into numba's cache by then: with a cold cache, every new worker
    process would compile them itself, two at once.
    """
    import ray

    from experiments.study.sweep import SweepConfig, ray_init_kwargs

    if not ray.is_initialized():
        ray.init(**ray_init_kwargs(SweepConfig(workers=2)))
    return ray


@pytest.fixture
def own_ray():
    """No Ray running when the test starts: its sweep starts (or joins) and stops its own."""
    import ray

    ray.shutdown()
    yield ray


def test_sweep_runs_skips_and_survives_a_failing_trial(tmp_path, capsys, shared_ray):
    from agents.train import list_checkpoints

    config = tmp_path / "tiny.toml"
    config.write_text(TOML)
    out = tmp_path / "sweep"
    # Trial errors/seed-1 cannot be written (its folder is a file): it fails, the rest run.
    (out / "errors").mkdir(parents=True)
    (out / "errors" / "seed-1").write_text("in the way")
    args = ["sweep", "--config", str(config), "--seeds", "0", "1", "--out", str(out),
            "--variants", "full", "errors", "--workers", "2", "--no-aggregate"]
    assert main(args) == 1
    assert shared_ray.is_initialized()  # a Ray the caller started is used and left running
    report = json.loads((out / "sweep.json").read_text())
    status = {t["trial"]: t["status"] for t in report["trials"]}
    assert status == {"full/seed-0": "done", "full/seed-1": "done", "errors/seed-0": "done",
                      "errors/seed-1": "failed"}
    failed = next(t for t in report["trials"] if t["status"] == "failed")
    assert "is a file" in failed["error"]
    for name in ("full/seed-0", "full/seed-1", "errors/seed-0"):
        run = out / name
        assert [s for s, _ in list_checkpoints(run)] == [128, 256]
        assert (run / "selected_policy.pt").exists() and (run / "manifest.json").exists()
    manifest = json.loads((out / "errors/seed-0/manifest.json").read_text())
    assert manifest["config"]["observation"] == "errors" and manifest["config"]["seed"] == 0
    assert manifest["config"]["torch_threads"] == 1
    # Re-run with the obstacle gone: finished trials are skipped, the failed one runs.
    (out / "errors" / "seed-1").unlink()
    before = (out / "full/seed-0/rl_model_256_steps.zip").stat().st_mtime_ns
    assert main(args) == 0
    report = json.loads((out / "sweep.json").read_text())
    status = {t["trial"]: t["status"] for t in report["trials"]}
    assert status["full/seed-0"] == "skipped (finished)" and status["errors/seed-1"] == "done"
    assert (out / "full/seed-0/rl_model_256_steps.zip").stat().st_mtime_ns == before
    assert "4 trials: 4 finished, 0 failed" in capsys.readouterr().out


def test_sweep_bad_arguments_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["sweep", "--variants", "pixels", "--out", str(tmp_path)])
    assert info.value.code == EXIT_USAGE
    config = tmp_path / "tiny.toml"
    config.write_text(TOML)
    assert main(["sweep", "--config", str(config), "--seeds", "1", "1",
                 "--out", str(tmp_path / "s")]) == EXIT_USAGE
    assert "distinct" in capsys.readouterr().err


def test_sweep_resumes_an_interrupted_trial(tmp_path, monkeypatch, shared_ray):
    from stable_baselines3 import PPO

    from agents.train import TrainConfig, list_checkpoints, load_toml, train
    from experiments.study.sweep import SweepConfig, status, sweep

    config = tmp_path / "tiny.toml"
    config.write_text(TOML)
    cfg = SweepConfig(base=TrainConfig.from_dict(load_toml(config)), seeds=(0,),
                      variants=("full",), out=tmp_path / "sweep", workers=1)
    trial = cfg.trials()[0]
    real = PPO.train

    def interrupted(self):
        real(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(PPO, "train", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(trial.config, trial.folder)
    monkeypatch.setattr(PPO, "train", real)
    assert status(trial) == "partial"
    first = (trial.folder / "rl_model_128_steps.zip").stat().st_mtime_ns
    [result] = sweep(cfg)
    assert result["status"] == "done" and result["resumed"] is True
    assert result["resumed_from_steps"] == 128          # the driver prints and records it
    recorded = json.loads((cfg.out / "sweep.json").read_text())["trials"][0]
    assert recorded["resumed_from_steps"] == 128
    assert [s for s, _ in list_checkpoints(trial.folder)] == [128, 256]
    assert (trial.folder / "rl_model_128_steps.zip").stat().st_mtime_ns == first
    assert status(trial) == "done"


def test_aggregate_scores_runs_and_joins_the_compare_report(tmp_path, shared_ray):
    from experiments.evaluation import stats
    from experiments.study.sweep_scores import AggregateConfig, aggregate

    config = tmp_path / "tiny.toml"
    config.write_text(TOML)
    out = tmp_path / "sweep"
    assert main(["sweep", "--config", str(config), "--seeds", "0", "1", "--out", str(out),
                 "--variants", "full", "errors",
                 "--workers", "2", "--no-aggregate"]) == 0
    result = aggregate(AggregateConfig(sweep=out, scenarios=("hover",), episodes=3))
    recs = {r["variant"]: r for r in result["records"]}
    assert set(recs) == {"full", "errors", "full − errors"}
    full = recs["full"]
    assert full["runs"] == ["seed-0", "seed-1"] and full["episodes"] == 3
    means = full["score_3d_iqm_over_runs"]["run_means"]
    assert full["score_3d_iqm_over_runs"]["estimate"] == pytest.approx(stats.iqm(means))
    assert len(full["mcnemar_p_vs_zero_per_run"]) == 2
    assert full["runs_significantly_less_successful_than_zero"] in (0, 1, 2)
    # Every fixed contender, the tuned fuzzy included, is paired with the runs.
    for ref in ("zero", "fuzzy", "fuzzy-tuned"):
        assert full[f"vs_{ref}"]["runs"] == 2
    harm = {v["variant"]: v for v in result["harm"]["variants"]}
    assert set(harm) == {"full", "errors"} and len(harm["full"]["per_run"]) == 2
    assert set(harm["full"]["passed"]) == {"rmse_x_not_above_bare_ibs",
                                           "rmse_y_not_above_bare_ibs",
                                           "step_excursion_not_above_bare_ibs",
                                           "smoothness_not_above_fuzzy"}
    shipped = result["shipped_candidate"]
    assert shipped["trial"].split("/")[0] in ("full", "errors") and shipped["candidates"] == 4
    assert "agents.selection.RULE" in shipped["why"]
    on_disk = json.loads((out / "aggregate.json").read_text())
    assert on_disk["records"][0]["scenario"] == "hover"
    section = (out / "sweep.md").read_text()
    assert "## Training runs (sweep)" in section and "| hover | full | 2 |" in section
    # Every markdown table is well formed: as many cells in each row as in its header.
    lines = section.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("|---"):
            width = lines[i - 1].count("|")
            assert line.count("|") == width, (lines[i - 1], line)
            for row in lines[i + 1:]:
                if not row.startswith("|"):
                    break
                assert row.count("|") == width, row
    assert (out / "figures" / "learning_curves.png").stat().st_size > 1000
    cmp = tmp_path / "cmp"
    assert main(["compare", "--scenarios", "hover", "--episodes", "2", "--no-map",
                 "--policy", str(out / "full/seed-0/selected_policy.pt"), "--sweep", str(out),
                 "--out", str(cmp)]) == 0
    assert "## Training runs (sweep)" in (cmp / "report.md").read_text()


def _fake_run(folder, rows, selected, scenario="train"):
    """A run folder holding only what the selection rules read: eval.csv and the selection."""
    folder.mkdir(parents=True)
    lines = ["steps,score_3d,success_rate,zero_score_3d,fuzzy_score_3d,zero_success_rate,"
             "fuzzy_success_rate"]
    lines += [f"{st},{sc},{ok},1.0,0.8,{ibs},1.0" for st, sc, ok, ibs in rows]
    (folder / "eval.csv").write_text("\n".join(lines) + "\n")
    meta = {"steps": selected, "selected_by": "rule",
            "config": {"scenario": scenario, "eval_seed": 2_000_000, "eval_episodes": 256}}
    (folder / "selected_policy.json").write_text(json.dumps({"meta": meta}))
    return {"trial": f"{folder.parent.name}/{folder.name}", "folder": str(folder),
            "status": "done"}


def test_a_checkpoint_less_successful_than_bare_ibs_is_not_selected(tmp_path):
    from agents.validation import select_checkpoint

    run = tmp_path / "v" / "seed-0"
    _fake_run(run, [(1, 0.5, 0.98, 1.0), (2, 0.7, 1.0, 1.0), (3, 0.6, 1.0, 1.0),
                    (4, 0.6, 1.0, 1.0)], 4)
    assert select_checkpoint(run)[0] == 3  # 0.5 fails 2 %; of the rest the lowest, the earlier
    other = tmp_path / "w" / "seed-0"
    _fake_run(other, [(1, 0.5, 0.9, 1.0), (2, 0.4, 0.95, 1.0)], 2)
    assert select_checkpoint(other)[0] == 2  # none as successful as IBS: the lowest score


def test_the_shipped_run_is_chosen_across_variants_by_the_stated_rule(tmp_path):
    from experiments.study.sweep_scores import SHIPPING_RULE, select_shipped

    trials = [_fake_run(tmp_path / "a" / "seed-0", [(1, 0.40, 0.99, 1.0)], 1),
              _fake_run(tmp_path / "b" / "seed-0", [(1, 0.55, 1.0, 1.0)], 1),
              _fake_run(tmp_path / "b" / "seed-1", [(1, 0.50, 1.0, 1.0)], 1)]
    best = select_shipped(trials)
    assert best["trial"] == "b/seed-1" and best["why"] == SHIPPING_RULE
    assert select_shipped(trials, variants=("a",))["why"].endswith("the lowest score")
    odd = [*trials, _fake_run(tmp_path / "d" / "seed-0", [(1, 0.45, 1.0, 0.99)], 1)]
    with pytest.raises(ValueError, match="bare IBS's validation success differs"):
        select_shipped(odd)
    trials.append(_fake_run(tmp_path / "c" / "seed-0", [(1, 0.3, 1.0, 1.0)], 1, "train-air"))
    with pytest.raises(ValueError, match="validated on different episodes"):
        select_shipped(trials)


def test_a_relative_sweep_folder_is_made_absolute_on_the_driver(tmp_path, monkeypatch):
    from experiments.study.sweep import SweepConfig

    monkeypatch.chdir(tmp_path)
    cfg = SweepConfig(out="runs/rel")
    assert cfg.out == tmp_path / "runs" / "rel" and cfg.out.is_absolute()
    assert all(t.folder.is_absolute() for t in cfg.trials())


def test_a_node_without_the_shared_folder_or_with_other_code_refuses(tmp_path, monkeypatch):
    from experiments.study import sweep as sw

    out = tmp_path / "sweep"
    check = sw.write_node_check(out)
    assert sw.node_mismatch(out, check) is None
    other = tmp_path / "elsewhere"            # a node whose disk does not hold the folder
    msg = sw.node_mismatch(other, check)
    assert "does not see the driver's sweep folder" in msg and "shared filesystem" in msg
    monkeypatch.setattr(sw, "code_digest", lambda: "0" * 64)
    assert "runs other QuadFIBS code" in sw.node_mismatch(out, check)
    trial = sw.SweepConfig(out=other, seeds=(0,), variants=("full",)).trials()[0]
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    res = sw._run_trial(trial, check)
    assert "NUMBA_NUM_THREADS" not in __import__("os").environ   # refused before any setup
    assert res["status"] == "failed" and "does not see" in res["error"]
    assert not trial.folder.exists()          # refused before any training


def test_a_trial_whose_worker_dies_is_reported_and_the_others_finish(tmp_path, monkeypatch,
                                                                      shared_ray):
    """A lost worker (os._exit here; an OOM kill or a lost node on a cluster) is one failed
    trial with Ray's reason, not a crashed sweep."""
    from agents.train import TrainConfig, load_toml
    from experiments.study import sweep as sweep_module

    real = sweep_module._run_trial

    def dies_on_seed_1(trial, check=None):
        if trial.seed == 1:
            import os

            os._exit(3)
        return real(trial, check)

    monkeypatch.setattr(sweep_module, "_run_trial", dies_on_seed_1)
    config = tmp_path / "tiny.toml"
    config.write_text(TOML)
    cfg = sweep_module.SweepConfig(base=TrainConfig.from_dict(load_toml(config)), seeds=(0, 1),
                                   variants=("full",), out=tmp_path / "sweep", workers=2)
    results = {r["trial"]: r for r in sweep_module.sweep(cfg)}
    assert results["full/seed-0"]["status"] == "done"
    assert results["full/seed-1"]["status"] == "failed"
    assert "Error" in results["full/seed-1"]["error"]


def test_ctrl_c_on_the_driver_checkpoints_every_running_trial(tmp_path, capsys, own_ray):
    """Ctrl-C: each running Ray task is cancelled (KeyboardInterrupt inside it) and writes a
    checkpoint at its current step. The periodic checkpoint never comes in this run, so the
    checkpoint on disk is the interrupt's; sweep.json says where each trial stopped."""
    import _thread
    import signal
    import threading
    import time

    from agents.train import TrainConfig, list_checkpoints, load_toml
    from experiments.evaluation.report import make_console
    from experiments.study.sweep import SweepConfig, status, sweep

    config = tmp_path / "tiny.toml"
    # A budget the trial would finish in about a minute: a lost interrupt fails the test
    # (status "done") instead of hanging it.
    config.write_text(TOML.replace("total_timesteps = 256", "total_timesteps = 400_000")
                      .replace("checkpoint_every = 128", "checkpoint_every = 5_000_000"))
    cfg = SweepConfig(base=TrainConfig.from_dict(load_toml(config)), seeds=(0,),
                      variants=("full",), out=tmp_path / "sweep", workers=1)
    [trial] = cfg.trials()

    def interrupt_once_training():
        deadline = time.monotonic() + 240
        while not (trial.folder / "references.json").exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(3.0)  # inside model.learn by now
        _thread.interrupt_main()

    # A process started in the background by a non-interactive shell (nohup …&, some CI
    # runners) inherits SIGINT ignored, and then interrupt_main does nothing: install
    # Python's own handler for the test, as an interactive terminal has it.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        threading.Thread(target=interrupt_once_training, daemon=True).start()
        with pytest.raises(KeyboardInterrupt):
            sweep(cfg, make_console())
    finally:
        signal.signal(signal.SIGINT, previous)
    assert not own_ray.is_initialized()  # the cluster the sweep started is stopped
    ckpts = list_checkpoints(trial.folder)
    assert len(ckpts) == 1 and 0 < ckpts[0][0] < 400_000
    recorded = json.loads((cfg.out / "sweep.json").read_text())["trials"][0]
    assert recorded["status"] == "interrupted"
    assert recorded["checkpoint_steps"] == ckpts[0][0]
    assert status(trial) == "partial"
    out = capsys.readouterr().out
    assert f"checkpoint at {ckpts[0][0]:,} steps" in out and "rerun the same command" in out


def test_a_two_node_cluster_runs_a_sweep_with_a_relative_folder(tmp_path, monkeypatch,
                                                                own_ray):
    """Two Ray nodes (ray.cluster_utils.Cluster, one CPU each) on this machine: the trials
    spread over both, the relative --out lands where the driver meant, and a rerun skips them."""
    from ray.cluster_utils import Cluster

    from agents.train import TrainConfig, load_toml
    from experiments.study.sweep import SweepConfig, sweep

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    try:
        monkeypatch.chdir(tmp_path)
        config = tmp_path / "tiny.toml"
        config.write_text(TOML)
        cfg = SweepConfig(base=TrainConfig.from_dict(load_toml(config)), seeds=(0, 1),
                          variants=("full",), out="rel/sweep", address=cluster.address)
        results = sweep(cfg)
        assert [r["status"] for r in results] == ["done", "done"]
        assert len({r["node"] for r in results}) == 2, results
        assert (tmp_path / "rel/sweep/full/seed-1/selected_policy.pt").exists()
        again = sweep(cfg)
        assert [r["status"] for r in again] == ["skipped (finished)"] * 2
    finally:
        import ray

        ray.shutdown()
        cluster.shutdown()
