"""The residual-mechanism study recovers a residual that takes back a known share of its base."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from experiments.study import residual_mechanism as study
from quad_env.envs.observation import OB
from quad_env.episodes.scenarios import get_scenario

SCENARIO = dataclasses.replace(get_scenario("sense-onboard"), name="test-mechanism",
                               duration=3.0)


class TakeBack:
    """A residual on dob-imu that cancels ``share`` of the base's action (read from obs)."""

    observation = "base"
    base = "dob-imu"
    base_gains = None

    def __init__(self, share: float) -> None:
        self.share = share

    def reset(self) -> None:
        pass

    def __call__(self, obs):
        return (-self.share * obs[:, OB.BASE_ACTION:OB.BASE_ACTION + 4]).astype(np.float32)


@pytest.mark.parametrize("share", [0.0, 0.4])
def test_it_measures_the_share_of_the_base_a_residual_takes_back(share):
    flown = study.residuals(TakeBack(share), SCENARIO, range(3))
    stats = study.channel_stats(flown["base"], flown["residual"])
    assert flown["base"].shape == flown["residual"].shape and flown["success"] == 1.0
    for c in stats[:3]:  # the force channels all move on this family
        assert c["mean_abs_base"] > 0.01
        assert c["slope"] == pytest.approx(-share, abs=1e-5)
        assert c["effective_share"] == pytest.approx(1 - share, abs=1e-5)
        if share:
            assert c["corr"] == pytest.approx(-1.0, abs=1e-6)


def test_a_contender_without_a_base_is_refused():
    with pytest.raises(ValueError, match="zero is not a residual on a base"):
        study.run(scenarios=("hover",), compensators=("zero",), episodes=1)


def test_a_residual_with_no_channel_kept_flies_as_its_base_alone():
    from baselines.dob import default_observer
    from quad_env.runs.rollout import rollout_many

    out = rollout_many({"kept-none": study.Kept(TakeBack(0.4), (0, 0, 0, 0)),
                        "kept-all": study.Kept(TakeBack(0.4), (1, 1, 1, 1)),
                        "dob-imu": default_observer(source="accelerometer")}, SCENARIO, [3, 4])
    np.testing.assert_array_equal(out["kept-none"].errors, out["dob-imu"].errors)
    assert not np.array_equal(out["kept-all"].errors, out["dob-imu"].errors)
