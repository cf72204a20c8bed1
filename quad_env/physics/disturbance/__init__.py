"""Disturbances: the kinds an episode draws, one module each, and the row they fill.

* :mod:`~quad_env.physics.disturbance.wind` — the force wind and its gusts (a force);
* :mod:`~quad_env.physics.disturbance.payload` — a payload change (a mass and inertia scale);
* :mod:`~quad_env.physics.disturbance.coefficients` — thrust, torque and motor-lag errors (the
  plant vector);
* :mod:`~quad_env.physics.disturbance.air` — moving air with Dryden turbulence (an air velocity).

Each holds its scenario fields, draws, plant channel and authority margin
(:mod:`~quad_env.physics.disturbance.kind`); :mod:`~quad_env.physics.disturbance.layout` the
disturbance row they fill. The closed loop reads the channels; the scenarios draw the kinds in
the order of :data:`quad_env.episodes.scenarios.DRAWS`; the authority balance adds their
margins.
"""

from quad_env.physics.disturbance.air import (
    MOVING_AIR,
    air_force,
    air_velocity,
    air_velocity_row,
    init_turbulence,
    turbulence_coef,
)
from quad_env.physics.disturbance.coefficients import COEFFICIENTS
from quad_env.physics.disturbance.kind import RANGES, Balance, Domain, Kind, Setting
from quad_env.physics.disturbance.layout import (
    DIST,
    DIST_SIZE,
    N_GUST_SINES,
    D,
    no_disturbance,
    pack_disturbance,
)
from quad_env.physics.disturbance.payload import PAYLOAD, payload_scales
from quad_env.physics.disturbance.wind import (
    FORCE_WIND,
    GUSTS,
    external_force,
    external_force_times,
)

KINDS = (COEFFICIENTS, FORCE_WIND, GUSTS, PAYLOAD, MOVING_AIR)
"""Every disturbance kind, in the order the scenarios draw them."""

__all__ = ["COEFFICIENTS", "DIST", "DIST_SIZE", "FORCE_WIND", "GUSTS", "KINDS", "MOVING_AIR",
           "N_GUST_SINES", "PAYLOAD", "RANGES", "Balance", "D", "Domain", "Kind", "Setting",
           "air_force",
           "air_velocity", "air_velocity_row", "external_force", "external_force_times",
           "init_turbulence", "no_disturbance", "pack_disturbance", "payload_scales",
           "turbulence_coef"]
