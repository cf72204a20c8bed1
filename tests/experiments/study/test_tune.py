"""``quadfibs tune``: tiny studies write gains that the ``-tuned`` contenders then load."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from baselines import tuned_gains
from baselines.tuned_gains import load_tuned
from experiments.cli.main import EXIT_USAGE, main
from experiments.compensators import make_compensator
from experiments.study import tune


@pytest.mark.parametrize("argv, name, n_gains", [
    (["tune", "--compensator", "dob"], "dob", 6),
    (["tune-fuzzy"], "fuzzy", 12),  # the old command, kept as an alias
])
def test_a_two_trial_study_writes_gains_no_worse_than_the_default(tmp_path, monkeypatch,
                                                                  argv, name, n_gains):
    out = tmp_path / f"{name}_tuned.json"
    assert main([*argv, "--budget-s", "60", "--max-trials", "2", "--episodes", "2",
                 "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["compensator"] == name
    assert result["study"]["trials"] == 2 and result["study"]["sampler"].startswith("optuna")
    assert len(result["study"]["bounds"]) == n_gains
    # The first trial is the hand-designed default, so the best can only be as good or better.
    assert result["best_score_3d_mean"] <= result["default_score_3d_mean"]
    trials = out.with_suffix(".trials.csv").read_text().splitlines()
    assert len(trials) == 3 and trials[0].startswith("number,value,success_rate,")
    assert out.with_suffix(".png").stat().st_size > 0
    assert result["study"]["scenario"] == "train-air"
    spec = tune.get_tunable(name)
    first = dict(zip(trials[0].split(",")[3:], map(float, trials[1].split(",")[3:]),
                     strict=True))
    assert first == pytest.approx(spec.default())
    # `<name>-tuned` loads the file, and scores the study's best on the same episodes.
    monkeypatch.setattr(tuned_gains, "SHIPPED", tmp_path)
    comp = make_compensator(f"{name}-tuned")
    assert comp.name == f"{name}-tuned"
    assert spec.to_json(comp.gains) == result["gains"]
    score = tune.objective_score(comp.gains, tune.TuneConfig(compensator=name, episodes=2))
    assert score == pytest.approx(result["best_score_3d_mean"], rel=1e-12)


def test_the_guard_picks_the_best_trial_that_is_as_successful_as_bare_ibs():
    trials = [{"number": 0, "value": 1.0, "success_rate": 1.0},
              {"number": 1, "value": 0.5, "success_rate": 0.99},  # better, but fails more
              {"number": 2, "value": 0.8, "success_rate": 1.0},
              {"number": 3, "value": 0.9, "success_rate": 1.0}]
    assert tune.guarded_best(trials, 1.0)["number"] == 2
    assert tune.best_so_far(trials, 1.0) == [1.0, 1.0, 0.8, 0.8]
    # No trial passes: the lowest of all, as the checkpoint rule does.
    assert tune.guarded_best(trials, 1.01)["number"] == 1


def test_a_study_stops_when_its_best_stops_improving(tmp_path):
    cfg = tune.TuneConfig(compensator="dob", budget_s=120, max_trials=50, episodes=1,
                          scenario="hover", patience=3, out=tmp_path / "dob_tuned.json")
    result = tune.tune(cfg)
    assert result["study"]["stopped"] == "no improvement in 3 trials"
    assert result["study"]["trials"] < 50


def test_the_dob_study_leaves_the_thrust_floor_at_its_default():
    from baselines.dob import DEFAULT_DOB_GAINS

    spec = tune.get_tunable("dob")
    assert "thrust_floor" not in spec.bounds
    gains = spec.gains({k: b.low for k, b in spec.bounds.items()})
    assert gains == replace(DEFAULT_DOB_GAINS, tau_xy=0.04, tau_z=0.04, tau_psi=0.04,
                            gain_xy=0.0, gain_z=0.0, gain_psi=0.0)


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert main(["tune", "--compensator", "dob", "--budget-s", "0",
                 "--out", str(tmp_path / "x.json")]) == EXIT_USAGE
    assert "budget" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--compensator", "ppo"])
    assert exc.value.code == EXIT_USAGE
    assert "invalid choice: 'ppo'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cannot tune 'zero'; valid: fuzzy, dob"):
        tune.get_tunable("zero")


def test_a_result_loads_only_as_the_contender_it_was_made_for(tmp_path):
    path = tmp_path / "dob_tuned.json"
    path.write_text(json.dumps({"compensator": "dob", "gains": {"tau_xy": 0.2}}))
    with pytest.raises(ValueError, match="holds 'dob' gains, not 'fuzzy'"):
        load_tuned(tune.get_tunable("fuzzy"), path)
    assert load_tuned(tune.get_tunable("dob"), path).tau_xy == 0.2
    with pytest.raises(ValueError, match="not found: run `quadfibs tune --compensator dob`"):
        load_tuned(tune.get_tunable("dob"), tmp_path / "missing.json")


@pytest.mark.parametrize("name", ["fuzzy", "dob"])
def test_the_shipped_tuned_gains_load_and_evaluate(tmp_path, name):
    result = json.loads(tune.get_tunable(name).shipped.read_text())
    study = result["study"]
    assert study["trials"] > 100 and study["scenario"] == "train-air"  # the training family
    assert study["stopped"].startswith("no improvement")  # ran until its best stopped moving
    assert study["budget_s"] == 600.0 and study["validation_seeds"] == [
        2_000_000, 2_000_063]  # never the test stream
    assert result["best_score_3d_mean"] < result["default_score_3d_mean"]
    assert result["best_success_rate"] >= study["reference_success_rate"]  # the guard
    spec = tune.get_tunable(name)
    assert load_tuned(spec) != spec.gains(spec.default())
    assert main(["evaluate", "--compensator", f"{name}-tuned", "--scenario", "hover",
                 "--episodes", "1", "--out", str(tmp_path / "ev")]) == 0
    rec = json.loads((tmp_path / "ev" / "summary.json").read_text())[0]
    assert rec["compensator"] == f"{name}-tuned"
