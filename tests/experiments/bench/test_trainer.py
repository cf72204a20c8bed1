"""The trainer head-to-head's arithmetic: best score by a wall time, scores at equal steps."""

import math

import pytest

from experiments.bench import trainer


def _rows(*triples):
    return [{"steps": s, "score_3d": v, "wall_s": w} for s, v, w in triples]


def test_equal_wall_time_is_the_shorter_runs_end_and_best_so_far_counts_only_what_it_saw():
    slow = _rows((100, 1.0, 50.0), (200, 0.8, 100.0), (300, 0.5, 150.0))
    fast = _rows((100, 1.1, 10.0), (200, 0.9, 20.0), (400, 0.7, 40.0))
    result = trainer.compare({"slow": {3: slow}, "fast": {3: fast}})
    assert result["equal_wall_s"] == 40.0
    assert math.isnan(result["runs"]["slow"]["best_by_equal_wall"])  # nothing by 40 s
    assert result["runs"]["fast"]["best_by_equal_wall"] == 0.7
    assert [r["steps"] for r in result["at_equal_steps"]] == [100, 200]
    assert result["at_equal_steps"][1] == {"steps": 200, "slow": 0.8, "fast": 0.9}
    assert result["runs"]["fast"]["steps_per_s"] == pytest.approx(400 / 40.0)
    assert result["runs"]["slow"]["best_score_3d"] == 0.5
    table = trainer.markdown(result)
    assert "| fast | 3 | 10 (10) | nan / nan / nan / nan | 0.7000 (0.700) | 0.7000 (0.700) |" \
        in table


def test_seeds_are_averaged_and_the_phases_split_the_wall_time():
    a = [{"steps": 100, "score_3d": 1.0, "wall_s": 10.0, "collect_s": 4.0, "update_s": 3.0,
          "validate_s": 2.0}]
    b = [{"steps": 100, "score_3d": 0.6, "wall_s": 20.0, "collect_s": 8.0, "update_s": 5.0,
          "validate_s": 4.0}]
    result = trainer.compare({"new": {1: a, 2: b}})
    run = result["runs"]["new"]
    assert result["equal_wall_s"] == 10.0
    assert run["seeds"]["2"]["best_by_equal_wall"] != run["seeds"]["2"]["best_by_equal_wall"]
    assert math.isnan(run["best_by_equal_wall"])  # seed 2 had no checkpoint by then
    assert run["best_score_3d"] == pytest.approx(0.8)
    assert run["phases_s"] == pytest.approx({"collect": 6.0, "update": 4.0, "validate": 3.0,
                                             "other": 2.0})
    assert result["at_equal_steps"] == [{"steps": 100, "new": pytest.approx(0.8)}]


def test_bad_labels_fail_in_one_line(capsys):
    with pytest.raises(SystemExit):
        trainer.main(["--configs", "a.toml", "b.toml", "--labels", "x"])
    assert "one distinct label per config" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        trainer.main(["--configs", "a.toml", "--seeds", "3", "3"])
    assert "distinct integers in [0, 2**31)" in capsys.readouterr().err
