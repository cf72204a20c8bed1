"""The shipped student: chosen by its study, and it reproduces its committed teacher."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.policy import PPOCompensator
from agents.student import SHIPPED, StudentCompensator
from experiments.study.student import reproduction

ROOT = Path(__file__).resolve().parents[2]


def test_the_shipped_student_is_what_its_study_chose():
    student = StudentCompensator.load(SHIPPED)
    study = json.loads((ROOT / student.meta["study"]).read_text())
    assert student.meta["seed"] == study["chosen"]["seed"]
    assert student.meta["chosen_by"] == "experiments.study.student"
    assert (student.base, student.observation) == (study["base"], "base")
    # Its teacher is a committed file, a residual on the same base.
    teacher = PPOCompensator.load(ROOT / student.meta["teacher"])
    assert teacher.base == student.base and teacher.observation == "privileged"


@pytest.mark.results
def test_the_shipped_student_reproduces_its_teacher_on_the_teachers_episodes():
    student = StudentCompensator.load(SHIPPED)
    teacher = PPOCompensator.load(ROOT / student.meta["teacher"])
    fit = reproduction(teacher, student, range(2_600_000, 2_600_016))
    # Stated error: the student's action RMSE is under 30 % of the teacher's action RMS
    # on episodes the teacher flies (the study measured 13–20 % on 32 held-out episodes).
    assert fit["action_rmse"] < 0.3 * fit["teacher_action_rms"], fit
