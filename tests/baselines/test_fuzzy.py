"""Tests for the paper's fuzzy compensator (baselines/fuzzy.py)."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

from baselines import FuzzyCompensator, FuzzyGains
from baselines.compensator import Compensator
from baselines.fuzzy import (
    PAPER_FUZZY_GAINS,
    RETUNED_FUZZY_GAINS,
    RULE_TABLE,
    fuzzy_output,
    memberships,
    sugeno,
)

SCALE = np.array([5.0, 5.0, 10.0, 0.5])
TERMS = "NZP"
TABLE = {"N": "NNZ", "Z": "NZP", "P": "ZPP"}


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _closed_form(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """u' = a + b + N(a)N(b) - P(a)P(b) on the saturated inputs (derived from Table 1)."""
    a = np.clip(a, -1.0, 1.0)
    b = np.clip(b, -1.0, 1.0)
    n_a, p_a = np.maximum(-a, 0.0), np.maximum(a, 0.0)
    n_b, p_b = np.maximum(-b, 0.0), np.maximum(b, 0.0)
    return a + b + n_a * n_b - p_a * p_b


# memberships


def test_memberships_sum_to_one_and_lie_in_unit_interval() -> None:
    v = _rng().uniform(-3.0, 3.0, size=(50, 40))
    m = memberships(v)
    assert m.shape == (50, 40, 3)
    np.testing.assert_allclose(m.sum(axis=-1), 1.0, rtol=0, atol=1e-15)
    assert np.all(m >= 0.0)
    assert np.all(m <= 1.0)


def test_memberships_match_the_shoulder_triangle_shoulder_definition() -> None:
    v = _rng(1).uniform(-1.0, 1.0, size=1000)
    m = memberships(v)
    np.testing.assert_array_equal(m[:, 0], np.clip(-v, 0.0, 1.0))
    np.testing.assert_array_equal(m[:, 1], 1.0 - np.abs(v))
    np.testing.assert_array_equal(m[:, 2], np.clip(v, 0.0, 1.0))
    np.testing.assert_array_equal(memberships(0.25), [0.0, 0.75, 0.25])
    np.testing.assert_array_equal(memberships(-0.5), [0.5, 0.5, 0.0])
    np.testing.assert_array_equal(memberships(0.0), [0.0, 1.0, 0.0])


def test_memberships_saturate_beyond_unit_interval() -> None:
    np.testing.assert_array_equal(memberships(np.array([1.0, 1.5, 1e9])), [[0.0, 0.0, 1.0]] * 3)
    np.testing.assert_array_equal(memberships(np.array([-1.0, -7.0])), [[1.0, 0.0, 0.0]] * 2)
    v = _rng(2).uniform(-4.0, 4.0, size=500)
    np.testing.assert_array_equal(memberships(v), memberships(np.clip(v, -1.0, 1.0)))


def test_memberships_keep_input_shape() -> None:
    assert memberships(0.3).shape == (3,)
    assert memberships(np.zeros((2, 3, 4))).shape == (2, 3, 4, 3)
    assert memberships(np.zeros(0)).shape == (0, 3)


# sugeno


@pytest.mark.parametrize("i", range(3))
@pytest.mark.parametrize("j", range(3))
def test_sugeno_reproduces_table_1_at_the_set_cores(i: int, j: int) -> None:
    cores = (-1.0, 0.0, 1.0)
    expected = {"N": -1.0, "Z": 0.0, "P": 1.0}[TABLE[TERMS[i]][j]]
    assert RULE_TABLE[i, j] == expected
    assert sugeno(cores[i], cores[j]) == pytest.approx(expected, abs=1e-15)


def test_sugeno_zero_in_zero_out() -> None:
    assert sugeno(0.0, 0.0) == 0.0
    np.testing.assert_array_equal(fuzzy_output(np.zeros(4), np.zeros(4)), np.zeros(4))


def test_sugeno_is_odd() -> None:
    a, b = _rng(3).uniform(-1.5, 1.5, size=(2, 2000))
    np.testing.assert_allclose(sugeno(-a, -b), -sugeno(a, b), rtol=0, atol=1e-15)


def test_sugeno_matches_the_derived_closed_form() -> None:
    a, b = _rng(4).uniform(-1.5, 1.5, size=(2, 5000))
    np.testing.assert_allclose(sugeno(a, b), _closed_form(a, b), rtol=0, atol=1e-15)


def test_sugeno_is_bounded_and_monotone() -> None:
    grid = np.linspace(-1.5, 1.5, 121)
    u = sugeno(grid[:, None], grid[None, :])
    assert u.shape == (121, 121)
    assert np.all(np.abs(u) <= 1.0)
    assert np.all(np.diff(u, axis=0) >= -1e-15)
    assert np.all(np.diff(u, axis=1) >= -1e-15)


def test_sugeno_broadcasts() -> None:
    a = _rng(5).uniform(-1.2, 1.2, size=(3, 1))
    b = _rng(6).uniform(-1.2, 1.2, size=(1, 4))
    u = sugeno(a, b)
    assert u.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            assert u[i, j] == pytest.approx(float(sugeno(a[i, 0], b[0, j])), abs=1e-15)
    assert sugeno(0.2, np.zeros(5)).shape == (5,)


def test_sugeno_agrees_with_simpful() -> None:
    sf = pytest.importorskip("simpful")
    # Point-based simpful sets are shouldered: outside their points they keep the first/last
    # degree (N -> 1 left, P -> 1 right, Z -> 0 both sides), which is exactly our saturation,
    # so the inputs in [-1.5, 1.5] go to simpful unclipped.
    system = sf.FuzzySystem(operators=["AND_PRODUCT"], show_banner=False, verbose=False)

    def variable() -> object:
        return sf.LinguisticVariable(
            [
                sf.FuzzySet(points=[[-1.0, 1.0], [0.0, 0.0]], term="N"),
                sf.FuzzySet(points=[[-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], term="Z"),
                sf.FuzzySet(points=[[0.0, 0.0], [1.0, 1.0]], term="P"),
            ],
            universe_of_discourse=[-1.5, 1.5],
        )

    system.add_linguistic_variable("e", variable())
    system.add_linguistic_variable("de", variable())
    for term, value in (("N", -1.0), ("Z", 0.0), ("P", 1.0)):
        system.set_crisp_output_value(term, value)
    system.add_rules(
        [
            f"IF (e IS {a}) AND (de IS {b}) THEN (u IS {TABLE[a][j]})"
            for a in TERMS
            for j, b in enumerate(TERMS)
        ]
    )

    a, b = _rng(7).uniform(-1.5, 1.5, size=(2, 1000))
    expected = np.empty(1000)
    for k in range(1000):
        system.set_variable("e", float(a[k]))
        system.set_variable("de", float(b[k]))
        expected[k] = system.Sugeno_inference(["u"])["u"]
    np.testing.assert_allclose(sugeno(a, b), expected, rtol=0, atol=1e-9)


# gains and fuzzy_output


def test_paper_gains_and_pd_equivalents() -> None:
    g = PAPER_FUZZY_GAINS
    assert g.g1 == (30.0, 25.0, 1.0, 1.0)
    assert g.g2 == (8.0, 5.0, 1.0, 1.0)
    assert g.g3 == (0.6, 5.0, 2.0, 1.0)
    np.testing.assert_allclose(g.kp, [18.0, 125.0, 2.0, 1.0])
    np.testing.assert_allclose(g.kd, [4.8, 25.0, 2.0, 1.0])


@pytest.mark.parametrize("field", ["g1", "g2", "g3"])
@pytest.mark.parametrize(
    "bad", [(1, 1, 1), (1, 1, 1, 0), (1, 1, -2, 1), (1, np.inf, 1, 1), (1, 1, np.nan, 1), "abcd"]
)
def test_gains_validation_names_field_and_range(field: str, bad: object) -> None:
    kwargs = {"g1": (1, 1, 1, 1), "g2": (1, 1, 1, 1), "g3": (1, 1, 1, 1), field: bad}
    with pytest.raises(ValueError, match=rf"FuzzyGains\.{field} .*\(0, inf\)"):
        FuzzyGains(**kwargs)


def test_gains_are_frozen_float_tuples() -> None:
    g = FuzzyGains(g1=np.array([1, 2, 3, 4]), g2=[1, 1, 1, 1], g3=(2, 2, 2, 2))
    assert g.g1 == (1.0, 2.0, 3.0, 4.0)
    assert all(isinstance(x, float) for x in g.g1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.g1 = (1, 1, 1, 1)  # type: ignore[misc]


def test_fuzzy_output_near_zero_is_the_pd() -> None:
    g = PAPER_FUZZY_GAINS
    r = _rng(8).uniform(-1.0, 1.0, size=(2, 1000, 4))
    e = 1e-6 * r[0] / np.asarray(g.g1)
    de = 1e-6 * r[1] / np.asarray(g.g2)
    # Same-sign inputs deviate by |e'·Δe'| <= 1e-6·|e' + Δe'|; opposite signs are exactly linear.
    np.testing.assert_allclose(fuzzy_output(e, de, g), g.kp * e + g.kd * de, rtol=1.5e-6, atol=0)


def test_fuzzy_output_per_channel_gains_and_shapes() -> None:
    g = FuzzyGains(g1=(30, 25, 1, 2), g2=(8, 5, 1, 3), g3=(0.6, 5, 2, 7))
    e, de = _rng(9).uniform(-0.1, 0.1, size=(2, 64, 4))
    u = fuzzy_output(e, de, g)
    assert u.shape == (64, 4)
    for c in range(4):
        np.testing.assert_allclose(
            u[:, c], g.g3[c] * sugeno(g.g1[c] * e[:, c], g.g2[c] * de[:, c]), rtol=0, atol=1e-15
        )
    single = fuzzy_output(e[5], de[5], g)
    assert single.shape == (4,)
    np.testing.assert_allclose(single, u[5], rtol=0, atol=1e-15)


def test_fuzzy_output_saturates_at_g3() -> None:
    u = fuzzy_output(np.full(4, 100.0), np.full(4, 100.0))
    np.testing.assert_allclose(u, PAPER_FUZZY_GAINS.g3)


@pytest.mark.parametrize(
    ("e", "de"),
    [(np.zeros(3), np.zeros(3)), (np.zeros(4), np.zeros((1, 4))), (np.zeros((2, 2, 4)),) * 2],
)
def test_fuzzy_output_rejects_bad_shapes(e: np.ndarray, de: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"\(4,\) or \(n, 4\)"):
        fuzzy_output(e, de)


# FuzzyCompensator


def _obs(n: int, obs_dim: int = 12, scale: float = 0.05, seed: int = 10) -> np.ndarray:
    return (_rng(seed).normal(size=(n, obs_dim)) * scale).astype(np.float32)


def test_compensator_satisfies_the_contract() -> None:
    comp = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)
    assert isinstance(comp, Compensator)
    assert comp.name == "fuzzy"
    assert comp.gains is PAPER_FUZZY_GAINS
    assert FuzzyCompensator(action_scale=SCALE).gains is RETUNED_FUZZY_GAINS
    np.testing.assert_array_equal(comp.action_scale, SCALE)
    batch = comp(_obs(16))
    assert batch.shape == (16, 4)
    assert batch.dtype == np.float32
    single = comp(_obs(1)[0])
    assert single.shape == (4,)
    assert single.dtype == np.float32
    assert comp(_obs(0)).shape == (0, 4)


def test_compensator_equals_minus_fuzzy_output_over_scale() -> None:
    comp = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)
    obs = _obs(500, obs_dim=20, scale=0.5)
    obs64 = obs.astype(np.float64)
    expected = np.clip(-fuzzy_output(obs64[:, :4], obs64[:, 4:8]) / SCALE, -1.0, 1.0)
    action = comp(obs)
    np.testing.assert_allclose(action, expected.astype(np.float32), rtol=0, atol=1e-7)
    np.testing.assert_array_equal(comp(obs[3]), action[3])
    assert np.all(np.abs(action) <= 1.0)
    assert np.any(np.abs(action) == 1.0)


@pytest.mark.parametrize("channel", range(4))
def test_compensator_sign_pushes_against_the_error(channel: int) -> None:
    comp = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)
    for offset in (0, 4):
        obs = np.zeros(8)
        obs[channel + offset] = 0.01
        action = comp(obs)
        assert action[channel] < 0.0
        assert comp(-obs)[channel] == -action[channel]
        others = np.delete(action, channel)
        np.testing.assert_array_equal(others, 0.0)


def test_compensator_scales_by_action_scale() -> None:
    obs = _obs(32, scale=0.002)
    small = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)(obs)
    large = FuzzyCompensator(action_scale=2.0 * SCALE, gains=PAPER_FUZZY_GAINS)(obs)
    assert np.all(np.abs(small) < 1.0)
    np.testing.assert_allclose(large, small / 2.0, rtol=1e-6, atol=0)
    clipped = FuzzyCompensator(action_scale=np.full(4, 1e-3))(np.full(8, 0.5))
    np.testing.assert_array_equal(clipped, -1.0)


def test_compensator_resolves_scale_from_env_and_unwrapped() -> None:
    obs = _obs(4)
    expected = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)(obs)
    env = types.SimpleNamespace(action_scale=SCALE)
    wrapped = types.SimpleNamespace(unwrapped=env)
    for source in (env, wrapped, tuple(SCALE)):
        comp = FuzzyCompensator(source, gains=PAPER_FUZZY_GAINS)
        np.testing.assert_array_equal(comp(obs), expected)


def test_compensator_keeps_its_own_copy_of_the_scale() -> None:
    source = SCALE.copy()
    comp = FuzzyCompensator(action_scale=source)
    before = comp(_obs(4))
    source[:] = 100.0
    np.testing.assert_array_equal(comp.action_scale, SCALE)
    np.testing.assert_array_equal(comp(_obs(4)), before)
    with pytest.raises(ValueError):
        comp.action_scale[0] = 1.0


def test_compensator_reset_is_a_no_op() -> None:
    comp = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)
    obs = _obs(8)
    before = comp(obs)
    assert comp.reset() is None
    np.testing.assert_array_equal(comp(obs), before)


def test_compensator_zero_error_gives_zero_action() -> None:
    comp = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)
    obs = np.zeros((3, 12), dtype=np.float32)
    obs[:, 8:] = 1.0
    np.testing.assert_array_equal(comp(obs), 0.0)


def test_compensator_needs_a_scale() -> None:
    with pytest.raises(ValueError, match="action scale"):
        FuzzyCompensator()
    with pytest.raises(ValueError, match="not both"):
        FuzzyCompensator(SCALE, action_scale=SCALE)


@pytest.mark.parametrize(
    "bad", [(1.0, 2.0, 3.0), (1.0, 2.0, 3.0, -1.0), (1.0, 0.0, 1.0, 1.0), (1, np.nan, 1, 1), "x"]
)
def test_compensator_rejects_bad_scale(bad: object) -> None:
    with pytest.raises(ValueError, match="action scale"):
        FuzzyCompensator(action_scale=bad)
    with pytest.raises(ValueError, match="action scale"):
        FuzzyCompensator(types.SimpleNamespace(action_scale=bad))


def test_compensator_rejects_overflowing_scale() -> None:
    with pytest.raises(ValueError, match="overflows"):
        FuzzyCompensator(action_scale=(1.0, 1.0, 1.0, 1e-310), gains=PAPER_FUZZY_GAINS)


def test_compensator_rejects_bad_gains_type() -> None:
    with pytest.raises(TypeError, match="FuzzyGains"):
        FuzzyCompensator(action_scale=SCALE, gains=(1, 1, 1, 1))  # type: ignore[arg-type]


@pytest.mark.parametrize("shape", [(7,), (2, 7), (2, 3, 8), ()])
def test_compensator_rejects_wrong_obs_shape(shape: tuple[int, ...]) -> None:
    comp = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)
    with pytest.raises(ValueError, match="obs_dim"):
        comp(np.zeros(shape))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_compensator_rejects_non_finite_obs(bad: float) -> None:
    comp = FuzzyCompensator(action_scale=SCALE, gains=PAPER_FUZZY_GAINS)
    obs = np.zeros((2, 10))
    obs[1, 9] = bad
    with pytest.raises(ValueError, match="NaN or infinite"):
        comp(obs)
