"""Named scenarios (docs/model.md, Authority): reproducibility, the paper's stated choices, the
evaluation families kept outside the training distribution, sampled ranges and validation."""

import dataclasses
import math

import numpy as np
import pytest

from quad_env.control import references
from quad_env.episodes.scenarios import (
    AIR_SCENARIOS,
    EVAL_SCENARIOS,
    PAPER_SCENARIOS,
    SCENARIOS,
    SENSING_SCENARIOS,
    TRAIN_SCENARIO,
    TRAIN_SCENARIOS,
    Scenario,
    get_scenario,
)
from quad_env.physics.disturbance import N_GUST_SINES, D
from quad_env.physics.dynamics import S, static_inflow
from quad_env.physics.params import DEFAULT_PARAMS, DESIGN_PARAMS, P, pack_plant

PHI, DPHI, THETA, DTHETA, PSI, DPSI, Z, DZ, X, DX, Y, DY = range(12)
SPEC_FIELDS = ("ref", "plant", "dist", "state0")


def _spec_arrays(spec):
    return [getattr(spec, f) for f in SPEC_FIELDS]


def _wind(spec):
    return spec.dist[:, D.WIND:D.WIND + 3]


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_same_seed_gives_identical_episode(name):
    s = get_scenario(name)
    a = s.sample(np.random.default_rng(11), 4)
    b = s.sample(np.random.default_rng(11), 4)
    for field, x, y in zip(SPEC_FIELDS, _spec_arrays(a), _spec_arrays(b), strict=True):
        np.testing.assert_array_equal(x, y, err_msg=field)


def test_different_seeds_differ_for_train():
    s = get_scenario("train")
    a = s.sample(np.random.default_rng(1), 1)
    b = s.sample(np.random.default_rng(2), 1)
    for field, x, y in zip(SPEC_FIELDS, _spec_arrays(a), _spec_arrays(b), strict=True):
        assert not np.array_equal(x, y), field


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="unknown scenario 'nope'") as info:
        get_scenario("nope")
    for name in SCENARIOS:
        assert name in str(info.value)
    with pytest.raises(ValueError, match="valid"):
        get_scenario(None)


def test_scenario_objects_pass_through_and_groups_exist():
    s = Scenario("custom", duration=3.0)
    assert get_scenario(s) is s
    for name in (*PAPER_SCENARIOS, *EVAL_SCENARIOS, TRAIN_SCENARIO, "hover"):
        assert get_scenario(name).name == name
    assert {n for n in SCENARIOS if n.startswith("eval-")} == set(EVAL_SCENARIOS)


def test_paper_scenarios_fly_the_paper_trajectory_from_rest_at_its_start():
    for name in PAPER_SCENARIOS:
        s = get_scenario(name)
        assert s.duration == 50.0 and s.trajectories == ("paper",)
        spec = s.sample(np.random.default_rng(0), 1)
        np.testing.assert_array_equal(spec.ref, references.paper(1))
        x = spec.state0[0]
        np.testing.assert_allclose(x[[X, Y, Z, PSI]], [1.0, 0.0, 6.0, 0.0], atol=1e-15)
        np.testing.assert_array_equal(x[[PHI, DPHI, THETA, DTHETA, DPSI, DZ, DX, DY]], 0.0)
        omega_h = DEFAULT_PARAMS.vehicle.hover_speed
        np.testing.assert_allclose(x[12:16], omega_h, rtol=1e-12)
        np.testing.assert_allclose(x[16:20], static_inflow(x[12:16], pack_plant(), 6.0),
                                   rtol=1e-12)
        np.testing.assert_array_equal(spec.plant[0], pack_plant())
    design = get_scenario("paper-nominal").sample(np.random.default_rng(0), 1,
                                                  params=DESIGN_PARAMS)
    np.testing.assert_array_equal(design.state0[0, 16:20], 0.0)


def test_paper_wind_is_10_10_minus_10_newton_from_10_to_40_s():
    spec = get_scenario("paper-wind").sample(np.random.default_rng(0), 1)
    np.testing.assert_array_equal(_wind(spec)[0], [10.0, 10.0, -10.0])
    assert spec.dist[0, D.WIND_ON] == 10.0 and spec.dist[0, D.WIND_OFF] == 40.0
    np.testing.assert_array_equal(spec.dist[0, D.GUST::3], 0.0)  # no gust amplitude
    assert spec.dist[0, D.MASS_TIME] == math.inf


def test_paper_mass_adds_30_percent_at_20_s_and_nominal_has_no_disturbance():
    spec = get_scenario("paper-mass").sample(np.random.default_rng(0), 1)
    assert spec.dist[0, D.MASS_TIME] == 20.0
    assert spec.dist[0, D.MASS_SCALE] == 1.3 and spec.dist[0, D.INERTIA_SCALE] == 1.15
    nominal = get_scenario("paper-nominal").sample(np.random.default_rng(0), 1)
    np.testing.assert_array_equal(_wind(nominal), 0.0)
    np.testing.assert_array_equal(nominal.dist[0, D.GUST::3], 0.0)
    assert nominal.dist[0, D.MASS_TIME] == math.inf


N_DRAWS = 200


@pytest.fixture(scope="module")
def train_draws():
    return get_scenario("train").sample(np.random.default_rng(0), N_DRAWS)


def test_train_draws_stay_in_their_ranges(train_draws):
    """Against the documented ranges written out here (README), not the scenario's own fields:
    a typo in a range must fail."""
    spec = train_draws
    wind = _wind(spec)
    box = np.array([[-10.0, 10.0], [-10.0, 10.0], [-8.0, 3.0]])
    assert np.all((wind >= box[:, 0] - 1e-12) & (wind <= box[:, 1] + 1e-12))
    # The authority filter trims the strongest draws; the box is still spanned widely.
    assert np.all(wind.max(axis=0) > box[:, 1] - 4.0) and np.all(wind.min(axis=0) < box[:, 0] + 4.0)
    on = spec.dist[:, D.WIND_ON]
    off = spec.dist[:, D.WIND_OFF]
    assert np.all((on >= 0.0) & (on <= 20.0))
    assert np.all((off - on >= 5.0 - 1e-9) & (off - on <= 30.0 + 1e-9))
    for index, (lo, hi) in ((D.MASS_SCALE, (0.85, 1.3)), (D.INERTIA_SCALE, (0.9, 1.2)),
                            (D.MASS_TIME, (0.0, 25.0))):
        v = spec.dist[:, index]
        assert np.all((v >= lo) & (v <= hi)) and np.ptp(v) > 0.6 * (hi - lo)
    for index, (lo, hi) in ((P.THRUST_SCALE, (0.92, 1.08)), (P.TORQUE_SCALE, (0.85, 1.15))):
        v = spec.plant[:, index]
        assert np.all((v >= lo) & (v <= hi)) and np.ptp(v) > 0.6 * (hi - lo)
    tau = spec.plant[:, P.TAU:P.TAU + 4]
    assert np.all((tau >= 0.003) & (tau <= 0.007)) and np.unique(tau).size == tau.size
    gust = spec.dist[:, D.GUST:D.AIR].reshape(N_DRAWS, 3, N_GUST_SINES, 3)
    std = gust[:, 0, 0, 0] * math.sqrt(N_GUST_SINES / 2.0)  # std of Σ A sin(ωt + φ)
    assert np.all((std >= 0.0) & (std <= 1.5 + 1e-12))
    freq = gust[..., 1]
    assert np.all((freq >= 0.2 - 1e-12) & (freq <= 3.0 + 1e-12))
    yaw = spec.ref[:, 3, references.R.OFFSET]
    assert np.all(np.abs(yaw) <= 0.5 + 1e-12) and np.ptp(yaw) > 0.5


def test_train_draws_all_trajectory_families(train_draws):
    ref = train_draws.ref
    amps = ref[:, :, references.R.SINES::3]
    freqs = ref[:, :, references.R.SINES + 1::3]
    hover = np.all(amps[:, :3] == 0.0, axis=(1, 2))
    helix = ref[:, 2, references.R.RATE] != 0.0
    n_sines_x = np.count_nonzero(amps[:, 0], axis=1)
    figure8 = (n_sines_x == 1) & np.isclose(freqs[:, 1, 0], 2.0 * freqs[:, 0, 0]) & ~hover
    random = n_sines_x > 1
    circle = ~hover & ~helix & ~figure8 & ~random
    counts = [int(k.sum()) for k in (hover, helix, figure8, random, circle)]
    assert min(counts) > 10, f"hover, helix, figure8, random, circle: {counts}"


def _gust_std(spec) -> np.ndarray:
    gust = spec.dist[:, D.GUST:D.AIR].reshape(spec.n, 3, N_GUST_SINES, 3)
    return gust[:, 0, 0, 0] * math.sqrt(N_GUST_SINES / 2.0)


def _sense(group: str, what: str):
    """A sensing draw's value: noise deviation, smallest bias magnitude, or latency [s]."""
    from quad_env.physics.sensing import SE

    def value(spec):
        if what == "noise":
            return spec.sense[:, SE[f"{group.upper()}_NOISE"]]
        if what == "bias":
            i = SE[f"{group.upper()}_BIAS"]
            return np.abs(spec.sense[:, i:i + 3]).min(axis=1)
        return spec.sense[:, SE.ESTIMATOR_DELAY if group == "estimator" else SE.IMU_DELAY]
    return value


def _air_speed(spec) -> np.ndarray:
    return np.hypot(spec.dist[:, D.AIR], spec.dist[:, D.AIR + 1])


HELD_OUT = {
    # family: (axis, value of a draw, held out above (True) or below (False) every train draw)
    "eval-storm": [("gust_std", _gust_std, True)],
    "eval-heavy": [("mass_scale", lambda s: s.dist[:, D.MASS_SCALE], True)],
    "eval-mismatch": [("thrust_scale", lambda s: s.plant[:, P.THRUST_SCALE], False),
                      ("torque_scale", lambda s: s.plant[:, P.TORQUE_SCALE], True),
                      ("motor_time_constant", lambda s: s.plant[:, P.TAU:P.TAU + 4].min(1),
                       True)],
    # σ_w = 0.1 W20 at every altitude (MIL-F-8785C low altitude), so it stands for W20.
    "air-breeze": [("air_speed", _air_speed, True)],
    "air-turbulent": [("turbulence_wind6", lambda s: s.dist[:, D.TURB_SIGMA + 2], True)],
    "sense-onboard": [(f"{g}_{what}", _sense(g, what), True)
                      for g in ("position", "velocity", "attitude", "rate", "accel")
                      for what in ("noise", "bias")],
    "sense-latency": [(f"{g}_latency", _sense(g, "latency"), True) for g in ("estimator", "imu")],
}


def _sense_bias_max(spec, axis: str) -> np.ndarray:
    from quad_env.physics.sensing import SE

    i = SE[axis.upper()]
    return np.abs(spec.sense[:, i:i + 3]).max(axis=1)


@pytest.fixture(scope="module")
def many_training_draws():
    return {name: get_scenario(name).sample(np.random.default_rng(1), 2000)
            for name in TRAIN_SCENARIOS}


# The tests of many_training_draws on one xdist worker: the draws are made once, not per worker.
@pytest.mark.xdist_group("training-draws")
@pytest.mark.parametrize("training", TRAIN_SCENARIOS)
@pytest.mark.parametrize("name", (*EVAL_SCENARIOS, *AIR_SCENARIOS, *SENSING_SCENARIOS))
def test_evaluation_families_lie_outside_the_training_draws_on_their_axis(name, training,
                                                                          many_training_draws):
    """Draws against draws: 2000 of each training family, 200 of the family, on its axis."""
    family = get_scenario(name)
    draws = family.sample(np.random.default_rng(2), 200)
    train_draws = many_training_draws[training]
    for axis, value, above in HELD_OUT[name]:
        assert axis in family.held_out
        train_v, eval_v = value(train_draws), value(draws)
        if axis == "motor_time_constant":
            train_v = train_draws.plant[:, P.TAU:P.TAU + 4].max(axis=1)
        if axis.endswith("_bias"):  # every axis's bias above every training bias
            train_v = _sense_bias_max(train_draws, axis)
        if above:
            assert eval_v.min() > train_v.max(), axis
        else:
            assert eval_v.max() < train_v.min(), axis


@pytest.mark.xdist_group("training-draws")
def test_train_air_meets_moving_air_and_train_does_not(many_training_draws):
    """The training family with air draws airspeeds and turbulence over its whole range."""
    air = many_training_draws["train-air"]
    speed, sigma_w = _air_speed(air), air.dist[:, D.TURB_SIGMA + 2]
    assert speed.max() > 0.9 * 1.5 and speed.min() < 0.1
    assert sigma_w.max() > 0.9 * 0.1 * 10.0 and sigma_w.min() < 0.1
    still = many_training_draws["train"]
    assert not _air_speed(still).any() and not still.dist[:, D.TURB_SIGMA:D.TURB_SIGMA + 3].any()


def test_randomised_episodes_start_on_the_reference(train_draws):
    """Position and velocity of the reference at t = 0; thrust along m(a_d + g e_z)."""
    from scipy.spatial.transform import Rotation

    spec = train_draws
    r0 = references.evaluate(spec.ref, 0.0)
    x = spec.state0
    np.testing.assert_allclose(x[:, [X, Y, Z]], r0[:, 0, :3], atol=1e-12)
    np.testing.assert_allclose(x[:, [DX, DY, DZ]], r0[:, 1, :3], atol=1e-12)
    np.testing.assert_allclose(x[:, PSI], r0[:, 0, 3], atol=1e-12)
    assert np.abs(x[:, [DX, DY, DZ]]).max() > 0.3  # moving references are met moving
    p = DEFAULT_PARAMS.vehicle
    force = p.mass * r0[:, 2, :3] + [0.0, 0.0, p.mass * p.gravity]
    rot = Rotation.from_euler("ZYX", np.stack([x[:, PSI], x[:, THETA], x[:, PHI]], axis=1))
    thrust_axis = rot.apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(thrust_axis, force / np.linalg.norm(force, axis=1)[:, None],
                               atol=1e-12)
    thrust = p.thrust_coefficient * x[:, 12:16] ** 2
    np.testing.assert_allclose(thrust.sum(axis=1), np.linalg.norm(force, axis=1), rtol=1e-12)
    np.testing.assert_array_equal(x[:, [DPHI, DTHETA]], 0.0)


def test_a_reference_step_can_never_be_a_termination():
    """The rule: max_error >= the largest step the family meets + STEP_MARGIN."""
    from quad_env.episodes.scenarios import MAX_STEP_HEIGHT, STEP_MARGIN

    for s in SCENARIOS.values():
        if s.max_step > 0:
            assert s.max_error >= s.max_step + STEP_MARGIN, s.name
    assert get_scenario("train").max_step == MAX_STEP_HEIGHT
    with pytest.raises(ValueError, match="max_error.*10 m reference step"):
        Scenario("bad", duration=30.0, trajectories=("paper",), max_error=10.0)
    # A 20 s paper trajectory ends before its step at 25 s: any limit will do.
    assert Scenario("short", duration=20.0, trajectories=("paper",), max_error=1.0).max_step == 0


def test_draw_order_does_not_depend_on_infinite_ranges():
    """A fixed-infinite range still consumes its draws, so changing it leaves the rest alike."""
    a = Scenario("a", mass_scale=(1.0, 1.2), mass_time=(math.inf, math.inf))
    b = dataclasses.replace(a, name="b", mass_time=(5.0, 5.0))
    sa = a.sample(np.random.default_rng(4), 3)
    sb = b.sample(np.random.default_rng(4), 3)
    np.testing.assert_array_equal(sa.dist[:, D.MASS_SCALE], sb.dist[:, D.MASS_SCALE])
    np.testing.assert_array_equal(sa.state0, sb.state0)
    np.testing.assert_array_equal(sa.ref, sb.ref)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"duration": 0.0}, "duration"),
        ({"duration": -1.0}, "duration"),
        ({"duration": math.inf}, "duration"),
        ({"max_error": 0.0}, "max_error"),
        ({"trajectories": ("spiral",)}, "trajectories"),
        ({"trajectories": ()}, "trajectories"),
        ({"mass_scale": (1.3, 1.1)}, "mass_scale"),
        ({"wind_on": (5.0, 1.0)}, "wind_on"),
        ({"thrust_scale": (math.nan, 1.0)}, "thrust_scale"),
        ({"motor_time_constant": (0.007, 0.003)}, "motor_time_constant"),
    ],
)
def test_invalid_fields_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"Scenario\.{field}"):
        Scenario("bad", **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass_scale": (-1.0, -0.5)}, "mass_scale"),
        ({"thrust_scale": (0.0, 0.0)}, "thrust_scale"),
        ({"motor_time_constant": (-0.01, -0.005)}, "motor_time_constant"),
        ({"wind_magnitude": (-5.0, -1.0)}, "wind_magnitude"),
        ({"gust_frequency": (0.0, 3.0)}, "gust_frequency"),
        ({"position_noise": (-1.0, 0.0)}, "position_noise"),
        ({"imu_latency": (0.0, 0.5)}, "imu_latency"),
        ({"start_offset": -1.0}, "start_offset"),
        ({"wind": (1.0, math.nan, 0.0)}, "wind"),
    ],
)
def test_out_of_domain_fields_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"Scenario\.{field}"):
        Scenario("bad", **kwargs)


# Pinned draws: a fingerprint of each named scenario's first episodes from a fixed seed. A
# change to a distribution (a range, a family, the draw order, the authority filter) changes
# it: then bump the scenario's version and re-pin, on purpose.
PINNED = {
    # name: (version, Σ ref, Σ plant, Σ dist, Σ state0), finite entries
    "air-breeze": (1, 77.957466, 1694.786665, 557.439112, 3485.106086),
    "air-turbulent": (1, 77.957466, 1694.786665, 562.933865, 3485.106086),
    "beyond-authority": (1, 91.545417, 1694.786665, 233.6857, 3483.09476),
    "eval-heavy": (2, 77.957466, 1694.786665, 210.8771, 3485.106086),
    "eval-mismatch": (2, 114.701649, 1695.195497, 255.987695, 3488.279986),
    "eval-storm": (2, 74.744289, 1694.786665, 277.633946, 3489.592676),
    "hover": (1, 11.821962, 1694.786665, 173.170967, 3473.924036),
    "paper-mass": (0, 190.566371, 1694.786665, 260.167446, 3490.102073),
    "paper-nominal": (0, 190.566371, 1694.786665, 178.367446, 3490.102073),
    "paper-wind": (0, 190.566371, 1694.786665, 419.110119, 3490.102073),
    "sense-latency": (0, 77.957466, 1694.786665, 249.610299, 3485.106086),
    "sense-onboard": (0, 77.957466, 1694.786665, 249.610299, 3485.106086),
    "train": (4, 104.323594, 1694.723836, 369.949032, 3472.451232),
    "train-air": (1, 133.089402, 1694.704238, 683.749078, 3478.085814),
}


def _fingerprint(name: str) -> tuple:
    s = get_scenario(name)
    spec = s.sample(np.random.default_rng(2024), 4)
    def total(a):
        return round(float(a[np.isfinite(a)].sum()), 6)

    # Turbulence keys (integers up to 2**52) would drown the other slots: count them scaled.
    dist = spec.dist.copy()
    dist[:, D.TURB_KEY] /= 2.0**52
    return (s.version, total(spec.ref), total(spec.plant), total(dist), total(spec.state0))


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_pinned_draws_of_every_named_scenario(name):
    got = _fingerprint(name)
    assert got[0] == PINNED[name][0] and got[1:] == pytest.approx(PINNED[name][1:], rel=1e-9), (
        f"{name}'s draws changed: if on purpose, bump Scenario.version and re-pin {got}")


def test_termination_limits_are_the_documented_ones():
    """README, docs/evaluation.md: the limit L the failure-aware score holds failures at."""
    assert {n: s.max_error for n, s in SCENARIOS.items()} == {
        "paper-nominal": 15.0, "paper-wind": 15.0, "paper-mass": 15.0, "train": 15.0,
        "train-air": 15.0, "hover": 5.0, "eval-storm": 10.0, "eval-heavy": 5.0,
        "eval-mismatch": 5.0, "beyond-authority": 10.0, "air-breeze": 5.0, "air-turbulent": 5.0,
        "sense-onboard": 5.0, "sense-latency": 5.0}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_a_batch_of_generators_draws_what_each_draws_alone(name):
    """sample_many(rngs) row i == sample(rngs[i]) bit for bit, rejections included."""
    from gymnasium.utils import seeding

    s = get_scenario(name)
    seeds = range(7_000, 7_024)
    batch = s.sample_many([seeding.np_random(k)[0] for k in seeds])
    alone = [s.sample(seeding.np_random(k)[0]) for k in seeds]
    for field in ("ref", "plant", "dist", "state0"):
        np.testing.assert_array_equal(getattr(batch, field),
                                      np.concatenate([getattr(a, field) for a in alone]),
                                      err_msg=f"{name}.{field}")
    # The generators go on from the same place (what a vector env draws next is the same).
    rngs = [seeding.np_random(k)[0] for k in seeds]
    s.sample_many(rngs)
    one = seeding.np_random(seeds[-1])[0]
    s.sample(one)
    assert rngs[-1].random() == one.random()


def test_rejected_rows_redraw_from_their_own_generator():
    from gymnasium.utils import seeding

    s = get_scenario("beyond-authority")  # most draws are rejected: many redraw rounds
    rngs = [seeding.np_random(k)[0] for k in range(40)]
    batch = s.sample_many(rngs)
    for k in (0, 17, 39):
        np.testing.assert_array_equal(batch.dist[k], s.sample(seeding.np_random(k)[0]).dist[0])


def test_the_draw_order_is_the_declared_one():
    """The sampler draws in DRAWS order; toggling a draw shifts only the later ones."""
    from quad_env.episodes import draws as dr
    from quad_env.episodes import scenarios as sc
    from quad_env.physics.disturbance import air, coefficients, payload, wind
    from quad_env.physics.sensing import draw as sensing_draw

    names = [d.name for d in sc.DRAWS]
    assert names == ["trajectory", "coefficients", "force_wind", "gusts", "payload",
                     "start_offset", "moving_air", "sensing"]
    assert [d.draw for d in sc.DRAWS] == [
        dr.draw_trajectory, coefficients.draw, wind.draw_wind, wind.draw_gusts, payload.draw,
        dr.draw_start, air.draw, sensing_draw]
    assert Scenario.DRAWS is sc.DRAWS
    base = Scenario("base", trajectories=("circle", "figure8"), gust_std=(0.5, 1.0),
                    mass_scale=(1.0, 1.2), mass_time=(1.0, 5.0), start_offset=0.2,
                    wind_magnitude=(1.0, 2.0))

    def parts(s):
        spec = s.sample(np.random.default_rng(11), 3)
        return {"trajectory": spec.ref, "coefficients": spec.plant[:, P.THRUST_SCALE],
                "wind": spec.dist[:, D.WIND:D.WIND_OFF + 1],
                "gusts": spec.dist[:, D.GUST:D.AIR],
                "payload": spec.dist[:, D.MASS_TIME:D.GUST],
                "start": spec.state0[:, S.X]}

    ref = parts(base)
    # Each toggle changes how many numbers a draw takes: every draw after it moves, none before.
    for toggle, before, after in (
            (dict(motor_time_constant=(0.004, 0.006)), ["trajectory", "coefficients"],
             ["wind", "gusts", "payload", "start"]),
            (dict(wind_box=((-1.0, 1.0),) * 3), ["trajectory", "coefficients"],
             ["gusts", "payload", "start"]),
            (dict(air_speed=(1.0, 2.0)), list(ref), []),
            (dict(position_noise=(0.01, 0.02)), list(ref), [])):
        got = parts(dataclasses.replace(base, **toggle))
        for k in before:
            np.testing.assert_array_equal(got[k], ref[k], err_msg=f"{toggle}: {k} moved")
        for k in after:
            assert not np.array_equal(got[k], ref[k]), f"{toggle}: {k} did not move"


def test_every_scenario_field_is_owned_by_one_draw_or_the_scenario():
    from quad_env.episodes import scenarios as sc

    owned = [k for d in sc.DRAWS for k in d.settings]
    assert len(owned) == len(set(owned))
    own = {"name", "duration", "max_error", "authority", "held_out", "version"}
    fields = [f.name for f in dataclasses.fields(Scenario)]
    assert fields == [*(f.name for f in dataclasses.fields(sc.ScenarioBase)), *owned]
    assert set(fields) - set(owned) == own
    for d in sc.DRAWS:  # each field's default and annotation are its kind's
        for name, s in d.settings.items():
            f = Scenario.__dataclass_fields__[name]
            assert (f.default, f.type, f.metadata["kind"]) == (s.default, s.annotation, d.name)
