"""Named, versioned disturbance scenarios (docs/model.md, Authority; README, Scenarios).

A :class:`Scenario` is a frozen description of the distributions an episode is drawn from;
:meth:`Scenario.sample` turns a seeded generator into an
:class:`~quad_env.control.simulator.EpisodeSpec`.
Ranges are ``(low, high)`` tuples drawn uniformly; a fixed value is ``(v, v)``. The IBS always
uses the nominal parameters: the scenario changes only the true plant and the world.

Choices the paper leaves open (stated here and in docs/model.md):

* ``paper-wind``: a constant world-frame force (+10, +10, −10) N — 10 N per axis, z pushing
  down — acting from 10 s to 40 s of the 50 s run.
* ``paper-mass``: a payload that adds 30 % mass (and 15 % inertia) at t = 20 s.
* The paper gives no initial state: paper scenarios start at rest, hovering at the
  reference's initial point (1, 0, 6) m. They hold no randomness: every seed is the same
  episode, so statistics over seeds on them are degenerate (reported as such).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quad_env.control import references
from quad_env.control.ibs import PAPER_GAINS, force_attitudes
from quad_env.control.simulator import EpisodeSpec
from quad_env.episodes import draws
from quad_env.episodes.authority import inside, requirement
from quad_env.episodes.draws import MAX_STEP_HEIGHT, STEP_TIMES, TRAJECTORIES, TV
from quad_env.physics.disturbance import (
    COEFFICIENTS,
    FORCE_WIND,
    GUSTS,
    MOVING_AIR,
    PAYLOAD,
    RANGES,
    Domain,
    Kind,
    Setting,
    no_disturbance,
)
from quad_env.physics.dynamics import INFLOW, OMEGA, STATE_SIZE, S, static_inflow
from quad_env.physics.params import DEFAULT_PARAMS, P, PlantModel, QuadParams, pack_plant
from quad_env.physics.sensing import SENSING

# TRAJECTORIES: the families a scenario can draw from (a family listed twice is drawn twice as
# often); ``paper-steps`` is the paper's trajectory with a random phase and a random altitude
# step (3–10 m at 5–22 s), so that training meets saturated climbs like the paper's at 25 s.

Range = tuple[float, float]


class Generators:
    """Episode generators prepared once for the compiled draws (a numba typed list).

    numba unboxes a ``np.random.Generator`` in ≈ 50 µs; a vector env that draws from the same
    sub-env generators at every reset builds this once and reuses it. The generators are the
    same objects (their state is shared, not copied).
    """

    def __init__(self, rngs: Sequence[np.random.Generator]) -> None:
        from numba.typed import List

        self.rngs = list(rngs)
        if not self.rngs:
            raise ValueError("need at least one generator")
        self.typed = List(self.rngs)

    def __len__(self) -> int:
        return len(self.rngs)

START_MODES = ("reference", "rest")
AUTHORITY_MODES = ("inside", "beyond", "any")
MAX_ATTEMPTS = 1000
"""Rounds of redraws before a family whose ranges miss its authority is reported."""
PAPER_STEP_TIME = 25.0
"""Time of the paper trajectory's step [s]."""
STEP_MARGIN = 5.0
"""Termination rule: ``max_error`` ≥ the largest step + this [m] (a step is no termination)."""


@dataclass(frozen=True)
class ScenarioBase:
    """What every family states beside its kinds' settings (see :class:`Scenario`)."""

    name: str
    duration: float = 20.0
    """Episode length [s]."""
    max_error: float = 5.0
    """Position error beyond which the episode terminates [m]; at least the largest reference
    step the family can meet plus :data:`STEP_MARGIN`, so that a step never ends an episode."""
    authority: str = "inside"
    """Which draws are kept (quad_env.episodes.authority): ``inside`` the IBS's authority with
    margin, deliberately ``beyond`` it, or ``any`` (deterministic paper runs, tests)."""
    held_out: str = ""
    """For evaluation families: the axis on which they lie outside the training distribution."""
    version: int = 0
    """Bumped whenever the distribution changes."""

    DRAWS: ClassVar[tuple[Kind, ...]] = ()
    """What an episode draws, in the order it draws it (the class's kinds)."""
    DOMAINS: ClassVar[dict[str, Domain]] = {}
    """Every kind setting's valid values."""

    def __post_init__(self) -> None:
        from quad_env.episodes.field_checks import DURATION_VALID, MAX_DURATION, check_fields

        # Shapes and sizes first (a string, a one-element range, 1e9 s): nothing below, nor
        # any draw, then meets a value it cannot compare, unpack or allocate.
        choices = {name: s.choices for k in self.DRAWS for name, s in k.settings.items()
                   if s.choices}
        check_fields(self, {name: domain.inf_ok for name, domain in self.DOMAINS.items()},
                     {**choices, "authority": AUTHORITY_MODES})
        if not (math.isfinite(self.max_error) and self.max_error > 0):
            raise ValueError(
                f"Scenario.max_error = {self.max_error!r} is invalid; valid: finite > 0 m"
            )
        if not (math.isfinite(self.duration) and 0 < self.duration <= MAX_DURATION):
            raise ValueError(
                f"Scenario.duration = {self.duration!r} is invalid; valid: {DURATION_VALID}"
            )
        _check_choices("authority", self.authority, AUTHORITY_MODES)
        for k in self.DRAWS:
            for name, setting in k.settings.items():
                if setting.choices:
                    _check_choices(name, getattr(self, name), setting.choices)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple) and len(value) == 2 and f.type in RANGES:
                lo, hi = value
                if not (lo <= hi) or math.isnan(lo) or math.isnan(hi):
                    raise ValueError(f"Scenario.{f.name} = {value!r}: need low <= high")
        for name, domain in self.DOMAINS.items():
            domain.check(name, getattr(self, name))
        for k in self.DRAWS:
            k.check(self)
        if self.max_step > 0 and self.max_error < self.max_step + STEP_MARGIN:
            raise ValueError(
                f"Scenario.max_error = {self.max_error!r} m would end episodes at the "
                f"{self.max_step:g} m reference step itself; valid: >= {self.max_step:g} + "
                f"{STEP_MARGIN:g} m"
            )

    @classmethod
    def extend(cls, *kinds: Kind) -> type[ScenarioBase]:
        """A ``Scenario`` class that draws ``kinds`` after this one's (a plug-in's entry).

        Every family of the new class draws what it drew before, then the new kinds, each only
        where the family has it (:meth:`Kind.active`).
        """
        return scenario_class(cls.DRAWS + tuple(kinds))

    @property
    def max_step(self) -> float:
        """Largest reference altitude step an episode of this family meets [m]."""
        steps = [MAX_STEP_HEIGHT for kind, first in (("paper", PAPER_STEP_TIME),
                                                     ("paper-steps", STEP_TIMES[0]))
                 if kind in self.trajectories and self.duration > first]
        return max(steps, default=0.0)

    def sample(
        self,
        rng: np.random.Generator,
        n: int = 1,
        params: QuadParams = DEFAULT_PARAMS,
        max_tilt: float = PAPER_GAINS.max_tilt,
    ) -> EpisodeSpec:
        """Draw ``n`` episodes from ``rng`` (always in the same order, so seeds reproduce).

        Draws outside the family's :attr:`authority` (against the IBS tilt limit
        ``max_tilt`` [rad]) are rejected and redrawn from the same generator.

        Raises:
            ValueError: if :data:`MAX_ATTEMPTS` rounds of draws leave rows unfilled.
        """
        one = Generators([rng]).typed
        first = np.zeros(1, dtype=np.int64)
        out = self._draw(one, first, n, params)
        todo = np.flatnonzero(~self._keep(out, max_tilt))
        for _ in range(MAX_ATTEMPTS):
            if todo.size == 0:
                return out
            cand = self._draw(one, first, todo.size, params)
            keep = self._keep(cand, max_tilt)
            rows = todo[: int(keep.sum())]
            out.assign(rows, cand, keep)
            todo = todo[rows.size:]
        if todo.size == 0:
            return out
        raise self._exhausted(max_tilt)

    def sample_many(
        self,
        rngs: Sequence[np.random.Generator] | Generators,
        params: QuadParams = DEFAULT_PARAMS,
        max_tilt: float = PAPER_GAINS.max_tilt,
        rows: np.ndarray | None = None,
    ) -> EpisodeSpec:
        """One episode from each generator, as ``sample(rng, 1)`` draws it, built as a batch.

        Row ``k`` equals ``sample(rngs[k])`` bit for bit (each generator is drawn from exactly
        as it alone would be, rejections included); the episodes are drawn, assembled and
        checked for authority for all rows at once. ``rngs`` may be a :class:`Generators`
        (reused across calls: numba's unboxing of a generator costs ≈ 50 µs) with ``rows``
        picking which of its generators draw.

        Raises:
            ValueError: if a row needs more than :data:`MAX_ATTEMPTS` redraws.
        """
        gens = rngs if isinstance(rngs, Generators) else Generators(rngs)
        rows = np.arange(len(gens), dtype=np.int64) if rows is None else np.asarray(
            rows, dtype=np.int64)
        if rows.ndim != 1 or np.unique(rows).size != rows.size:
            raise ValueError(f"rows must name distinct generators; got {rows.tolist()[:8]}")
        out = self._draw(gens.typed, rows, 1, params)
        todo = np.flatnonzero(~self._keep(out, max_tilt))
        for _ in range(MAX_ATTEMPTS):
            if todo.size == 0:
                return out
            redraw = rows[todo]
            cand = self._draw(gens.typed, redraw, 1, params)
            keep = self._keep(cand, max_tilt)
            out.assign(todo[keep], cand, keep)
            todo = todo[~keep]
        if todo.size == 0:
            return out
        raise self._exhausted(max_tilt)

    def _exhausted(self, max_tilt: float) -> ValueError:
        return ValueError(
            f"scenario {self.name!r} drew no episode {self.authority} the IBS's authority in "
            f"{MAX_ATTEMPTS} rounds (tilt limit {math.degrees(max_tilt):.0f}°): widen its ranges"
        )

    def _keep(self, spec: EpisodeSpec, max_tilt: float) -> np.ndarray:
        if self.authority == "any":
            return np.ones(spec.n, dtype=bool)
        if self.authority == "inside":
            return inside(spec, self.duration, max_tilt)
        return requirement(spec, self.duration).beyond(max_tilt)

    def _draw(self, gens, rows: np.ndarray, m: int, params: QuadParams) -> EpisodeSpec:
        """``m`` episodes from each generator ``gens[rows]``: drawn, then applied in order."""
        variates = draws.draw_all(self, gens, rows, m)
        n = rows.size * m
        nominal = pack_plant(params)
        spec = EpisodeSpec(ref=references.empty(n), plant=np.tile(nominal, (n, 1)),
                           dist=no_disturbance(n), state0=np.empty((n, STATE_SIZE)))
        TRAJECTORY.apply(self, variates[0], spec, None)
        start = references.evaluate(spec.ref, 0.0)
        for d, v in zip(self.DRAWS[1:], variates[1:], strict=True):
            if d.active(self):
                d.apply(self, v, spec, start)
        spec.state0[:] = _start_state(start, variates[self.DRAWS.index(START)], nominal,
                                      self.start == "reference")
        return spec

    @property
    def airspeed(self) -> bool:
        """True if the family has airspeed wind (mean air velocity or turbulence)."""
        return MOVING_AIR.active(self)

    @property
    def deterministic(self) -> bool:
        """True if every seed draws the same episode (no kind of it draws anything random)."""
        return not any(k.random(self) for k in self.DRAWS if k.active(self))


def _check_choices(name: str, value, choices: tuple[str, ...]) -> None:
    """A name (or each of a tuple of names, non-empty by its shape check) among ``choices``."""
    names = (value,) if isinstance(value, str) else value
    if any(v not in choices for v in names):
        raise ValueError(f"Scenario.{name} = {value!r} is invalid; valid: {choices}")


class Trajectory(Kind):
    """The reference: a family drawn from ``trajectories``, its parameters, a yaw offset."""

    def random(self, s) -> bool:
        return set(s.trajectories) != {"paper"} or super().random(s)

    def pack(self, s):
        codes = [draws.TRAJECTORY_CODE[t] for t in s.trajectories]
        return np.concatenate([draws.TRAJECTORY_PARAMS.pack(yaw=s.yaw_offset, two=2.0,
                                                            count=len(codes)),
                               np.asarray(codes, dtype=np.float64)])

    def apply(self, s, v, spec, start):
        kinds = np.asarray(s.trajectories)[v[:, TV.FAMILY].astype(np.int64)]
        p = v[:, TV.PARAMS:TV.PARAMS + 6]
        for kind in dict.fromkeys(s.trajectories):
            rows = np.flatnonzero(kinds == kind)
            if rows.size == 0:
                continue
            q, m = p[rows], rows.size
            if kind == "paper":
                c = references.paper(m)
            elif kind == "paper-steps":
                c = references.circle(m, radius=1.0, omega=0.5, height=5.0, phase=q[:, 0],
                                      z_amplitude=1.0, step_time=q[:, 1], step_height=q[:, 2])
            elif kind == "hover":
                c = references.hover(m, position=q[:, :3])
            elif kind in ("circle", "helix"):
                c = references.circle(m, radius=q[:, 1], omega=q[:, 0], height=q[:, 2],
                                      phase=q[:, 3], z_amplitude=q[:, 4], climb_rate=q[:, 5])
            elif kind == "figure8":
                c = references.figure_eight(m, amplitude=q[:, 0], omega=q[:, 1],
                                            height=q[:, 2], phase=q[:, 3])
            else:
                c = v[rows, TV.RANDOM:].reshape(m, 4, references.REF_SIZE)
            spec.ref[rows] = c
        spec.ref[:, 3, references.R.OFFSET] += v[:, TV.YAW]


class StartOffset(Kind):
    """A random start offset from the reference's initial point, per axis (``start_offset``)."""

    def random(self, s) -> bool:
        return s.start_offset != 0.0

    def pack(self, s):
        return draws.START_PARAMS.pack(offset=s.start_offset)


TRAJECTORY = Trajectory("trajectory", {
    # a family listed twice is drawn twice as often
    "trajectories": Setting(("circle",), "Families drawn uniformly (see :data:`TRAJECTORIES`).",
                            "tuple[str, ...]", None, listed=True, choices=TRAJECTORIES),
    "yaw_offset": Setting((0.0, 0.0), "Constant yaw reference offset [rad].",
                          domain=Domain(-math.inf), listed=True),
}, draws.TRAJECTORY_PARAMS, draws.TRAJECTORY_VARIATES, draws.draw_trajectory)
START = StartOffset("start_offset", {
    "start": Setting("reference", "``reference``: start on the reference — its position and "
                     "velocity, the attitude and rotor speeds that produce its acceleration "
                     "(nominal model, no wind); ``rest``: at rest, hovering at the reference's "
                     "initial point (the paper's start).", "str", None, choices=START_MODES),
    "start_offset": Setting(0.0, "Largest random start offset from the reference's initial "
                            "point, per axis [m].", "float"),
}, draws.START_PARAMS, draws.START_VARIATES, draws.draw_start)
DRAWS = (TRAJECTORY, COEFFICIENTS, FORCE_WIND, GUSTS, PAYLOAD, START, MOVING_AIR, SENSING)
"""What an episode draws, in the order it draws it (tested, ``test_scenarios``): a new kind
goes last and draws only in the families that have it, so the others keep their episodes.
:class:`Scenario`'s fields are the settings of these kinds."""


def scenario_class(kinds: tuple[Kind, ...]) -> type[ScenarioBase]:
    """The frozen ``Scenario`` dataclass that draws ``kinds``, in that order.

    Its fields are :class:`ScenarioBase`'s, then every kind's settings in draw order, each with
    its default, annotation and domain.

    Raises:
        ValueError: if two kinds (or a kind and the base) declare one field.
    """
    own = {f.name for f in dataclasses.fields(ScenarioBase)}
    fields, domains, lines = [], {}, []
    for k in kinds:
        for name, s in k.settings.items():
            if name in own:
                raise ValueError(f"kind {k.name!r}: Scenario already has a field {name!r}")
            own.add(name)
            fields.append((name, s.annotation, dataclasses.field(
                default=s.default, metadata={"doc": s.doc, "kind": k.name})))
            if s.domain is not None:
                domains[name] = s.domain
            lines.append(f"    {name}: {s.doc} ({k.name})")
    doc = ("Distribution of episodes: a trajectory, disturbances, parameter errors, sensing.\n\n"
           "Besides :class:`ScenarioBase`'s fields, every kind's settings (the kind in "
           "brackets):\n\n" + "\n".join(lines))
    return dataclasses.make_dataclass(
        "Scenario", fields, bases=(ScenarioBase,), frozen=True,
        namespace={"DRAWS": tuple(kinds), "DOMAINS": domains, "__doc__": doc,
                   "__module__": __name__, "__qualname__": "Scenario"})


Scenario = scenario_class(DRAWS)
"""The scenario of the built-in kinds (:func:`scenario_class`); ``Scenario.extend(kind)`` one
that draws a plug-in kind too."""
DOMAINS: dict[str, Domain] = Scenario.DOMAINS
"""Every scenario field's valid values, from the draws that own them."""


def _start_state(r0: np.ndarray, offset: np.ndarray, p: np.ndarray,
                 on_reference: bool) -> np.ndarray:
    """Initial states ``(n, 20)``: on the reference (moving with it) or at rest at its start.

    ``r0``: each reference at t = 0 ``(n, 3, 4)``; ``offset``: the start draws'
    variates. On the reference the rotor force
    m(a_d + g e_z) of the nominal model is produced exactly: the attitude from the IBS's own
    inversion, each rotor at bΩ² = ‖F‖/4.
    """
    n = r0.shape[0]
    offset = offset[:, draws.SV.OFFSET:draws.SV.OFFSET + 3]
    acc = r0[:, 2, :3] if on_reference else np.zeros((n, 3))
    force = p[P.MASS] * acc
    force[:, 2] += p[P.MASS] * p[P.G]
    x = np.zeros((n, STATE_SIZE))
    x[:, S.X] = r0[:, 0, 0] + offset[:, 0]
    x[:, S.Y] = r0[:, 0, 1] + offset[:, 1]
    x[:, S.Z] = np.maximum(r0[:, 0, 2] + offset[:, 2], 0.5)
    x[:, S.PSI] = r0[:, 0, 3]
    if on_reference:
        x[:, S.DX], x[:, S.DY], x[:, S.DZ] = r0[:, 1, 0], r0[:, 1, 1], r0[:, 1, 2]
        x[:, S.DPSI] = r0[:, 1, 3]
    force = np.ascontiguousarray(force)
    angles = np.empty((n, 2))
    force_attitudes(force, np.ascontiguousarray(x[:, S.PSI]), angles)
    x[:, S.PHI], x[:, S.THETA] = angles[:, 0], angles[:, 1]
    fx, fy, fz = force[:, 0], force[:, 1], force[:, 2]
    x[:, OMEGA] = np.sqrt(np.sqrt(fx * fx + fy * fy + fz * fz) / (4.0 * p[P.B]))[:, None]
    if p[P.MODEL] != PlantModel.DESIGN:
        x[:, INFLOW] = static_inflow(x[:, OMEGA], p, x[:, S.Z, None])
    return x


# The paper's runs: its start (at rest), its 10 m step (hence the 15 m limit), no rejection.
_PAPER = dict(duration=50.0, trajectories=("paper",), max_error=15.0, start="rest",
              authority="any")

# Sensing grades (docs/model.md, "Sensing"; sources in its table): a range per field, drawn
# per episode. The training families span near-ideal to a good onboard estimator; the held-out
# evaluation families fly at its middle (every family but the paper runs and `hover` senses);
# `sense-onboard` lies above it on noise and bias, `sense-latency` on latency.
TRAIN_SENSING = dict(
    position_noise=(0.0, 0.02), velocity_noise=(0.0, 0.03), attitude_noise=(0.0, 0.003),
    rate_noise=(0.0, 0.002), accel_noise=(0.0, 0.05),
    position_bias=(0.0, 0.02), velocity_bias=(0.0, 0.01), attitude_bias=(0.0, 0.005),
    rate_bias=(0.0, 0.002), accel_bias=(0.0, 0.05),
    estimator_latency=(0.0, 0.02), imu_latency=(0.0, 0.004))
"""What the training families draw: from a perfect sensor to a good onboard estimator."""
GOOD_SENSING = dict(
    position_noise=(0.01, 0.01), velocity_noise=(0.015, 0.015), attitude_noise=(0.0015, 0.0015),
    rate_noise=(0.001, 0.001), accel_noise=(0.025, 0.025),
    position_bias=(0.0, 0.01), velocity_bias=(0.0, 0.005), attitude_bias=(0.0, 0.0025),
    rate_bias=(0.0, 0.001), accel_bias=(0.0, 0.025),
    estimator_latency=(0.01, 0.01), imu_latency=(0.002, 0.002))
"""The middle of the training range: the held-out families' sensors."""
ONBOARD_SENSING = dict(
    GOOD_SENSING,
    position_noise=(0.04, 0.06), velocity_noise=(0.04, 0.06), attitude_noise=(0.004, 0.006),
    rate_noise=(0.003, 0.004), accel_noise=(0.08, 0.12),
    position_bias=(0.03, 0.05), velocity_bias=(0.015, 0.025), attitude_bias=(0.01, 0.02),
    rate_bias=(0.003, 0.006), accel_bias=(0.08, 0.12),
    estimator_latency=(0.01, 0.02), imu_latency=(0.002, 0.004))
"""An onboard estimator's grade (GNSS/VIO + MEMS IMU): noise and bias above training's."""
LATENCY_SENSING = dict(GOOD_SENSING, estimator_latency=(0.04, 0.08), imu_latency=(0.006, 0.01))
"""Good sensors, slow to arrive: latencies above training's."""
SENSED_DISTURBANCE = dict(duration=20.0, trajectories=("circle", "figure8"),
                          wind_magnitude=(2.0, 5.0), gust_std=(0.5, 1.5), mass_scale=(1.0, 1.2),
                          mass_time=(2.0, 10.0))
"""What the sensing families compensate: force wind, gusts, a payload (inside training's)."""

TRAIN = Scenario(
    "train",
    duration=30.0,
    trajectories=("paper", "paper-steps", "paper-steps", "circle", "helix", "figure8",
                  "random", "hover"),
    wind_box=((-10.0, 10.0), (-10.0, 10.0), (-8.0, 3.0)),
    wind_on=(0.0, 20.0),
    wind_duration=(5.0, 30.0),
    gust_std=(0.0, 1.5),
    mass_scale=(0.85, 1.3),
    inertia_scale=(0.9, 1.2),
    mass_time=(0.0, 25.0),
    thrust_scale=(0.92, 1.08),
    torque_scale=(0.85, 1.15),
    motor_time_constant=(0.003, 0.007),
    yaw_offset=(-0.5, 0.5),
    max_error=15.0,
    **TRAIN_SENSING,
    version=4,
)
"""The training distribution (every draw inside the IBS's authority; v4: with sensing)."""

TRAIN_AIR = dataclasses.replace(
    TRAIN,
    name="train-air",
    air_speed=(0.0, 1.5),
    turbulence_wind6=(0.0, 10.0),
    version=1,
)
"""``train`` with moving air: the same force wind, gusts, payloads and coefficient errors, plus
a mean airspeed of 0–1.5 m/s (through the rotors and body drag) and Dryden turbulence up to
W20 = 10 m/s (between light and moderate), in the same wind window. Held out from it:
``air-breeze`` on the mean airspeed (2–8 m/s), ``air-turbulent`` on the turbulence's
intensity (12–16 m/s), the ``eval-*`` families on the axes they name against ``train``."""

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("paper-nominal", **_PAPER),
        Scenario("paper-wind", wind=(10.0, 10.0, -10.0), wind_on=(10.0, 10.0),
                 wind_duration=(30.0, 30.0), **_PAPER),
        Scenario("paper-mass", mass_scale=(1.3, 1.3), inertia_scale=(1.15, 1.15),
                 mass_time=(20.0, 20.0), **_PAPER),
        TRAIN,
        TRAIN_AIR,
        Scenario("hover", duration=10.0, trajectories=("hover",), version=1),
        # Held-out families: each lies outside `train` on the axis named in `held_out`.
        Scenario("eval-storm", duration=20.0, trajectories=("circle", "figure8"),
                 wind_magnitude=(1.0, 4.0), gust_std=(2.0, 2.5), max_error=10.0,
                 held_out="gust_std", **GOOD_SENSING, version=2),
        Scenario("eval-heavy", duration=20.0, trajectories=("circle", "figure8"),
                 mass_scale=(1.35, 1.5), inertia_scale=(1.2, 1.3), mass_time=(2.0, 8.0),
                 held_out="mass_scale", **GOOD_SENSING, version=2),
        Scenario("eval-mismatch", duration=20.0, trajectories=("circle", "figure8", "random"),
                 wind_magnitude=(2.0, 6.0), gust_std=(0.5, 1.5), thrust_scale=(0.85, 0.9),
                 torque_scale=(1.18, 1.25), motor_time_constant=(0.0075, 0.009),
                 held_out="thrust_scale, torque_scale, motor_time_constant", **GOOD_SENSING,
                 version=2),
        # Airspeed wind (through the rotors and body drag) with Dryden turbulence: `train` has
        # none; against `train-air`, `air-breeze` is held out on the mean airspeed and
        # `air-turbulent` on the turbulence's intensity.
        Scenario("air-breeze", duration=20.0, trajectories=("circle", "figure8"),
                 air_speed=(2.0, 8.0), turbulence_wind6=(4.0, 10.0),
                 held_out="air_speed", **GOOD_SENSING, version=1),
        Scenario("air-turbulent", duration=20.0, trajectories=("circle", "figure8"),
                 air_speed=(1.0, 4.0), turbulence_wind6=(12.0, 16.0),
                 held_out="turbulence_wind6", **GOOD_SENSING, version=1),
        # Sensing beyond training's: an onboard estimator's noise and bias, and long latency.
        Scenario("sense-onboard", **SENSED_DISTURBANCE, **ONBOARD_SENSING,
                 held_out="position_noise, velocity_noise, attitude_noise, rate_noise, "
                          "accel_noise, position_bias, velocity_bias, attitude_bias, "
                          "rate_bias, accel_bias", version=0),
        Scenario("sense-latency", **SENSED_DISTURBANCE, **LATENCY_SENSING,
                 held_out="estimator_latency, imu_latency", version=0),
        # Deliberately infeasible: steady wind the IBS cannot lean into. Reported apart.
        Scenario("beyond-authority", duration=20.0, trajectories=("circle", "figure8"),
                 wind_magnitude=(8.0, 16.0), max_error=10.0, authority="beyond",
                 held_out="authority", **GOOD_SENSING, version=1),
    )
}
"""The named scenarios: ``paper-*`` (the paper's runs), ``train`` and ``train-air`` (the
training distributions, randomised), ``hover``, the held-out ``eval-*``, ``air-*`` and
``sense-*`` families and ``beyond-authority``."""

PAPER_SCENARIOS = ("paper-nominal", "paper-wind", "paper-mass")
EVAL_SCENARIOS = ("eval-storm", "eval-heavy", "eval-mismatch")
AIR_SCENARIOS = ("air-breeze", "air-turbulent")
"""Held-out families with airspeed wind (quad_env.physics.turbulence), outside ``train-air``'s."""
SENSING_SCENARIOS = ("sense-onboard", "sense-latency")
"""Held-out families on sensing (quad_env.physics.sensing), outside the training families'."""
BEYOND_SCENARIOS = ("beyond-authority",)
"""Families drawn outside the IBS's authority: every compensator is expected to fail them."""
TRAIN_SCENARIO = "train"
TRAIN_SCENARIOS = ("train", "train-air")
"""The training distributions (``train``: force wind only; ``train-air``: with moving air)."""


def get_scenario(name: str | Scenario) -> Scenario:
    """The scenario called ``name`` (a :class:`Scenario` passes through).

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    if isinstance(name, ScenarioBase):
        return name
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown scenario {name!r}; valid: {', '.join(sorted(SCENARIOS))}"
        ) from None
