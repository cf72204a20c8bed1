"""Moving air: a mean airspeed in a random heading plus Dryden turbulence, in the wind window.

It reaches the plant as an air velocity (:func:`air_velocity_row`): every aerodynamic term
sees the velocity relative to the air (:mod:`quad_env.physics.dynamics`). Its margin is an
equivalent force along the wind, read from the trim the vehicle was measured to hold in such
air (:func:`air_force`; the table is measured by :func:`quad_env.episodes.authority.trim_table`).
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.jit import inline, kernel
from quad_env.layout import Field, Layout
from quad_env.physics import portable, turbulence
from quad_env.physics.disturbance.kind import Domain, Kind, Setting
from quad_env.physics.disturbance.layout import D
from quad_env.physics.noise import KEY_LIMIT
from quad_env.physics.params import P

PARAMS = Layout("AP", (
    Field("speed", "m/s", "air_speed range", 2),
    Field("vertical", "m/s", "air_vertical range", 2),
    Field("wind6", "m/s", "turbulence_wind6 range", 2),
))
AP = PARAMS.index
VARIATES = Layout("AV", (
    Field("heading", "rad", "direction the mean air blows to"),
    Field("speed", "m/s", "mean horizontal speed"),
    Field("vertical", "m/s", "mean vertical speed"),
    Field("wind6", "m/s", "wind speed at 6 m (Dryden intensity)"),
    Field("key", "-", "turbulence noise key (an integer below 2**52)"),
))
AV = VARIATES.index

GUST_SIGMAS = 3.0
"""Turbulence taken into the balance at this many standard deviations."""


@inline
def air_velocity_row(dist, coef, turb, t, out):
    """Air velocity over the control period starting at ``t`` [s]: mean + turbulence."""
    if dist[D.WIND_ON] <= t < dist[D.WIND_OFF]:
        for a in range(3):
            out[a] = dist[D.AIR + a]
        turbulence.velocity_row(coef, turb, out)
    else:
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0


@kernel
def _air_record(dist, coef, turb, dt, steps, out):
    for r in range(dist.shape[0]):
        for k in range(steps):
            air_velocity_row(dist[r], coef[r], turb[r], k * dt, out[r, k])
            turbulence.step_row(coef[r], np.int64(dist[r, D.TURB_KEY]), k, turb[r])


@kernel
def init_turbulence(coef, dist, rows, turb):
    """The stationary initial Dryden filter state of each of ``rows`` (from its key)."""
    for r in rows:
        turbulence.init_row(coef[r], np.int64(dist[r, D.TURB_KEY]), turb[r])


def turbulence_coef(dist: np.ndarray, control_dt: float) -> np.ndarray:
    """The exactly sampled Dryden filters ``(n, turbulence.COEF_SIZE)`` of disturbance rows."""
    mean = dist[:, D.AIR:D.AIR + 3]
    return turbulence.discretise(dist[:, D.TURB_SIGMA:D.TURB_SIGMA + 3],
                                 dist[:, D.TURB_LENGTH:D.TURB_LENGTH + 3],
                                 turbulence.advection_speed(mean), mean, control_dt)


def air_velocity(dist: np.ndarray, control_dt: float, steps: int) -> np.ndarray:
    """World-frame air velocity ``(n, steps, 3)`` [m/s] over control periods 0…steps−1.

    The closed loop's own air model (mean wind, Dryden turbulence, wind window) for
    disturbances ``(n, DIST_SIZE)``, without flying: what each episode's vehicle meets.
    """
    d = np.ascontiguousarray(dist, dtype=np.float64)
    n = d.shape[0]
    coef = turbulence_coef(d, control_dt)
    turb = np.zeros((n, turbulence.STATE_SIZE))
    init_turbulence(coef, d, np.arange(n, dtype=np.int64), turb)
    out = np.empty((n, int(steps), 3))
    _air_record(d, coef, turb, float(control_dt), int(steps), out)
    return out


def air_force(spec, trim: tuple[np.ndarray, np.ndarray],
              gust_sigmas: float = GUST_SIGMAS) -> np.ndarray:
    """Equivalent force of each episode's airspeed wind ``(n, 3)`` [N, world frame].

    A force m g tan(θ) along the wind, θ the tilt the vehicle was measured to trim at (the
    table ``trim``: speeds [m/s], tilts [rad], inf where it could not hold) in air moving at
    the mean horizontal speed plus ``gust_sigmas`` σ_u; infinite beyond the speeds it could
    hold. Zero for episodes without airspeed wind. Vertical air is left to the margins.
    """
    dist = spec.dist
    mean = dist[:, D.AIR:D.AIR + 3]
    sigma = dist[:, D.TURB_SIGMA:D.TURB_SIGMA + 3]
    out = np.zeros((dist.shape[0], 3))
    rows = np.flatnonzero(np.any(mean != 0, axis=1) | np.any(sigma > 0, axis=1))
    if rows.size == 0:
        return out
    speeds, tilts = trim
    held = np.isfinite(tilts)
    top = speeds[held].max()
    axis = turbulence.wind_axis(mean[rows])
    speed = (np.sqrt(mean[rows, 0] * mean[rows, 0] + mean[rows, 1] * mean[rows, 1])
             + gust_sigmas * sigma[rows, 0])
    tilt = np.interp(speed, speeds[held], tilts[held])
    weight = spec.plant[rows, P.MASS] * spec.plant[rows, P.G]
    size = np.where(speed <= top, weight * portable.tan(tilt), np.inf)
    out[rows, :2] = size[:, None] * axis
    return out


@inline
def draw(rng, n, p, v):
    """Heading, mean speeds, the Dryden intensity and the noise key of ``n`` episodes."""
    heading = rng.uniform(0.0, 2 * math.pi, size=n)
    speed = rng.uniform(p[AP.SPEED], p[AP.SPEED + 1], size=n)
    vertical = rng.uniform(p[AP.VERTICAL], p[AP.VERTICAL + 1], size=n)
    wind6 = rng.uniform(p[AP.WIND6], p[AP.WIND6 + 1], size=n)
    key = rng.integers(0, KEY_LIMIT, size=n)
    for i in range(n):
        v[i, AV.HEADING] = heading[i]
        v[i, AV.SPEED] = speed[i]
        v[i, AV.VERTICAL] = vertical[i]
        v[i, AV.WIND6] = wind6[i]
        v[i, AV.KEY] = float(key[i])


class MovingAir(Kind):
    """``air_speed``, ``air_vertical``, ``turbulence_wind6``.

    Drawn only where a family has them, so the others draw what they drew before it existed.
    """

    def active(self, s) -> bool:
        return any(r != (0.0, 0.0) for r in (s.air_speed, s.air_vertical, s.turbulence_wind6))

    def random(self, s) -> bool:
        return super().random(s) or self.active(s)  # a random heading, turbulence noise

    def pack(self, s):
        return PARAMS.pack(speed=s.air_speed, vertical=s.air_vertical,
                           wind6=s.turbulence_wind6)

    def apply(self, s, v, spec, start):
        speed, heading = v[:, AV.SPEED], v[:, AV.HEADING]
        air = np.stack([speed * portable.cos(heading), speed * portable.sin(heading),
                        v[:, AV.VERTICAL]], axis=-1)
        if not np.all(np.isfinite(air)):
            raise ValueError(f"air velocity must be finite [m/s]; got {air[:2].tolist()}")
        sigma, length = turbulence.low_altitude(start[:, 0, 2], v[:, AV.WIND6])
        length = np.where(sigma > 0, length, 1.0)
        turbulence.check(sigma, length, np.ones(sigma.shape[0]))
        spec.dist[:, D.AIR:D.AIR + 3] = air
        spec.dist[:, D.TURB_SIGMA:D.TURB_SIGMA + 3] = sigma
        spec.dist[:, D.TURB_LENGTH:D.TURB_LENGTH + 3] = length
        spec.dist[:, D.TURB_KEY] = v[:, AV.KEY]

    def authority(self, spec, balance):
        balance.air_force = air_force(spec, balance.air_trim)  # held over the wind window


MOVING_AIR = MovingAir("moving_air", {
    "air_speed": Setting((0.0, 0.0), "Mean horizontal air velocity (airspeed wind, through the "
                         "aerodynamics) [m/s], in a uniformly random heading; it blows in the "
                         "wind window (``wind_on``, ``wind_duration``).", listed=True),
    "air_vertical": Setting((0.0, 0.0), "Mean vertical air velocity [m/s] (positive: "
                            "updraft).", domain=Domain(-math.inf)),
    "turbulence_wind6": Setting((0.0, 0.0), "Wind speed at 6 m, W20 [m/s], setting the "
                                "MIL-F-8785C low-altitude Dryden intensities and scale lengths "
                                "(quad_env.physics.turbulence) at the reference's starting "
                                "altitude; 0: none. Light ≈ 7.7, moderate ≈ 15, severe ≈ 23 "
                                "m/s.", listed=True),
}, PARAMS, VARIATES, draw)
