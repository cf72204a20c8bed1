"""The student study: a tiny one distils from a tiny privileged teacher, flies and chooses."""

from __future__ import annotations

from agents.config import TrainConfig
from agents.policy import PPOCompensator
from agents.student import StudentCompensator
from agents.train import train
from experiments.study import student as study
from tests.conftest import TINY_TRAIN


def test_a_tiny_study_distils_flies_and_ships(tmp_path, monkeypatch):
    cfg = TrainConfig(**{**TINY_TRAIN, "total_timesteps": 256, "n_steps": 64,
                         "batch_size": 64, "checkpoint_every": 256, "scenario": "train-air",
                         "eval_episodes": 1, "base": "dob-imu", "observation": "privileged"})
    teacher = PPOCompensator.load(train(cfg, tmp_path / "teachers" / "seed-0"))
    assert (teacher.base, teacher.observation) == ("dob-imu", "privileged")
    shipped = tmp_path / "shipped.json"
    monkeypatch.setattr(study, "SHIPPED", shipped)
    result = study.run(tmp_path / "teachers", tmp_path / "out", seeds=[0], rounds=2,
                       episodes=2, epochs=1, validation=2, ship=True, log=lambda s: None)
    assert result["chosen"] == {"setting": "student-0", "seed": 0}
    assert {r["setting"] for r in result["rows"]} == {"zero", "dob", "dob-imu", "teacher-0",
                                                      "student-0"}
    assert result["base"] == "dob-imu" and "students_minus_dob-imu" in result
    fit = result["fits"][0]
    assert fit["action_rmse"] >= 0 and [h["round"] for h in fit["history"]] == [0, 1]
    assert (tmp_path / "out" / "study.md").read_text().startswith("# History students")
    student = StudentCompensator.load(shipped)
    assert student.meta["chosen_by"] == "experiments.study.student"
    assert student.base == "dob-imu"  # it flies on its teacher's base
