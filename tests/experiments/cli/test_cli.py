"""The ``quadfibs`` command driven in-process through ``experiments.cli.main.main``."""

from __future__ import annotations

import json
import math
import pathlib
import textwrap

import numpy as np
import pytest

from experiments.cli.main import EXIT_USAGE, main
from experiments.compensators import DEFAULT_CONTENDERS
from quad_env.episodes.scenarios import PAPER_SCENARIOS
from tests.writes import no_temp_files as _no_temp_files
from tests.writes import write_half_then_fail as _write_half_then_fail

SUBCOMMANDS = ("paper", "scenarios", "evaluate", "compare", "render", "train", "bench", "sweep",
               "tune", "tune-fuzzy")
SUMMARY_KEYS = ("compensator", "scenario", "episodes", "successes", "success_rate",
                "success_ci95", "score_3d_mean", "score_3d_mean_ci95", "score_3d_iqm",
                "score_3d_iqm_ci95", "unreliable", "episodes_common", "rmse_3d_common_mean")
PAIRED_KEYS = ("pairs", "score_3d_diff_mean", "score_3d_diff_mean_ci95", "score_3d_diff_iqm",
               "score_3d_diff_iqm_ci95", "probability_of_improvement",
               "probability_of_improvement_ci95", "success_rate_diff", "mcnemar_p",
               "mcnemar_p_holm", "success_rate_diff_ci95", "both_completed",
               "tracking_diff_mean", "tracking_diff_mean_ci95", "tracking_diff_iqm",
               "tracking_p", "tracking_p_holm", "holm", "safety_verdict", "tracking_verdict",
               "verdict")


def _strict_json(path: pathlib.Path):
    """Parse as a strict parser would: NaN, Infinity and -Infinity are not JSON."""
    def reject(token):
        raise AssertionError(f"{path.name} holds the non-JSON token {token}")
    return json.loads(path.read_text(), parse_constant=reject)


def _evaluate(out, *extra: str) -> int:
    return main(["evaluate", "--scenario", "hover", "--episodes", "1", "--out", str(out),
                 *extra])


def _one_line_error(capsys, command: str, *fragments: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"quadfibs {command}: error: "), err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, err
    return err


# --------------------------------------------------------------------------- help


def test_top_level_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in SUBCOMMANDS:
        assert name in out


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_subcommand_help(command, capsys):
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    assert f"quadfibs {command}" in capsys.readouterr().out


def test_train_help_shows_the_config_field_docs(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--total-timesteps" in out and "Environment steps to train for" in out
    assert "--net-arch" in out and "--progress" in out and "--no-progress" in out


def test_no_subcommand_is_a_usage_error():
    with pytest.raises(SystemExit) as info:
        main([])
    assert info.value.code == EXIT_USAGE


@pytest.mark.parametrize("argv", [["evaluate", "--episodes", "many"], ["compare", "--bogus"],
                                  ["pixels"]])
def test_argparse_errors_come_first_in_one_line(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == EXIT_USAGE
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[0].startswith("quadfibs") and ": error: " in lines[0], lines
    assert len(lines) == 2 and lines[1].endswith("--help)"), lines


# --------------------------------------------------------------------------- evaluate


def test_evaluate_writes_episodes_and_summary(tmp_path):
    assert _evaluate(tmp_path, "--compensator", "fuzzy") == 0
    lines = (tmp_path / "episodes.csv").read_text().splitlines()
    assert len(lines) == 2
    header = lines[0].split(",")
    assert header[:3] == ["scenario", "compensator", "seed"]
    assert lines[1].startswith("hover,fuzzy,1000000,")
    records = _strict_json(tmp_path / "summary.json")
    assert isinstance(records, list) and len(records) == 1
    rec = records[0]
    for key in SUMMARY_KEYS:
        assert key in rec, key
    assert (rec["compensator"], rec["scenario"], rec["episodes"]) == ("fuzzy", "hover", 1)
    assert rec["compensator_spec"] == "fuzzy"
    assert 0.0 < rec["score_3d_mean"] < 0.5
    assert rec["score_3d_iqm"] == pytest.approx(rec["score_3d_mean"])  # one episode
    assert rec["score_3d_mean_ci95"] == [None, None]  # undefined for one episode: null
    assert rec["unreliable"] is True
    assert (rec["successes"], rec["success_rate"]) == (1, 1.0)
    # Wilson for 1 of 1: [1 / (1 + z²), 1].
    assert rec["success_ci95"] == pytest.approx([1 / (1 + 1.959964**2), 1.0], abs=1e-6)
    _no_temp_files(tmp_path)


def test_evaluate_is_reproducible(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert _evaluate(a, "--compensator", "zero", "--seed", "3") == 0
    assert _evaluate(b, "--compensator", "zero", "--seed", "3") == 0
    assert _evaluate(c, "--compensator", "zero", "--seed", "4") == 0
    assert (a / "summary.json").read_bytes() == (b / "summary.json").read_bytes()
    assert (a / "episodes.csv").read_bytes() == (b / "episodes.csv").read_bytes()
    assert (a / "episodes.csv").read_bytes() != (c / "episodes.csv").read_bytes()


def test_evaluate_a_trained_policy(tiny_run, tmp_path):
    assert _evaluate(tmp_path, "--compensator", f"ppo:{tiny_run / 'policy.pt'}") == 0
    rec = _strict_json(tmp_path / "summary.json")[0]
    assert rec["compensator"] == "ppo"
    assert math.isfinite(rec["score_3d_mean"])


@pytest.mark.parametrize("args,fragments", [
    (["--compensator", "pid"], ("unknown compensator 'pid'", "zero", "fuzzy", "ppo")),
    (["--scenario", "mars"], ("unknown scenario 'mars'", "hover", "paper-wind")),
    (["--compensator", "ppo:/nonexistent.pt"], ("/nonexistent.pt", "not found")),
    (["--compensator", "ppo:/nonexistent/run"], ("not found",)),
], ids=["compensator", "scenario", "checkpoint", "checkpoint-dir"])
def test_evaluate_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args, fragments):
    assert main(["evaluate", "--episodes", "1", "--out", str(tmp_path), *args]) == EXIT_USAGE
    _one_line_error(capsys, "evaluate", *fragments)
    assert not (tmp_path / "summary.json").exists()


@pytest.mark.parametrize("args", [["--episodes", "0"], ["--episodes", "-3"],
                                  ["--episodes", "two"], ["--seed", "x"], ["--bogus"]])
def test_evaluate_bad_argument_values_are_argparse_errors(tmp_path, capsys, args):
    with pytest.raises(SystemExit) as info:
        main(["evaluate", "--scenario", "hover", "--out", str(tmp_path), *args])
    assert info.value.code == EXIT_USAGE
    assert "error" in capsys.readouterr().err


def test_evaluate_corrupted_checkpoint_exits_2(tiny_run, tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes((tiny_run / "policy.pt").read_bytes()[:100])
    (tmp_path / "bad.json").write_text((tiny_run / "policy.json").read_text())
    assert _evaluate(tmp_path / "out", "--compensator", f"ppo:{bad}") == EXIT_USAGE
    _one_line_error(capsys, "evaluate", "corrupted")


def test_evaluate_pickled_objects_are_not_a_policy(tiny_run, tmp_path, capsys):
    import torch

    bad = tmp_path / "objects.pt"
    torch.save({"layer": {1, 2, 3}, "fn": print}, bad)
    (tmp_path / "objects.json").write_text((tiny_run / "policy.json").read_text())
    assert _evaluate(tmp_path / "out", "--compensator", f"ppo:{bad}") == EXIT_USAGE
    err = _one_line_error(capsys, "evaluate", "not a weights-only policy")
    assert "weights_only" not in err and "trust" not in err


def test_evaluate_random_bytes_checkpoint_gives_one_line(tiny_run, tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(np.random.default_rng(0).bytes(4096))
    (tmp_path / "bad.json").write_text((tiny_run / "policy.json").read_text())
    assert _evaluate(tmp_path / "out", "--compensator", f"ppo:{bad}") == EXIT_USAGE
    err = _one_line_error(capsys, "evaluate", "not a weights-only policy")
    assert "weights_only" not in err  # never torch's advice to unpickle it anyway


def test_evaluate_ppo_without_a_path(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _evaluate(tmp_path / "out", "--compensator", "ppo:") == EXIT_USAGE
    _one_line_error(capsys, "evaluate", "needs a path")


# --------------------------------------------------------------------------- compare


def test_compare_writes_summary_paired_report_and_bars(tiny_run, tmp_path):
    out = tmp_path / "cmp"
    rc = main(["compare", "--scenarios", "hover", "--episodes", "2", "--no-map",
               "--policy", str(tiny_run / "policy.pt"), "--out", str(out)])
    assert rc == 0
    records = _strict_json(out / "summary.json")
    assert [r["compensator"] for r in records] == list(DEFAULT_CONTENDERS)
    assert DEFAULT_CONTENDERS == ("zero", "fuzzy", "fuzzy-tuned", "dob", "dob-tuned", "ppo",
                                  "ppo-dob", "dob-imu", "basis", "ppo-asym", "student")
    for r in records:
        assert r["episodes"] == 2
        for key in SUMMARY_KEYS:
            assert key in r
        lo, hi = r["score_3d_mean_ci95"]
        assert lo <= r["score_3d_mean"] <= hi
        assert r["unreliable"] is True and r["common_unreliable"] is True  # 2 < 10 episodes
    paired = _strict_json(out / "paired.json")
    assert sorted((p["compensator"], p["against"]) for p in paired) == sorted(
        (a, b) for i, a in enumerate(DEFAULT_CONTENDERS)
        for b in DEFAULT_CONTENDERS[:i])  # each pair once, against those before it
    for p in paired:
        for key in PAIRED_KEYS:
            assert key in p, key
        assert p["mcnemar_p"] == 1.0  # hover: every compensator completes every episode
        assert p["safety_verdict"] == "not distinguishable"
        # Holm within the claims family (learned against hand-designed) only.
        learned = {"ppo", "ppo-dob", "basis", "ppo-asym", "student"}
        assert p["holm"] is ((p["compensator"] in learned) != (p["against"] in learned))
        assert (p["mcnemar_p_holm"] == 1.0) if p["holm"] else p["mcnemar_p_holm"] is None
    report = (out / "report.md").read_text()
    assert report.startswith("# quadfibs compare")
    assert "## What it found" in report and "**hover** (2 episodes)" in report
    assert "| hover | ppo |" in report and "bars_score_3d.png" in report
    assert "†" in report  # 2 episodes: flagged unreliable
    assert (out / "figures" / "bars_score_3d.png").stat().st_size > 1000
    assert (out / "figures" / "performance_profiles.png").stat().st_size > 1000
    assert not (out / "robustness_map.json").exists()
    episodes = (out / "episodes.csv").read_text().splitlines()
    assert len(episodes) == 1 + len(DEFAULT_CONTENDERS) * 2
    # Paired design: evaluation seeds start at 1 000 000.
    assert {line.split(",")[2] for line in episodes[1:]} == {"1000000", "1000001"}
    _no_temp_files(out)


def test_compare_prints_a_short_summary_ending_with_the_report(tmp_path, capsys):
    """Three families, every default contender: per family each one's mean score and success
    rate, the lowest marked, the headline, the report's path last — at most 60 lines (the
    full tables were 155), one progress line per family in a log."""
    from experiments.evaluation.report import headline_lines

    out = tmp_path / "cmp"
    families = ("paper-nominal", "hover", "eval-heavy")
    assert main(["compare", "--scenarios", *families, "--episodes", "4", "--no-map",
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    lines = (captured.out + captured.err).splitlines()
    assert len(lines) <= 60, "\n".join(lines)
    assert lines[-1] == f"report: {out / 'report.md'}"
    text = captured.out
    progress = [line for line in lines if " contenders × " in line]
    n = len(DEFAULT_CONTENDERS)
    assert [line.split(":")[0] for line in progress] == [f"{n} contenders × {s}" for s in families]
    header = next(line for line in lines if line.startswith("family"))
    assert header.split() == ["family", *DEFAULT_CONTENDERS]
    for family in families:
        row = next(line for line in lines if line.startswith(family + " "))
        assert len(row.split()) == 1 + len(DEFAULT_CONTENDERS) and "*" in row, row
    assert text.count("  success, n = 4") == 2 and "  success, n = 1" in text
    assert "lowest mean failure-aware score goes to" in text  # the report's headline
    assert "paired differences" not in text and "do no harm" not in text  # --tables' own
    assert "IQM" not in text and "excursion" not in text
    # A headline too long for its lines ends with where the rest is.
    records = _strict_json(out / "summary.json")
    paired = _strict_json(out / "paired.json")
    short = headline_lines(records, paired, width=40, budget=4)
    assert short[-1].startswith("(the rest of the findings: report.md")
    assert sum(len(textwrap.wrap(x, 40)) for x in short[:-1]) <= 3


def test_compare_tables_prints_the_full_tables_too(tiny_run, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--scenarios", "paper-nominal", "hover", "--episodes", "2",
                 "--no-map", "--compensators", "zero", "fuzzy", "ppo",
                 "--policy", str(tiny_run / "policy.pt"), "--tables",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for title in ("quadfibs compare (", "paired differences, two-part verdict",
                  "do no harm (paper-nominal", "[m]", "IQM", "McNemar", "excursion", "†"):
        assert title in text, title  # (headers may wrap: single words)
    assert text.index("paired differences") < text.index("family ")  # the summary after
    assert text.splitlines()[-1] == f"report: {out / 'report.md'}"


def test_compare_checkpoints_learning_curve(tiny_run, tmp_path):
    out = tmp_path / "curve"
    rc = main(["compare", "--checkpoints", str(tiny_run), "--scenarios", "hover",
               "--episodes", "1", "--out", str(out)])
    assert rc == 0
    assert (out / "learning_curve.png").stat().st_size > 1000
    data = _strict_json(out / "checkpoints.json")
    assert data["scenario"] == "hover" and data["seeds"] == [1_000_000]
    assert set(data["references"]) == {"zero", "fuzzy"}
    assert [r["steps"] for r in data["records"]] == [512, 1024]
    assert all(r["run"] == str(tiny_run) for r in data["records"])
    assert all(r["success_rate"] == 1.0 for r in data["records"])
    # The 512-step checkpoint is the untrained (zero) policy: it scores as the bare IBS.
    assert data["records"][0]["score_3d_mean"] == pytest.approx(
        data["references"]["zero"]["score_3d_mean"])


def test_compare_checkpoints_defaults_to_its_own_folder(tiny_run, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["compare", "--checkpoints", str(tiny_run), "--scenarios", "hover",
                 "--episodes", "1"]) == 0
    assert (tmp_path / "results" / "learning-curve" / "checkpoints.json").exists()
    assert not (tmp_path / "results" / "compare").exists()


@pytest.mark.parametrize("command", ["evaluate", "compare", "paper"])
def test_bad_output_paths_fail_at_the_start_with_one_line(tmp_path, capsys, command):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("mine")
    extra = {"evaluate": ["--scenario", "hover", "--episodes", "1"],
             "compare": ["--scenarios", "hover", "--episodes", "1", "--no-map"],
             "paper": []}[command]
    for out, fragment in ((a_file, "is a file"), (foreign, "not a quadfibs result set")):
        assert main([command, *extra, "--out", str(out)]) == EXIT_USAGE
        _one_line_error(capsys, command, fragment)
    assert a_file.read_text() == "mine" and (foreign / "thesis.tex").read_text() == "mine"
    assert sorted(p.name for p in foreign.iterdir()) == ["thesis.tex"]


def test_interrupted_compare_keeps_the_previous_complete_set(tiny_run, tmp_path, monkeypatch,
                                                              capsys):
    from experiments.evaluation import plots

    out = tmp_path / "cmp"
    args = ["compare", "--scenarios", "hover", "--episodes", "2", "--no-map",
            "--policy", str(tiny_run / "policy.pt"), "--out", str(out)]
    assert main(args) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "performance_profiles", interrupted)
    assert main([*args[:4], "3", *args[5:]]) == 130
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp"]  # no partial set left


def test_compare_checkpoints_of_an_empty_folder(tmp_path, capsys):
    rc = main(["compare", "--checkpoints", str(tmp_path), "--scenarios", "hover",
               "--episodes", "1", "--out", str(tmp_path / "o")])
    assert rc == EXIT_USAGE
    err = _one_line_error(capsys, "compare", "no checkpoints", "rl_model_<steps>_steps.zip")
    assert "{" not in err  # no unfilled template


def test_compare_unknown_scenario(tiny_run, tmp_path, capsys):
    rc = main(["compare", "--scenarios", "atlantis", "--episodes", "1", "--no-map",
               "--policy", str(tiny_run / "policy.pt"), "--out", str(tmp_path)])
    assert rc == EXIT_USAGE
    _one_line_error(capsys, "compare", "unknown scenario 'atlantis'")


# --------------------------------------------------------------------------- paper


@pytest.fixture(scope="module")
def paper_out(tmp_path_factory) -> pathlib.Path:
    """Folder of one ``quadfibs paper`` run, read (not modified) by the tests that use it."""
    out = tmp_path_factory.mktemp("paper")
    assert main(["paper", "--out", str(out)]) == 0
    return out


@pytest.mark.xdist_group("paper")  # one worker, one paper run for both tests of its output
def test_paper_writes_summary_and_the_18_figures(paper_out):
    records = json.loads((paper_out / "summary.json").read_text())
    assert len(records) == 6
    assert {(r["scenario"], r["compensator"]) for r in records} == {
        (s, c) for s in PAPER_SCENARIOS for c in ("zero", "fuzzy")}
    for r in records:
        for key in ("rmse_x", "rmse_y", "rmse_z", "max_abs_error_xyz"):
            assert math.isfinite(r[key]) and r[key] >= 0, (r, key)
        assert r["crashed"] is False and r["termination_reason"] == ""  # the paper's runs fly
        assert r["max_abs_error_xyz"] >= max(r["rmse_x"], r["rmse_y"], r["rmse_z"])
    pngs = sorted(paper_out.rglob("*.png"))
    assert len(pngs) == 18
    for scen in PAPER_SCENARIOS:
        names = sorted(p.name for p in (paper_out / scen).glob("fig*.png"))
        assert [n[:5] for n in names] == [f"fig{k:02d}" for k in range(6, 12)]
    assert all(p.stat().st_size > 1000 for p in pngs)
    assert (paper_out / "summary.csv").read_text().startswith("scenario,compensator,rmse_x")
    _no_temp_files(paper_out)


def test_paper_bad_gains_choice(tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["paper", "--fuzzy-gains", "best", "--out", str(tmp_path)])
    assert info.value.code == EXIT_USAGE


# --------------------------------------------------------------------------- train


def test_train_through_the_cli(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--out", str(out), "--total-timesteps", "256", "--n-envs", "2",
            "--n-steps", "64", "--batch-size", "64", "--n-epochs", "1",
            "--checkpoint-every", "128", "--eval-episodes", "1", "--scenario", "hover",
            "--net-arch", "16", "16", "--no-progress"]
    assert main(args) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("trained policy") and str(out / "selected_policy.pt") in last
    cfg = json.loads((out / "manifest.json").read_text())["config"]
    assert (cfg["total_timesteps"], cfg["n_envs"], cfg["net_arch"]) == (256, 2, [16, 16])
    assert cfg["progress"] is False
    assert (out / "rl_model_128_steps.zip").exists() and (out / "rl_model_256_steps.zip").exists()
    assert (out / "policy.pt").exists()


def test_train_flags_override_the_toml_config(tmp_path):
    toml = tmp_path / "train.toml"
    toml.write_text('[train]\nscenario = "hover"\ntotal_timesteps = 9999\nn_envs = 2\n'
                    "n_steps = 64\nbatch_size = 64\nn_epochs = 1\neval_episodes = 1\n"
                    "checkpoint_every = 128\nprogress = false\nnet_arch = [8]\n")
    out = tmp_path / "run"
    assert main(["train", "--config", str(toml), "--total-timesteps", "128",
                 "--out", str(out)]) == 0
    cfg = json.loads((out / "manifest.json").read_text())["config"]
    assert (cfg["total_timesteps"], cfg["n_steps"], cfg["net_arch"]) == (128, 64, [8])


@pytest.mark.parametrize("args,fragment", [
    (["--n-envs", "0"], "n_envs"),
    (["--observation", "pixels"], "observation"),
    (["--config", "/nonexistent.toml"], "not found"),
    (["--scenario", "nosuch"], "unknown scenario 'nosuch'"),
    (["--total-timesteps", "1"], "below one rollout"),
], ids=["n-envs", "observation", "config", "scenario", "budget"])
def test_train_bad_options_exit_2(tmp_path, capsys, args, fragment):
    assert main(["train", "--out", str(tmp_path / "run"), *args]) == EXIT_USAGE
    _one_line_error(capsys, "train", fragment)
    assert not (tmp_path / "run").exists()


def test_train_out_that_is_a_file_exits_2_at_once(tmp_path, capsys):
    a_file = tmp_path / "run"
    a_file.write_text("mine")
    assert main(["train", "--out", str(a_file), "--scenario", "hover"]) == EXIT_USAGE
    _one_line_error(capsys, "train", "is a file")
    assert a_file.read_text() == "mine"


def test_train_resume_through_the_cli_keeps_the_saved_budget(tiny_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    assert main(["train", "--resume", "--out", str(run)]) == 0
    cfg = json.loads((run / "manifest.json").read_text())["config"]
    assert cfg["total_timesteps"] == 1024  # not the CLI default of 3,000,000
    assert main(["train", "--resume", "--out", str(run), "--total-timesteps", "1536",
                 "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "overridden: {'total_timesteps': 1536" in err
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["config"]["total_timesteps"] == 1536
    assert manifest["resume_overrides"]["total_timesteps"] == 1536
    assert main(["train", "--resume", "--out", str(run), "--n-envs", "8"]) == EXIT_USAGE
    _one_line_error(capsys, "train", "keeps its own ['n_envs']")


def test_train_bad_flag_type_is_an_argparse_error(tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["train", "--out", str(tmp_path), "--n-envs", "many"])
    assert info.value.code == EXIT_USAGE


# --------------------------------------------------------------------------- bench


def test_bench_prints_and_writes_json(tmp_path, monkeypatch, capsys):
    """Fast smoke test of the command around the measurements (run_bench is stubbed)."""
    from experiments.bench import throughput as bench

    rows = [{"what": "full plant + RK4", "n": 1, "value": 3e5, "unit": "physics steps/s",
             "target": 200_000},
            {"what": "vector env + fuzzy", "n": 1024, "value": 10.0,
             "unit": "simulated s / wall s", "target": 1_000},
            {"what": "closed loop", "n": 1, "value": 5.0, "unit": "physics steps/s",
             "target": None}]
    calls = []
    monkeypatch.setattr(bench, "run_bench", lambda quick, repeats: calls.append(
        (quick, repeats)) or rows)
    path = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--repeats", "1", "--json", str(path)]) == 0
    assert calls == [(True, 1)]
    data = json.loads(path.read_text())
    assert data["quick"] is True and data["rows"] == rows
    assert {"cpu", "cores", "python"} <= set(data["machine"])
    out = capsys.readouterr().out
    assert "quadfibs bench (quick)" in out and "NO" in out and "yes" in out


def test_bench_bad_repeats(tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["bench", "--repeats", "0"])
    assert info.value.code == EXIT_USAGE


@pytest.mark.slow
def test_bench_quick_runs(tmp_path):
    path = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--repeats", "1", "--json", str(path)]) == 0
    rows = json.loads(path.read_text())["rows"]
    assert [(r["what"], r["n"]) for r in rows] == [
        ("full plant + RK4", 1), ("full plant + RK4", 1024),
        ("closed loop (plant + IBS + RK4)", 1), ("closed loop (plant + IBS + RK4)", 1024),
        ("gym.make env + fuzzy", 1), ("vector env + fuzzy", 1024),
        ("vector env reset, train", 1024), ("vector env reset, train-air", 1024),
        ("vector env, zero action, airspeed wind", 1024),
        ("vector env, zero action, airspeed wind + Dryden turbulence", 1024),
        ("throughput with turbulence / without", 1024),
        ("SB3 PPO training (default config)", 32)]
    assert all(math.isfinite(r["value"]) and r["value"] > 0 for r in rows)


# --------------------------------------------------------------------------- atomic writes


def test_interrupted_evaluate_keeps_the_previous_summary(tmp_path, monkeypatch, capsys):
    assert _evaluate(tmp_path, "--compensator", "zero", "--seed", "0") == 0
    before = (tmp_path / "summary.json").read_bytes()
    hits = _write_half_then_fail(monkeypatch, KeyboardInterrupt(), ".summary.json.")
    assert _evaluate(tmp_path, "--compensator", "fuzzy", "--seed", "5") == 130
    assert hits
    assert "interrupted" in capsys.readouterr().err
    assert (tmp_path / "summary.json").read_bytes() == before
    _no_temp_files(tmp_path)


@pytest.mark.xdist_group("paper")
def test_every_result_file_is_strict_json(tiny_run, paper_out, tmp_path, monkeypatch):
    """compare (with its robustness map), paper, evaluate and a training run: no NaN tokens."""
    from experiments.evaluation import runner

    monkeypatch.setattr(runner, "ROBUSTNESS_EPISODES", 1)
    out = tmp_path / "cmp"
    assert main(["compare", "--protocol", "full", "--scenarios", "hover", "--episodes", "1",
                 "--policy", str(tiny_run / "policy.pt"), "--out", str(out)]) == 0
    assert _evaluate(tmp_path / "ev") == 0
    files = [*out.rglob("*.json"), *paper_out.rglob("*.json"),
             *(tmp_path / "ev").rglob("*.json"), *tiny_run.glob("*.json")]
    names = {p.name for p in files}
    assert {"summary.json", "paired.json", "robustness_map.json", "manifest.json",
            "references.json", "policy.json"} <= names
    for path in files:
        _strict_json(path)
    # One episode: intervals are undefined, written as null (not NaN).
    assert _strict_json(out / "summary.json")[0]["score_3d_mean_ci95"] == [None, None]


def test_commands_are_typed_functions_callable_in_process(tiny_run, tmp_path, monkeypatch):
    """No argparse, no files: the functions behind evaluate, compare and the learning curve."""
    from experiments.evaluation.runner import (
        CompareConfig,
        EvaluateConfig,
        LearningCurveConfig,
        compare,
        evaluate,
        learning_curve,
    )

    monkeypatch.chdir(tmp_path)
    ev = evaluate(EvaluateConfig(compensator="zero", scenario="hover", episodes=2, out=None))
    assert ev.record["episodes"] == 2 and ev.rollout.seeds.tolist() == [1_000_000, 1_000_001]
    cmp = compare(CompareConfig(policy=str(tiny_run / "policy.pt"), scenarios=("hover",),
                                episodes=2, out=None, robustness_map=False))
    assert [r["compensator"] for r in cmp.records] == list(DEFAULT_CONTENDERS)
    n = len(DEFAULT_CONTENDERS)
    assert len(cmp.paired) == n * (n - 1) // 2 and cmp.figures == []
    lc = learning_curve(LearningCurveConfig(runs=(tiny_run,), scenario="hover", episodes=1,
                                            out=None))
    assert [r["steps"] for r in lc.records] == [512, 1024] and lc.figure is None
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_crazyflow_side_by_side_reports_a_missing_crazyflow_clearly():
    import sys

    from experiments.bench import crazyflow as bench_crazyflow

    seconds, ends = bench_crazyflow.quadfibs_seconds(4, 2)
    assert seconds > 0.0 and ends >= 0
    with pytest.raises(RuntimeError, match="crazyflow run failed.*crazyflow"):
        bench_crazyflow.crazyflow_seconds(sys.executable, 4, 1)  # this venv has no crazyflow


@pytest.mark.parametrize("command", ["evaluate", "compare", "paper", "train"])
def test_an_unwritable_output_place_fails_at_the_start(tmp_path, capsys, monkeypatch, command):
    """As root every folder is writable, so the permission answer is simulated."""
    import os

    from quad_env import io as agents_io

    real = os.access
    locked = tmp_path / "locked"
    locked.mkdir()
    monkeypatch.setattr(agents_io.os, "access", lambda p, mode: False if str(p) == str(locked)
                        else real(p, mode))
    extra = {"evaluate": ["--scenario", "hover", "--episodes", "1"],
             "compare": ["--scenarios", "hover", "--episodes", "1", "--no-map"],
             "paper": [], "train": ["--scenario", "hover"]}[command]
    assert main([command, *extra, "--out", str(locked / "out")]) == EXIT_USAGE
    _one_line_error(capsys, command, "cannot write in")
    assert list(locked.iterdir()) == []


def test_result_sets_never_replace_what_appeared_meanwhile_or_the_working_folder(tmp_path,
                                                                                 monkeypatch):
    from quad_env.io import atomic_dir

    out = tmp_path / "set"
    with pytest.raises(ValueError, match="kept at"):
        with atomic_dir(out) as tmp:
            (tmp / "summary.json").write_text("{}")
            out.mkdir()
            (out / "thesis.tex").write_text("mine")  # written while the run worked
    assert (out / "thesis.tex").read_text() == "mine"
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("set.new-")]
    assert len(kept) == 1 and (kept[0] / "summary.json").exists()
    monkeypatch.chdir(tmp_path)
    for bad, fragment in ((".", "working folder"), ("..", "working folder")):
        with pytest.raises(ValueError, match=fragment):
            with atomic_dir(bad):
                pass
    link = tmp_path / "link"
    link.symlink_to(out)
    with pytest.raises(ValueError, match="symbolic link"):
        with atomic_dir(link):
            pass


def test_compare_takes_a_list_of_contenders_each_paired_with_those_before(tiny_run, tmp_path):
    out = tmp_path / "cmp4"
    assert main(["compare", "--scenarios", "hover", "--episodes", "2", "--no-map",
                 "--compensators", "zero", "fuzzy", "fuzzy-paper", "ppo",
                 "--policy", str(tiny_run / "policy.pt"), "--out", str(out)]) == 0
    paired = _strict_json(out / "paired.json")
    assert [(p["compensator"], p["against"]) for p in paired] == [
        ("fuzzy", "zero"), ("fuzzy-paper", "zero"), ("fuzzy-paper", "fuzzy"), ("ppo", "zero"),
        ("ppo", "fuzzy"), ("ppo", "fuzzy-paper")]
    assert {r["compensator"] for r in _strict_json(out / "summary.json")} == {
        "zero", "fuzzy", "fuzzy-paper", "ppo"}


@pytest.mark.skipif(not pathlib.Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_an_out_under_proc_fails_at_the_start_without_an_errno_or_temp_name(capsys):
    """Permissions say yes there (as root); only trying tells — before any episode runs."""
    assert main(["evaluate", "--scenario", "hover", "--episodes", "1",
                 "--out", "/proc/self/quadfibs-out"]) == EXIT_USAGE
    err = _one_line_error(capsys, "evaluate", "--out '/proc/self/quadfibs-out': cannot")
    assert ".partial" not in err and "Errno" not in err


def test_a_place_that_refuses_a_new_folder_fails_at_the_start(tmp_path, capsys, monkeypatch):
    """A read-only mount passes the permission check; the probe folder does not."""
    import errno
    import tempfile

    def refuse(*a, **k):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    assert main(["evaluate", "--scenario", "hover", "--episodes", "1",
                 "--out", str(tmp_path / "out")]) == EXIT_USAGE
    _one_line_error(capsys, "evaluate", "cannot create a folder in", "(Read-only file system)")


def test_negative_seeds_are_refused_before_any_progress(capsys):
    assert main(["evaluate", "--scenario", "hover", "--episodes", "2", "--seed", "-5"]) \
        == EXIT_USAGE
    captured = capsys.readouterr()
    assert "episode seeds [-5" in captured.err and captured.out == ""


def test_a_sweep_folder_without_a_scored_sweep_is_refused_before_any_episode(tmp_path, capsys,
                                                                            monkeypatch):
    from experiments.evaluation import runner

    def no_simulation(*a, **k):
        raise AssertionError("simulated before checking --sweep")

    monkeypatch.setattr(runner, "run_suite", no_simulation)
    assert main(["compare", "--scenarios", "hover", "--episodes", "2", "--no-map",
                 "--sweep", str(tmp_path), "--out", str(tmp_path / "cmp")]) == EXIT_USAGE
    _one_line_error(capsys, "compare", f"--sweep '{tmp_path}' holds no scored sweep")


def test_compare_takes_a_contender_by_import_path(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--compensators", "zero", "tests.experiments.contenders:HalfFuzzy",
                 "tests.experiments.contenders:make_still", "--scenarios", "hover",
                 "--episodes", "2", "--no-map", "--out", str(out)]) == 0
    summary = {r["compensator"]: r for r in _strict_json(out / "summary.json")}
    assert set(summary) == {"zero", "tests.experiments.contenders:HalfFuzzy",
                            "tests.experiments.contenders:make_still"}
    # The factory's zero action is bare IBS, episode for episode.
    assert summary["tests.experiments.contenders:make_still"]["score_3d_mean"] == \
        summary["zero"]["score_3d_mean"]
    assert summary["tests.experiments.contenders:HalfFuzzy"]["score_3d_mean"] != \
        summary["zero"]["score_3d_mean"]


@pytest.mark.parametrize("spec,fragment", [
    ("tests.experiments.nowhere:Thing", "cannot import module 'tests.experiments.nowhere'"),
    ("tests.experiments.contenders:Missing", "has no attribute 'Missing'"),
    ("tests.experiments.contenders:NoReset", "is not a Compensator: it needs reset()"),
    ("tests.experiments.contenders:ThreeActions", "returned shape (2, 3); needs (2, 4)"),
    ("tests.experiments.contenders:", "an import path is MODULE:ATTR"),
])
def test_a_bad_contender_is_one_line_before_any_episode(spec, fragment, capsys, monkeypatch,
                                                        tmp_path):
    from experiments.evaluation import runner

    monkeypatch.setattr(runner, "run_suite", lambda *a, **k: pytest.fail("simulated"))
    assert main(["compare", "--compensators", "zero", spec, "--scenarios", "hover",
                 "--episodes", "2", "--no-map", "--out", str(tmp_path / "c")]) == EXIT_USAGE
    _one_line_error(capsys, "compare", fragment)


def test_an_installed_entry_point_is_a_contender_by_name(monkeypatch):
    from importlib import metadata

    from experiments import compensators

    ep = metadata.EntryPoint(name="half", value="tests.experiments.contenders:HalfFuzzy",
                             group=compensators.ENTRY_POINTS)
    monkeypatch.setattr(metadata, "entry_points",
                        lambda group=None: [ep] if group == compensators.ENTRY_POINTS else [])
    comp = compensators.make_compensator("half")
    assert type(comp).__name__ == "HalfFuzzy" and comp.observation == "errors"
    with pytest.raises(ValueError, match="installed: half"):
        compensators.make_compensator("nothing-like-it")


def test_compare_config_takes_compensator_objects(tmp_path):
    from experiments.evaluation.runner import CompareConfig, compare
    from quad_env.envs.task import DEFAULT_ACTION_SCALE
    from tests.experiments.contenders import HalfFuzzy, NoReset

    result = compare(CompareConfig(compensators=("zero", HalfFuzzy(DEFAULT_ACTION_SCALE)),
                                   scenarios=("hover",), episodes=2, out=None,
                                   robustness_map=False))
    assert {r["compensator"] for r in result.records} == {"zero", "half-fuzzy"}
    with pytest.raises(TypeError, match="'NoReset' .* is not a Compensator"):
        compare(CompareConfig(compensators=("zero", NoReset()), scenarios=("hover",),
                              episodes=2, out=None, robustness_map=False))


def test_progress_in_a_log_is_plain_lines_with_the_elapsed_time(tmp_path):
    """Not a terminal (CI, | tee, nohup): one line at the start, every tenth and the end."""
    import io

    from rich.console import Console

    from experiments.progress import LineProgress, progress_display

    buf = io.StringIO()
    console = Console(file=buf, force_terminal=False, width=120)
    with progress_display(console) as progress:
        assert isinstance(progress, LineProgress)
        task = progress.add_task("2 contenders × hover", total=40)
        for _ in range(40):
            progress.advance(task, 1)
        progress.update(task, completed=40)
    lines = buf.getvalue().splitlines()
    assert lines[0] == "2 contenders × hover: 0/40"
    assert lines[-1].startswith("2 contenders × hover: 40/40 (") and lines[-1].endswith(" s)")
    assert len(lines) == 11  # the start and each tenth, the end once


def test_progress_in_a_log_can_be_one_line_per_task_when_it_ends():
    """evaluate and compare: a line per family as it finishes, not one per update."""
    import io

    from rich.console import Console

    from experiments.progress import progress_display

    buf = io.StringIO()
    console = Console(file=buf, force_terminal=False, width=120)
    with progress_display(console, step=None) as progress:
        for name in ("hover", "train"):
            task = progress.add_task(f"2 contenders × {name}", total=40)
            for _ in range(40):
                progress.advance(task, 0.5)
            progress.update(task, completed=40)
            progress.update(task, completed=40)
    lines = buf.getvalue().splitlines()
    assert [line.split(" (")[0] for line in lines] == ["2 contenders × hover: 40/40",
                                                        "2 contenders × train: 40/40"]


def test_train_takes_the_base_observers_gains_as_field_value_pairs():
    import argparse

    from experiments.cli.commands import _gain

    assert _gain("tau_xy=0.3") == ("tau_xy", 0.3)
    for bad in ("tau_xy", "tau_xy=fast"):
        with pytest.raises(argparse.ArgumentTypeError, match="FIELD=VALUE"):
            _gain(bad)


def _errors(capsys) -> str:
    """compare's error: exactly one line (a first run's compile notice aside)."""
    lines = [x for x in capsys.readouterr().err.splitlines()
             if not x.startswith("quadfibs: compiling")]
    assert len(lines) == 1, lines
    return lines[0]


def test_compare_refuses_a_request_too_large_for_the_machine_before_any_work(tmp_path, capsys):
    import time

    t0 = time.perf_counter()
    assert main(["compare", "--episodes", "1000000000", "--scenarios", "hover", "--no-map",
                 "--compensators", "zero", "--out", str(tmp_path / "cmp")]) == 2
    err = _errors(capsys)
    assert "GiB for their time series" in err, err
    assert "valid --episodes up to about" in err
    assert time.perf_counter() - t0 < 60 and not (tmp_path / "cmp").exists()


def test_a_second_compare_on_the_same_folder_is_refused_in_one_line(tmp_path, capsys):
    from quad_env.io import exclusive

    out = tmp_path / "cmp"
    with exclusive(out, "another quadfibs compare"):
        assert main(["compare", "--episodes", "1", "--scenarios", "hover", "--no-map",
                     "--compensators", "zero", "--out", str(out)]) == 2
    err = _errors(capsys)
    assert "is being written by another quadfibs compare (pid" in err, err
    assert not out.exists()
    assert main(["compare", "--episodes", "1", "--scenarios", "hover", "--no-map",
                 "--compensators", "zero", "--out", str(out)]) == 0  # released


def test_a_full_disk_is_one_line_naming_the_file(tmp_path, monkeypatch, capsys):
    import errno

    out = tmp_path / "cmp"
    hits = _write_half_then_fail(monkeypatch, OSError(errno.ENOSPC, "No space left on device",
                                                      str(out / "episodes.csv")), ".episodes.csv.")
    assert main(["compare", "--episodes", "1", "--scenarios", "hover", "--no-map",
                 "--compensators", "zero", "--out", str(out)]) == 1
    assert hits
    err = _errors(capsys)
    assert "No space left on device writing " in err, err
    assert str(out / "episodes.csv") in err and not out.exists()
    _no_temp_files(tmp_path)


def test_compare_says_how_long_is_left_after_each_family(tmp_path, capsys):
    assert main(["compare", "--episodes", "2", "--scenarios", "hover", "train", "--no-map",
                 "--compensators", "zero", "--out", str(tmp_path / "cmp")]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if " contenders × " in x]
    assert lines[0].startswith("1 contenders × hover: 2/2 (") and lines[0].endswith(" s left")
    assert lines[1].startswith("1 contenders × train: 2/2 (") and "left" not in lines[1]


@pytest.mark.parametrize(("argv", "episodes", "out", "mapped"), [
    ([], 64, "results/compare-quick", False),
    (["--protocol", "full"], 256, "results/compare", True),
    (["--protocol", "flat", "--episodes", "8", "--out", "x"], 8, "x", True),
    (["--protocol", "full", "--no-map"], 256, "results/compare", False)])
def test_compare_runs_the_quick_protocol_by_default_and_the_published_one_on_request(
        monkeypatch, argv, episodes, out, mapped):
    from experiments.evaluation import runner

    seen = {}

    def fake(cfg, console):
        seen["cfg"] = cfg
        raise SystemExit(0)

    monkeypatch.setattr(runner, "compare", fake)
    with pytest.raises(SystemExit):
        main(["compare", *argv])
    cfg = seen["cfg"]
    assert (cfg.episodes, str(cfg.out), cfg.robustness_map) == (episodes, out, mapped)
    assert cfg.protocol == (argv[1] if argv else "quick")


def test_time_left_counts_only_the_batched_families():
    """A deterministic family's one episode (and the compile before it) sets no rate."""
    from experiments.evaluation.runner import _time_left

    work = [0.0, 0.0, 100.0, 300.0]  # two paper runs, then two batched families
    assert _time_left(50.0, work, 0) == "" and _time_left(50.0, work, 1) == ""
    assert _time_left(10.0, work, 2) == "; about 30 s left"
    assert _time_left(60.0, work, 2) == "; about 3 min left"
    assert _time_left(10.0, work, 3) == ""  # nothing left
