"""The disturbance row: one declaration of its slots, grouped by the kind that owns them.

A disturbance row ``(DIST_SIZE,)`` holds what the force wind (its force and window), the
payload, the gusts and the moving air (:mod:`quad_env.physics.disturbance`'s kinds) drew for
one episode. :func:`pack_disturbance` builds rows from named values.
"""

from __future__ import annotations

import numpy as np

from quad_env.layout import Field, Layout
from quad_env.physics import turbulence
from quad_env.physics.noise import KEY_LIMIT

N_GUST_SINES = 4
"""Gust sinusoids per axis."""
DIST = Layout("D", (  # layout-def
    # the force wind (wind.FORCE_WIND); its window also bounds the gusts and the moving air
    Field("wind", "N", "world-frame constant wind force", 3, ("wind_x", "wind_y", "wind_z")),
    Field("wind_on", "s", "start of the window in which wind, gusts and moving air act"),
    Field("wind_off", "s", "end of that window (exclusive)"),
    # the payload (payload.PAYLOAD)
    Field("mass_time", "s", "time of the payload change (inf: never)"),
    Field("mass_scale", "-", "mass multiplier from then on"),
    Field("inertia_scale", "-", "inertia multiplier from then on"),
    # the gusts (wind.GUSTS)
    Field("gust", "N, rad/s, rad", "per axis and sinusoid: amplitude, frequency, phase",
          3 * 3 * N_GUST_SINES),
    # the moving air (air.MOVING_AIR)
    Field("air", "m/s", "mean world-frame air velocity (airspeed wind)", 3),
    Field("turb_sigma", "m/s", "Dryden intensities σ_u, σ_v, σ_w (0: none)", 3),
    Field("turb_length", "m", "Dryden scale lengths L_u, L_v, L_w", 3),
    Field("turb_key", "-", "key of the episode's turbulence noise (an integer below 2**52)"),
))
"""A vehicle's disturbance row ``(DIST_SIZE,)`` (:func:`pack_disturbance` fills it)."""
D = DIST.index
DIST_SIZE = DIST.size


def no_disturbance(n: int) -> np.ndarray:
    """Disturbance rows ``(n, DIST_SIZE)`` that do nothing."""
    d = np.zeros((n, DIST_SIZE))
    d[:, D.WIND_ON] = 0.0
    d[:, D.WIND_OFF] = np.inf
    d[:, D.MASS_TIME] = np.inf
    d[:, D.MASS_SCALE] = 1.0
    d[:, D.INERTIA_SCALE] = 1.0
    return d


def pack_disturbance(
    *,
    wind: np.ndarray,
    wind_on: np.ndarray,
    wind_off: np.ndarray,
    gust_amplitude: np.ndarray,
    gust_frequency: np.ndarray,
    gust_phase: np.ndarray,
    mass_time: np.ndarray,
    mass_scale: np.ndarray,
    inertia_scale: np.ndarray,
    air: np.ndarray | None = None,
    turbulence_sigma: np.ndarray | None = None,
    turbulence_length: np.ndarray | None = None,
    turbulence_key: np.ndarray | None = None,
) -> np.ndarray:
    """Disturbance rows ``(n, DIST_SIZE)`` — the one place the layout is filled.

    Args:
        wind: constant world-frame wind force ``(n, 3)`` [N].
        wind_on: start of the window in which wind and gusts act ``(n,)`` [s].
        wind_off: its end (exclusive) ``(n,)`` [s].
        gust_amplitude: per axis and sinusoid ``(n, 3, N_GUST_SINES)`` [N].
        gust_frequency: likewise [rad/s].
        gust_phase: likewise [rad].
        mass_time: time of the payload change ``(n,)`` [s] (inf: never).
        mass_scale: mass multiplier from then on ``(n,)`` [-].
        inertia_scale: inertia multiplier from then on ``(n,)`` [-].
        air: mean world-frame air velocity ``(n, 3)`` [m/s] (default still air); acts, like
            the turbulence, in the wind's window.
        turbulence_sigma: Dryden intensities (u, v, w) ``(n, 3)`` [m/s] (default none).
        turbulence_length: Dryden scale lengths ``(n, 3)`` [m].
        turbulence_key: noise keys ``(n,)``, integers in [0, 2**52).

    Raises:
        ValueError: for a non-finite air velocity or bad Dryden parameters.
    """
    n = np.asarray(wind).shape[0]
    d = no_disturbance(n)
    if air is not None:
        a = np.asarray(air, dtype=np.float64)
        if a.shape != (n, 3) or not np.all(np.isfinite(a)):
            raise ValueError(f"air velocity must be finite and shaped ({n}, 3) [m/s]; got "
                             f"{a.tolist() if a.size <= 6 else a.shape}")
        d[:, D.AIR:D.AIR + 3] = a
    if turbulence_sigma is not None:
        sigma = np.asarray(turbulence_sigma, dtype=np.float64).reshape(n, 3)
        length = np.asarray(turbulence_length, dtype=np.float64).reshape(n, 3)
        turbulence.check(sigma, np.where(sigma > 0, length, 1.0), np.ones(n))
        key = np.asarray(turbulence_key, dtype=np.float64).reshape(n)
        if np.any((key < 0) | (key >= KEY_LIMIT) | (key != np.floor(key))):
            raise ValueError(f"turbulence keys must be integers in [0, 2**52); got {key[:3]}")
        d[:, D.TURB_SIGMA:D.TURB_SIGMA + 3] = sigma
        d[:, D.TURB_LENGTH:D.TURB_LENGTH + 3] = np.where(sigma > 0, length, 1.0)
        d[:, D.TURB_KEY] = key
    d[:, D.WIND:D.WIND + 3] = wind
    d[:, D.WIND_ON] = wind_on
    d[:, D.WIND_OFF] = wind_off
    d[:, D.GUST:D.AIR] = np.stack([gust_amplitude, gust_frequency, gust_phase],
                             axis=-1).reshape(n, -1)
    d[:, D.MASS_TIME] = mass_time
    d[:, D.MASS_SCALE] = mass_scale
    d[:, D.INERTIA_SCALE] = inertia_scale
    return d
