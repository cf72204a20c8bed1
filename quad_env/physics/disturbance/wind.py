"""The force wind and its gusts: a world-frame force on the body (the paper's wind).

The force wind is constant in a window [on, off) — a fixed vector, a random direction of a
drawn magnitude (vertical part halved), plus a per-axis box — and the gusts add sums of
random sinusoids in the same window. Both reach the plant as one external force
(:func:`external_force_times`), which the rotors must cancel (authority).
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.jit import inline, kernel
from quad_env.layout import Field, Layout
from quad_env.physics import portable, trig
from quad_env.physics.disturbance.kind import Domain, Kind, Setting, uniform_or_never_into
from quad_env.physics.disturbance.layout import DIST_SIZE, N_GUST_SINES, D

WIND_PARAMS = Layout("WP", (
    Field("fixed", "-", "1 if the scenario fixes the wind force (Scenario.wind)"),
    Field("wind", "N", "that force", 3),
    Field("magnitude", "N", "wind_magnitude range (a random direction)", 2),
    Field("has_box", "-", "1 if wind_box is given"),
    Field("box", "N", "wind_box: (low, high) per axis", 6),
    Field("on", "s", "wind_on range", 2),
    Field("duration", "s", "wind_duration range ((inf, inf): for ever)", 2),
))
WP = WIND_PARAMS.index
WIND_VARIATES = Layout("WV", (
    Field("wind", "N", "the constant force", 3),
    Field("on", "s", "its start"),
    Field("off", "s", "its end"),
))
WV = WIND_VARIATES.index
GUST_PARAMS = Layout("GP", (
    Field("std", "N", "gust_std range", 2),
    Field("log_frequency", "log(rad/s)", "log of the gust_frequency range", 2),
))
GP = GUST_PARAMS.index
GUST_VARIATES = Layout("GV", (
    Field("std", "N", "the gusts' standard deviation per axis"),
    Field("log_frequency", "log(rad/s)", "log frequency per axis and sinusoid",
          3 * N_GUST_SINES),
    Field("phase", "rad", "phase per axis and sinusoid", 3 * N_GUST_SINES),
))
GV = GUST_VARIATES.index


@inline
def external_force_times(row: np.ndarray, t: np.ndarray, out: np.ndarray, n: int) -> None:
    """The wind and gust force of one disturbance ``row`` at the times ``t[:n]`` [s].

    Into ``out (3, ≥ n)`` [N, world frame]. The closed loop takes one time per vehicle and
    control period; the authority balance 16 points of the grid at a time, each sinusoid a
    loop over the times with no branch in it, which the compiler vectorises.
    """
    on, off = row[D.WIND_ON], row[D.WIND_OFF]
    blowing = False
    for v in range(n):
        blowing |= on <= t[v] < off
    if not blowing:  # none of the times is in the window: no sinusoid to evaluate
        for a in range(3):
            for v in range(n):
                out[a, v] = 0.0
        return
    for a in range(3):
        for v in range(n):
            out[a, v] = row[D.WIND + a]
        for k in range(N_GUST_SINES):
            j = D.GUST + (a * N_GUST_SINES + k) * 3
            amp, w, phase = row[j], row[j + 1], row[j + 2]
            if amp != 0.0:
                for v in range(n):
                    out[a, v] += amp * trig.sin(w * t[v] + phase)
    for v in range(n):
        blowing = on <= t[v] < off
        for a in range(3):
            out[a, v] = out[a, v] if blowing else 0.0


@kernel
def _external_force_grid(dist, t, out):
    f = np.empty((3, t.shape[0]))
    for r in range(dist.shape[0]):
        external_force_times(dist[r], t, f, t.shape[0])
        for k in range(t.shape[0]):
            for a in range(3):
                out[r, k, a] = f[a, k]


def external_force(dist: np.ndarray, t: np.ndarray) -> np.ndarray:
    """World-frame wind + gust force ``(n, T, 3)`` [N] at times ``t (T,)`` [s].

    The closed loop's own force model for disturbances ``(n, DIST_SIZE)``, on a time grid.
    """
    d = np.ascontiguousarray(dist, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != DIST_SIZE:
        raise ValueError(f"disturbances must be shaped (n, {DIST_SIZE}); got {d.shape}")
    tt = np.ascontiguousarray(np.atleast_1d(t), dtype=np.float64)
    out = np.empty((d.shape[0], tt.size, 3))
    _external_force_grid(d, tt, out)
    return out


@inline
def draw_wind(rng, n, p, v):
    """The force (fixed, or a random direction of a drawn size, plus the box) and its window."""
    if p[WP.FIXED] != 0.0:
        for i in range(n):
            for a in range(3):
                v[i, WV.WIND + a] = p[WP.WIND + a]
    else:
        direction = rng.normal(size=(n, 3))
        size = rng.uniform(p[WP.MAGNITUDE], p[WP.MAGNITUDE + 1], size=n)
        for i in range(n):
            x, y, z = direction[i, 0], direction[i, 1], direction[i, 2] * 0.5
            # numpy's norm along the last axis: √((x² + y²) + z²), in that order.
            norm = max(math.sqrt(x * x + y * y + z * z), 1e-9)
            v[i, WV.WIND] = x / norm * size[i]
            v[i, WV.WIND + 1] = y / norm * size[i]
            v[i, WV.WIND + 2] = z / norm * size[i]
    if p[WP.HAS_BOX] != 0.0:
        for a in range(3):
            u = rng.uniform(p[WP.BOX + 2 * a], p[WP.BOX + 2 * a + 1], size=n)
            for i in range(n):
                v[i, WV.WIND + a] += u[i]
    on = rng.uniform(p[WP.ON], p[WP.ON + 1], size=n)
    uniform_or_never_into(rng, p[WP.DURATION], p[WP.DURATION + 1], n, v[:, WV.OFF])
    for i in range(n):
        v[i, WV.ON] = on[i]
        v[i, WV.OFF] = on[i] + v[i, WV.OFF]


@inline
def draw_gusts(rng, n, p, v):
    """Each episode's gust intensity, then every sinusoid's log frequency, then its phase."""
    std = rng.uniform(p[GP.STD], p[GP.STD + 1], size=n)
    k = 3 * N_GUST_SINES
    logf = rng.uniform(p[GP.LOG_FREQUENCY], p[GP.LOG_FREQUENCY + 1], size=(n, k))
    phase = rng.uniform(0.0, 2 * math.pi, size=(n, k))
    for i in range(n):
        v[i, GV.STD] = std[i]
        for j in range(k):
            v[i, GV.LOG_FREQUENCY + j] = logf[i, j]
            v[i, GV.PHASE + j] = phase[i, j]


class ForceWind(Kind):
    """A constant world-frame force in a window: ``wind``, ``wind_magnitude``, ``wind_box``."""

    def pack(self, s):
        return WIND_PARAMS.pack(
            fixed=0.0 if s.wind is None else 1.0, wind=(0.0,) * 3 if s.wind is None else s.wind,
            magnitude=s.wind_magnitude, has_box=0.0 if s.wind_box is None else 1.0,
            box=np.zeros(6) if s.wind_box is None else np.ravel(s.wind_box),
            on=s.wind_on, duration=s.wind_duration)

    def check(self, s) -> None:
        if s.wind is not None and len(s.wind) != 3:
            raise ValueError(f"Scenario.wind = {s.wind!r}: need three forces (N)")
        if s.wind_box is not None:
            box = np.asarray(s.wind_box, dtype=np.float64)
            if box.shape != (3, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 0] > box[:, 1]):
                raise ValueError(
                    f"Scenario.wind_box = {s.wind_box!r} is invalid; valid: three finite "
                    "(low, high) ranges in N with low <= high"
                )

    def random(self, s) -> bool:
        return (super().random(s) or s.wind_box is not None
                or (s.wind is None and s.wind_magnitude != (0.0, 0.0)))  # a random direction

    def apply(self, s, v, spec, start):
        spec.dist[:, D.WIND:D.WIND + 3] = v[:, WV.WIND:WV.WIND + 3]
        spec.dist[:, D.WIND_ON] = v[:, WV.ON]
        spec.dist[:, D.WIND_OFF] = v[:, WV.OFF]

    # Its demand on the rotors is its channel, external_force_times (the gusts' with it),
    # which the compiled balance evaluates on the time grid.


class Gusts(Kind):
    """Sums of ``N_GUST_SINES`` random sinusoids per axis, in the wind's window."""

    def pack(self, s):
        return GUST_PARAMS.pack(std=s.gust_std, log_frequency=portable.log(s.gust_frequency))

    def random(self, s) -> bool:
        return s.gust_std != (0.0, 0.0)  # random phases (zero-amplitude gusts change nothing)

    def apply(self, s, v, spec, start):
        n = spec.dist.shape[0]
        k = (n, 3, N_GUST_SINES)
        amp = v[:, GV.STD].reshape(n, 1, 1) * math.sqrt(2.0 / N_GUST_SINES) * np.ones(k)
        freq = portable.exp(v[:, GV.LOG_FREQUENCY:GV.PHASE].reshape(k))
        phase = v[:, GV.PHASE:GV.PHASE + 3 * N_GUST_SINES].reshape(k)
        spec.dist[:, D.GUST:D.GUST + 9 * N_GUST_SINES] = np.stack([amp, freq, phase],
                                                                 axis=-1).reshape(n, -1)

    # Their force is in ForceWind's (one channel, external_force_times).


FORCE_WIND = ForceWind("force_wind", {
    "wind": Setting(None, "Fixed world-frame wind force (N); None draws a random direction "
                    "with ``wind_magnitude``.", "tuple[float, float, float] | None",
                    Domain(-math.inf), listed=True),
    "wind_magnitude": Setting((0.0, 0.0), "Random-direction wind force magnitude [N] "
                              "(vertical part scaled by 0.5).", listed=True),
    "wind_box": Setting(None, "Per-axis uniform wind force ranges (x, y, z) [N], added to the "
                        "above when given.", "tuple[Range, Range, Range] | None", None,
                        listed=True),
    "wind_on": Setting((0.0, 0.0), "Wind start time [s]."),
    "wind_duration": Setting((math.inf, math.inf), "How long the wind blows [s].",
                             domain=Domain(inf_ok=True)),
}, WIND_PARAMS, WIND_VARIATES, draw_wind)
"""The force wind (``wind_box`` is checked as a whole, :meth:`ForceWind.check`)."""
GUSTS = Gusts("gusts", {
    "gust_std": Setting((0.0, 0.0), "Standard deviation of the gust force per axis [N] (sum "
                        "of random sinusoids).", listed=True),
    "gust_frequency": Setting((0.2, 3.0), "Gust sinusoid frequencies, drawn log-uniformly "
                              "[rad/s].", domain=Domain(strict=True)),
}, GUST_PARAMS, GUST_VARIATES, draw_gusts)
