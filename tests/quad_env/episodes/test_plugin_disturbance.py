"""A disturbance kind is one module and one entry: a constant force offset, declared here alone.

The kind below is written in this test and nowhere else: its setting (with default, unit,
domain and listing), its compiled draw and how it fills an episode. ``Scenario.extend`` then
gives a scenario class that has the field, checks it, lists it, draws it after every built-in
kind and flies it through the force channel the closed loop already reads.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from baselines import ZeroCompensator
from baselines.dob import default_observer
from experiments.cli.scenario_file import draws as listing
from quad_env.envs.task import DEFAULT_ACTION_SCALE
from quad_env.episodes.scenarios import Scenario, get_scenario
from quad_env.jit import inline
from quad_env.layout import Field, Layout
from quad_env.physics.disturbance import D, Domain, Kind, Setting
from quad_env.runs.rollout import rollout

PARAMS = Layout("OFP", (Field("force", "N", "force_offset range", 2),))
VARIATES = Layout("OFV", (Field("force", "N", "the episode's vertical force offset"),))


@inline
def draw_offset(rng, n, p, v):
    """One uniform offset per episode."""
    u = rng.uniform(p[0], p[1], size=n)
    for i in range(n):
        v[i, 0] = u[i]


class ForceOffset(Kind):
    """A constant vertical force on the body, through the force wind's channel."""

    def active(self, s) -> bool:
        return s.force_offset != (0.0, 0.0)

    def pack(self, s):
        return PARAMS.pack(force=s.force_offset)

    def apply(self, s, v, spec, start):
        spec.dist[:, D.WIND + 2] += v[:, 0]


OFFSET = ForceOffset("force_offset", {
    "force_offset": Setting((0.0, 0.0), "A constant vertical force on the body [N, world z].",
                            domain=Domain(-20.0), listed=True)}, PARAMS, VARIATES, draw_offset)
Offset = Scenario.extend(OFFSET)
HOVER = Offset("offset-hover", duration=3.0, trajectories=("hover",), force_offset=(-2.5, -2.0))


def _copy(base, **extra):
    return Offset(**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)}, **extra)


def test_plugin_disturbance_kind_is_a_checked_listed_field():
    assert Offset("plain").force_offset == (0.0, 0.0)
    assert Offset.DRAWS[-1] is OFFSET and Offset.DRAWS[:-1] == Scenario.DRAWS
    assert "force_offset -2.5–-2" in listing(HOVER)
    with pytest.raises(ValueError, match=r"Scenario.force_offset = \(-30.0, -25.0\) is invalid"):
        Offset("x", force_offset=(-30.0, -25.0))
    with pytest.raises(ValueError, match="need low <= high"):
        Offset("x", force_offset=(-1.0, -2.0))
    with pytest.raises(TypeError):
        Scenario("x", force_offset=(-1.0, -1.0))  # the built-in class does not have it
    with pytest.raises(ValueError, match="already has a field 'force_offset'"):
        Offset.extend(OFFSET)
    assert not Offset("fixed", force_offset=(-1.0, -1.0)).deterministic  # random trajectory
    assert not Offset("drawn", trajectories=("paper",), force_offset=(-1.0, 0.0)).deterministic
    assert Offset("paper", trajectories=("paper",), force_offset=(-1.0, -1.0)).deterministic


@pytest.mark.parametrize("name", ["train-air", "sense-onboard"])
def test_plugin_disturbance_kind_draws_last_and_only_where_a_family_has_it(name):
    base = get_scenario(name)
    rng = lambda: np.random.default_rng(7)  # noqa: E731
    ref = base.sample(rng(), 6)
    same = _copy(base).sample(rng(), 6)  # the kind inactive: nothing drawn, nothing moved
    for part in ("ref", "plant", "dist", "state0", "sense"):
        np.testing.assert_array_equal(getattr(same, part), getattr(ref, part), err_msg=part)
    # Row by row, without the authority's redraws (the offset may move a draw out of it):
    base = dataclasses.replace(base, authority="any")
    ref = base.sample(rng(), 6)
    got = _copy(base, force_offset=(-2.0, -1.0)).sample(rng(), 6)
    offset = got.dist[:, D.WIND + 2] - ref.dist[:, D.WIND + 2]
    assert np.all((offset >= -2.0) & (offset < -1.0)) and np.unique(offset).size == 6
    mask = np.ones(got.dist.shape[1], dtype=bool)
    mask[D.WIND + 2] = False
    np.testing.assert_array_equal(got.dist[:, mask], ref.dist[:, mask])
    for part in ("ref", "plant", "state0", "sense"):
        np.testing.assert_array_equal(getattr(got, part), getattr(ref, part), err_msg=part)


def test_plugin_disturbance_kind_flies_and_an_observer_cancels_it():
    seeds = [0, 1, 2, 3]
    still = rollout(ZeroCompensator(), dataclasses.replace(HOVER, force_offset=(0.0, 0.0)),
                    seeds)
    pushed = rollout(ZeroCompensator(), HOVER, seeds)
    observed = rollout(default_observer(DEFAULT_ACTION_SCALE), HOVER, seeds)
    assert pushed.completed.all() and observed.completed.all()
    sag = pushed.errors[:, :50, 2].mean()  # the first second's altitude error [m]
    assert sag < -0.005 and abs(still.errors[:, :50, 2].mean()) < 0.2 * abs(sag)
    z_rmse = lambda r: float(np.sqrt(np.mean(r.errors[..., 2] ** 2)))  # noqa: E731
    assert z_rmse(observed) < 0.5 * z_rmse(pushed)
