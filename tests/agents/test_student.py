"""The history student: numpy's GRU is torch's, it saves and loads, it learns its teacher."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.student import GRUWeights, StudentCompensator, _weights, distil, fly_round
from baselines.compensator import Compensator
from quad_env.envs.observation import OBS_BASE, OBS_INDEX
from quad_env.envs.task import DEFAULT_ACTION_SCALE


def random_student(hidden=8, seed=0):
    torch.manual_seed(seed)
    gru, head = torch.nn.GRU(OBS_BASE, hidden, batch_first=True), torch.nn.Linear(hidden, 4)
    rng = np.random.default_rng(seed)
    mean, std = rng.normal(size=OBS_BASE), rng.uniform(0.5, 2.0, OBS_BASE)
    return gru, head, mean, std, StudentCompensator(_weights(gru, head, mean, std))


def test_the_numpy_gru_is_torchs():
    gru, head, mean, std, student = random_student()
    x = np.random.default_rng(1).normal(size=(3, 40, OBS_BASE))
    with torch.no_grad():
        out, _ = gru(torch.as_tensor((x - mean) / std, dtype=torch.float32))
        expected = np.clip(head(out).numpy(), -1, 1)
    got = np.stack([student(x[:, k]) for k in range(x.shape[1])], axis=1)
    np.testing.assert_allclose(got, expected, atol=2e-5)


def test_save_and_load_give_the_same_student(tmp_path):
    *_, student = random_student()
    student.meta = {"seed": 4}
    loaded = StudentCompensator.load(student.save(tmp_path / "s.json"))
    x = np.random.default_rng(2).normal(size=(5, OBS_BASE))
    np.testing.assert_array_equal(loaded(x), student(x))
    assert loaded.meta == {"seed": 4} and isinstance(loaded, Compensator)
    assert (loaded.base, loaded.observation) == ("dob", "base")


class Oracle:
    """A privileged teacher: cancel the true wind force's share the observer has not."""

    observation = "privileged"
    base = "dob"

    def reset(self):
        pass

    def __call__(self, obs):
        f = obs[:, OBS_INDEX["true_force_x"]:OBS_INDEX["true_force_x"] + 3]
        est = obs[:, OBS_INDEX["base_estimate_x"]:OBS_INDEX["base_estimate_x"] + 3]
        out = np.zeros((obs.shape[0], 4), dtype=np.float32)
        out[:, :3] = np.clip(-(f - est) / DEFAULT_ACTION_SCALE[:3], -1, 1)
        return out


def test_the_student_reproduces_its_teacher_on_the_teachers_episodes():
    teacher = Oracle()
    student = distil(teacher, scenario="eval-storm", rounds=3, episodes=16, epochs=8,
                     hidden=32)
    held = range(2_000_000, 2_000_008)
    data, _ = fly_round(teacher, None, "eval-storm", held, teacher_flies=True)
    student.reset()
    pred = np.stack([student(data.obs[:, k]) for k in range(data.obs.shape[1])], axis=1)
    v = data.valid
    rmse = np.sqrt(((pred - data.actions) ** 2)[v].mean())
    zero = np.sqrt((data.actions ** 2)[v].mean())
    # Stated error: within 60 % of the teacher's own action RMS on episodes it never trained
    # on (measured: 46 %; what a zero student, the plain observer, leaves is 100 %).
    assert rmse < 0.6 * zero, (rmse, zero)
    assert [h["flown_by"] for h in student.meta["history"]] == ["teacher", "student",
                                                                  "student"]


@pytest.mark.parametrize("obs, match", [(np.zeros((2, 31)), r"base observation.*\(n, 39\)"),
                                        (np.full((2, OBS_BASE), np.inf), "NaN")])
def test_bad_observations_are_refused(obs, match):
    *_, student = random_student()
    with pytest.raises(ValueError, match=match):
        student(obs)


def test_a_file_of_another_format_is_refused(tmp_path):
    (tmp_path / "x.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="format 'other'"):
        StudentCompensator.load(tmp_path / "x.json")


def test_weights_of_the_wrong_width_are_refused():
    w = GRUWeights(*(np.zeros(s) for s in ((3, 5), (3, 1), (3,), (3,), (4, 1), (4,), (5,),
                                             (5,))))
    with pytest.raises(ValueError, match="39"):
        StudentCompensator(w)


def test_a_teacher_without_a_base_is_refused_before_any_flight():
    class Plain:
        observation = "privileged"
        base = None

    with pytest.raises(ValueError, match="teacher must be a residual on one of"):
        distil(Plain())
