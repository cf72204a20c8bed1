"""Dryden turbulence: the MIL-F-8785C low-altitude model, sampled exactly, batched, seeded.

The air velocity an airspeed-wind episode sees is ``w(t) = w̄ + u ê_u + v ê_v + w ê_z`` [m/s,
world frame]: the mean wind w̄ plus Dryden turbulence with its longitudinal component u along
the mean wind's horizontal direction (ê_u; x when there is none), lateral v along
ê_v = ê_z × ê_u and vertical w. Frozen turbulence is carried past the vehicle at the
advection speed V (the mean wind speed, at least :data:`V_MIN`), so with a = V/L the one-sided
spectra over ω ∈ [0, ∞) [rad/s] are (MIL-F-8785C, 3.7.2)::

    Φ_u(ω) = σ_u² · 2L_u/(πV) · 1 / (1 + (L_u ω/V)²)
    Φ_v(ω) = σ_v² · L_v/(πV) · (1 + 3(L_v ω/V)²) / (1 + (L_v ω/V)²)²      (w likewise)

each integrating to σ². The shaping filters H_u = K_u/(1 + s/a) and
H_v = K_v (a² + √3 a s)/(s + a)² are sampled *exactly* at the control period Δt: with Φ = e^{AΔt}
and the stationary covariance P (closed form), x_{k+1} = Φ x_k + chol(P − Φ P Φᵀ) z_k reproduces
the continuous process at the samples for any Δt (Q_d = P − ΦPΦᵀ, evaluated as the integral
through incomplete gamma functions so that it stays accurate when Δt ≪ L/V), and
x_0 ~ N(0, P) makes it stationary from t = 0. The air is held over each control period, like
the force wind.

The white noise z is counter-based (:mod:`quad_env.physics.noise`): a SplitMix64 hash of
(episode key, control step, component) through Box–Muller. Every episode's turbulence is a
function of its key alone — seeds reproduce and a batch equals a loop of single envs bit for
bit, with no generator to carry per row.
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.jit import inline, kernel
from quad_env.layout import Field, Layout
from quad_env.physics import portable
from quad_env.physics.noise import gaussian

FT = 0.3048
"""One foot [m] (the military specifications are written in feet)."""
V_MIN = 1.0
"""Smallest advection speed [m/s]: near-calm air still carries its turbulence past slowly."""
ALTITUDE_RANGE_FT = (10.0, 1000.0)
"""Altitudes the low-altitude model is defined for [ft]; below 10 ft it is used at 10 ft."""

FIRST_ORDER = Layout("U", (  # layout-def
    Field("phi", "-", "transition Φ = e^{−aΔt}"),
    Field("gain", "m/s", "noise gain √(1 − Φ²)·σ"),
    Field("sigma", "m/s", "σ, the stationary deviation"),
))
"""The u filter's coefficients (a first-order block)."""
U = FIRST_ORDER.index
SECOND_ORDER = Layout("SO", (  # layout-def
    *(Field(n, "-", "transition Φ, row-major") for n in ("f11", "f12", "f21", "f22")),
    *(Field(n, "m/s", "Cholesky factor of the noise covariance Q_d")
      for n in ("l11", "l21", "l22")),
    *(Field(n, "-", "output row C") for n in ("c1", "c2")),
    *(Field(n, "m/s", "stationary √diag P") for n in ("p1", "p2")),
))
"""The v and w filters' coefficients (a second-order block each)."""
SO = SECOND_ORDER.index
SO_SIZE = SECOND_ORDER.size
COEF = Layout("K", (  # layout-def
    Field("on", "-", "1.0 if the row has turbulence, else 0.0 (the step is then skipped)"),
    Field("dir", "-", "ê_u's world x, y components", 2),
    Field("u", "-", "u: the first-order block (FIRST_ORDER)", FIRST_ORDER.size),
    Field("v", "-", "v: a second-order block (SECOND_ORDER)", SECOND_ORDER.size),
    Field("w", "-", "w: a second-order block, as v", SECOND_ORDER.size),
))
"""Discretised coefficients per row: a row of :func:`discretise`'s output."""
K = COEF.index
COEF_SIZE = COEF.size
STATE_SIZE = 5
"""Filter state per row: u, v (2), w (2)."""

_INIT = 8
"""Noise components 8..12 of step 0 draw the stationary initial state (steps use 0..4)."""


def low_altitude(altitude: np.ndarray, wind6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MIL-F-8785C low-altitude intensities and scale lengths.

    Args:
        altitude: height above ground ``(n,)`` [m] (clamped to 10–1000 ft).
        wind6: wind speed at 6 m (20 ft), W20 ``(n,)`` [m/s]: light ≈ 7.7, moderate ≈ 15,
            severe ≈ 23.

    Returns:
        σ ``(n, 3)`` [m/s] and L ``(n, 3)`` [m] for (u, v, w): σ_w = 0.1 W20,
        σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4, L_w = h and
        L_u = L_v = h / (0.177 + 0.000823 h)^1.2, with h in feet.

    Raises:
        ValueError: for a negative or non-finite altitude or wind.
    """
    alt = np.atleast_1d(np.asarray(altitude, dtype=np.float64))
    w20 = np.atleast_1d(np.asarray(wind6, dtype=np.float64))
    for name, v in (("altitude", alt), ("wind speed at 6 m", w20)):
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError(f"Dryden {name} {v.tolist()} is invalid; valid: finite >= 0")
    h = np.clip(alt / FT, *ALTITUDE_RANGE_FT)
    base = 0.177 + 0.000823 * h
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / portable.power(base, 0.4)
    l_w = h * FT
    l_uv = h / portable.power(base, 1.2) * FT
    return (np.stack([sigma_uv, sigma_uv, sigma_w], axis=-1),
            np.stack([l_uv, l_uv, l_w], axis=-1))


def check(sigma: np.ndarray, length: np.ndarray, speed: np.ndarray) -> None:
    """Raise a ValueError naming the first bad Dryden parameter (σ ≥ 0, L > 0, V > 0)."""
    for name, v, low, strict in (("intensity σ [m/s]", sigma, 0.0, False),
                                 ("scale length L [m]", length, 0.0, True),
                                 ("advection speed V [m/s]", speed, 0.0, True)):
        a = np.asarray(v, dtype=np.float64)
        bad = ~np.isfinite(a) | ((a <= low) if strict else (a < low))
        if np.any(bad):
            raise ValueError(f"Dryden {name} {a[bad].ravel()[:3].tolist()} is invalid; valid: "
                             f"finite {'>' if strict else '>='} {low}")


def psd(omega: np.ndarray, sigma: float, length: float, speed: float, axis: str) -> np.ndarray:
    """One-sided Dryden spectrum Φ(ω) [(m/s)²/(rad/s)] of ``axis`` ('u', 'v' or 'w')."""
    w = np.asarray(omega, dtype=np.float64)
    x2 = (length * w / speed) ** 2
    if axis == "u":
        return sigma**2 * 2 * length / (math.pi * speed) / (1 + x2)
    if axis in ("v", "w"):
        return sigma**2 * length / (math.pi * speed) * (1 + 3 * x2) / (1 + x2) ** 2
    raise ValueError(f"Dryden axis {axis!r} is invalid; valid: u, v, w")


def advection_speed(mean_air: np.ndarray) -> np.ndarray:
    """V ``(n,)`` [m/s]: the mean wind's speed, at least :data:`V_MIN`."""
    return np.maximum(np.linalg.norm(np.asarray(mean_air, dtype=np.float64), axis=-1), V_MIN)


def wind_axis(mean_air: np.ndarray) -> np.ndarray:
    """ê_u ``(n, 2)``: the horizontal direction of the mean air velocity ``(n, 3)`` (x if none)."""
    horizontal = np.asarray(mean_air, dtype=np.float64)[:, :2]
    norm = np.sqrt(horizontal[:, 0] * horizontal[:, 0] + horizontal[:, 1] * horizontal[:, 1])
    safe = np.where(norm > 0, norm, 1.0)[:, None]
    return np.where(norm[:, None] > 0, horizontal / safe, np.array([1.0, 0.0]))


def _second_order(sigma, length, speed, dt, out):
    """Exact sampling of H = K(a² + √3 a s)/(s + a)² into ``out (n, SO_SIZE)`` (``SO_*``)."""
    a = speed / length
    q = math.pi  # white-noise intensity of a unit one-sided spectrum
    k = sigma * np.sqrt(length / (math.pi * speed))
    p11 = q / (4 * portable.power(a, 3.0))
    p22 = q / (4 * a)
    e = portable.exp(-a * dt)
    # e^{AΔt} = e^{−aΔt} (I + Δt (A + aI)) for the double pole, A = [[0, 1], [−a², −2a]].
    f11, f12 = e * (1 + a * dt), e * dt
    f21, f22 = -e * a**2 * dt, e * (1 - a * dt)
    # Q_d = q ∫₀^Δt e^{As}BBᵀe^{Aᵀs} ds with e^{As}B = e^{−as}(s, 1 − as): moments
    # I_n = ∫₀^Δt sⁿ e^{−2as} ds = n!/(2a)^{n+1}·P(n+1, 2aΔt) through the regularised incomplete
    # gamma, accurate for any aΔt (P − ΦPΦᵀ would cancel catastrophically when aΔt is small).
    b = 2 * a
    x = b * dt
    i0 = portable.gammainc(1, x) / b
    i1 = portable.gammainc(2, x) / b**2
    i2 = 2 * portable.gammainc(3, x) / portable.power(b, 3.0)
    q11 = q * i2
    q12 = q * (i1 - a * i2)
    q22 = q * (i0 - 2 * a * i1 + a * a * i2)
    l11 = np.sqrt(np.maximum(q11, 0.0))
    l21 = np.where(l11 > 0, q12 / np.where(l11 > 0, l11, 1.0), 0.0)
    l22 = np.sqrt(np.maximum(q22 - l21 * l21, 0.0))
    on = sigma > 0
    cols = (f11, f12, f21, f22, l11, l21, l22, k * a * a, k * math.sqrt(3.0) * a,
            np.sqrt(p11), np.sqrt(p22))
    for j, c in enumerate(cols):
        out[:, j] = np.where(on, c, 0.0)


def discretise(sigma: np.ndarray, length: np.ndarray, speed: np.ndarray, mean_air: np.ndarray,
               dt: float) -> np.ndarray:
    """Coefficients ``(n, COEF_SIZE)`` of the exactly sampled filters at period ``dt`` [s].

    Args:
        sigma: intensities (u, v, w) ``(n, 3)`` [m/s].
        length: scale lengths ``(n, 3)`` [m].
        speed: advection speeds ``(n,)`` [m/s].
        mean_air: mean air velocity ``(n, 3)`` [m/s] (sets ê_u).
        dt: sample period [s].
    """
    sigma = np.asarray(sigma, dtype=np.float64)
    n = sigma.shape[0]
    length = np.where(sigma > 0, np.asarray(length, dtype=np.float64), 1.0)
    speed = np.asarray(speed, dtype=np.float64).reshape(n)
    check(sigma, length, speed)
    coef = np.zeros((n, COEF_SIZE))
    coef[:, K.ON] = np.any(sigma > 0, axis=1)
    coef[:, K.DIR:K.DIR + 2] = wind_axis(mean_air)
    phi_u = portable.exp(-speed / length[:, 0] * dt)
    coef[:, K.U + U.PHI] = phi_u
    coef[:, K.U + U.GAIN] = sigma[:, 0] * np.sqrt(-portable.expm1(-2 * speed / length[:, 0] * dt))
    coef[:, K.U + U.SIGMA] = sigma[:, 0]
    for axis, k0 in ((1, K.V), (2, K.W)):
        _second_order(sigma[:, axis], length[:, axis], speed, dt, coef[:, k0:k0 + SO_SIZE])
    return coef


@kernel
def init_row(coef: np.ndarray, key: int, x: np.ndarray) -> None:
    """Draw the stationary initial filter state ``x (5,)`` of one row."""
    for j in range(STATE_SIZE):
        x[j] = 0.0
    if coef[K.ON] == 0.0:
        return
    x[0] = coef[K.U + U.SIGMA] * gaussian(key, 0, _INIT)
    for axis in range(2):
        k0 = K.V + SO_SIZE * axis
        x[1 + 2 * axis] = coef[k0 + SO.P1] * gaussian(key, 0, _INIT + 1 + 2 * axis)
        x[2 + 2 * axis] = coef[k0 + SO.P2] * gaussian(key, 0, _INIT + 2 + 2 * axis)


@inline
def step_row(coef: np.ndarray, key: int, step: int, x: np.ndarray) -> None:
    """Advance one row's filter state ``x (5,)`` by one sample, with the noise of ``step``."""
    if coef[K.ON] == 0.0:
        return
    x[0] = coef[K.U + U.PHI] * x[0] + coef[K.U + U.GAIN] * gaussian(key, step, 0)
    for axis in range(2):
        k0 = K.V + SO_SIZE * axis
        i = 1 + 2 * axis
        z1 = gaussian(key, step, i)
        z2 = gaussian(key, step, i + 1)
        a = x[i]
        b = x[i + 1]
        x[i] = coef[k0 + SO.F11] * a + coef[k0 + SO.F12] * b + coef[k0 + SO.L11] * z1
        x[i + 1] = (coef[k0 + SO.F21] * a + coef[k0 + SO.F22] * b + coef[k0 + SO.L21] * z1
                    + coef[k0 + SO.L22] * z2)


@inline
def velocity_row(coef: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """Add the turbulence velocity of state ``x`` to ``out (3,)`` [m/s, world frame]."""
    if coef[K.ON] == 0.0:
        return
    u = x[0]
    v = coef[K.V + SO.C1] * x[1] + coef[K.V + SO.C2] * x[2]
    w = coef[K.W + SO.C1] * x[3] + coef[K.W + SO.C2] * x[4]
    cx = coef[K.DIR]
    cy = coef[K.DIR + 1]
    out[0] += cx * u - cy * v
    out[1] += cy * u + cx * v
    out[2] += w


@kernel
def _record(coef, keys, steps, out):
    x = np.empty(STATE_SIZE)
    for r in range(coef.shape[0]):
        init_row(coef[r], keys[r], x)
        for k in range(steps):
            for a in range(3):
                out[r, k, a] = 0.0
            velocity_row(coef[r], x, out[r, k])
            step_row(coef[r], keys[r], k, x)


def record(coef: np.ndarray, keys: np.ndarray, steps: int) -> np.ndarray:
    """Turbulence velocity ``(n, steps, 3)`` [m/s] of rows ``coef``/``keys`` at the samples.

    The same filters and noise as the closed loop: sample k is the air's turbulence over control
    period k.
    """
    coef = np.ascontiguousarray(coef, dtype=np.float64)
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    out = np.empty((coef.shape[0], int(steps), 3))
    _record(coef, keys, int(steps), out)
    return out
