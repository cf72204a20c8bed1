"""The payload: from a drawn time on, the true mass and inertia are multiplied.

Its channel is the mass and inertia scale the plant integrates with (:func:`payload_scales`);
its margin the larger mass the rotors must carry.
"""

from __future__ import annotations

import math

import numpy as np

from quad_env.jit import inline
from quad_env.layout import Field, Layout
from quad_env.physics.disturbance.kind import Domain, Kind, Setting, uniform_or_never_into
from quad_env.physics.disturbance.layout import D

PARAMS = Layout("PP", (
    Field("mass_time", "s", "mass_time range ((inf, inf): never)", 2),
    Field("mass_scale", "-", "mass_scale range", 2),
    Field("inertia_scale", "-", "inertia_scale range", 2),
))
PP = PARAMS.index
VARIATES = Layout("PV", (
    Field("mass_time", "s", "time of the payload change"),
    Field("mass_scale", "-", "mass multiplier"),
    Field("inertia_scale", "-", "inertia multiplier"),
))
PV = VARIATES.index


@inline
def payload_scales(dist: np.ndarray, r: int, t: float, mass: float, inertia: float):
    """(mass scale, inertia scale) of row ``r`` of ``dist (n, DIST_SIZE)`` at ``t`` [s].

    The row's own once its payload time has come, else ``(mass, inertia)`` as they were. It
    takes the row's index, not a row view, whose reference count would cost an atomic pair
    every physics step.
    """
    if t >= dist[r, D.MASS_TIME]:
        return dist[r, D.MASS_SCALE], dist[r, D.INERTIA_SCALE]
    return mass, inertia


@inline
def draw(rng, n, p, v):
    """The payload time (or never), the mass and inertia scales, for ``n`` episodes."""
    uniform_or_never_into(rng, p[PP.MASS_TIME], p[PP.MASS_TIME + 1], n, v[:, PV.MASS_TIME])
    u = rng.uniform(p[PP.MASS_SCALE], p[PP.MASS_SCALE + 1], size=n)
    for i in range(n):
        v[i, PV.MASS_SCALE] = u[i]
    u = rng.uniform(p[PP.INERTIA_SCALE], p[PP.INERTIA_SCALE + 1], size=n)
    for i in range(n):
        v[i, PV.INERTIA_SCALE] = u[i]


class Payload(Kind):
    """``mass_time``, ``mass_scale``, ``inertia_scale``."""

    def pack(self, s):
        return PARAMS.pack(mass_time=s.mass_time, mass_scale=s.mass_scale,
                           inertia_scale=s.inertia_scale)

    def apply(self, s, v, spec, start):
        spec.dist[:, D.MASS_TIME] = v[:, PV.MASS_TIME]
        spec.dist[:, D.MASS_SCALE] = v[:, PV.MASS_SCALE]
        spec.dist[:, D.INERTIA_SCALE] = v[:, PV.INERTIA_SCALE]

    # Its demand on the rotors is its channel, payload_scales (the larger mass), which the
    # compiled balance evaluates on the time grid.


PAYLOAD = Payload("payload", {
    "mass_scale": Setting((1.0, 1.0), "Mass multiplier after the payload change [-].",
                          domain=Domain(strict=True), listed=True),
    "inertia_scale": Setting((1.0, 1.0), "Inertia multiplier after the payload change [-].",
                             domain=Domain(strict=True)),
    "mass_time": Setting((math.inf, math.inf), "Time of the payload change [s].",
                         domain=Domain(inf_ok=True), listed=True),
}, PARAMS, VARIATES, draw)
