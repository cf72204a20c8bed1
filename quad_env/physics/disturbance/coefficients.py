"""Coefficient errors: the true plant's thrust and drag-torque scales and its motor lags.

The IBS keeps its nominal model; these change the plant vector the closed loop integrates
(its channel), and a thrust error scales the rotors' maximum thrust (its margin).
"""

from __future__ import annotations

from quad_env.jit import inline
from quad_env.layout import Field, Layout
from quad_env.physics.disturbance.kind import Domain, Kind, Setting
from quad_env.physics.params import P

PARAMS = Layout("CP", (
    Field("thrust", "-", "thrust_scale range", 2),
    Field("torque", "-", "torque_scale range", 2),
    Field("has_tau", "-", "1 if motor_time_constant is drawn"),
    Field("tau", "s", "motor_time_constant range", 2),
))
CP = PARAMS.index
VARIATES = Layout("CV", (
    Field("thrust_scale", "-", "true thrust / nominal"),
    Field("torque_scale", "-", "true drag torque / nominal"),
    Field("tau", "s", "motor time constants", 4),
))
CV = VARIATES.index


@inline
def draw(rng, n, p, v):
    """Thrust and torque scales, then (if drawn) four motor lags, for ``n`` episodes."""
    u = rng.uniform(p[CP.THRUST], p[CP.THRUST + 1], size=n)
    for i in range(n):
        v[i, CV.THRUST_SCALE] = u[i]
    u = rng.uniform(p[CP.TORQUE], p[CP.TORQUE + 1], size=n)
    for i in range(n):
        v[i, CV.TORQUE_SCALE] = u[i]
    if p[CP.HAS_TAU] != 0.0:
        tau = rng.uniform(p[CP.TAU], p[CP.TAU + 1], size=(n, 4))
        for i in range(n):
            for j in range(4):
                v[i, CV.TAU + j] = tau[i, j]


class Coefficients(Kind):
    """``thrust_scale``, ``torque_scale``, ``motor_time_constant`` (per rotor)."""

    def pack(self, s):
        tau = s.motor_time_constant
        return PARAMS.pack(thrust=s.thrust_scale, torque=s.torque_scale,
                           has_tau=0.0 if tau is None else 1.0,
                           tau=(0.0, 0.0) if tau is None else tau)

    def apply(self, s, v, spec, start):
        spec.plant[:, P.THRUST_SCALE] = v[:, CV.THRUST_SCALE]
        spec.plant[:, P.TORQUE_SCALE] = v[:, CV.TORQUE_SCALE]
        if s.motor_time_constant is not None:
            spec.plant[:, P.TAU:P.TAU + 4] = v[:, CV.TAU:CV.TAU + 4]

    def check(self, s) -> None:
        if s.motor_time_constant is not None and s.motor_time_constant[1] > 10.0:
            raise ValueError("Scenario.motor_time_constant is invalid; valid range is [0, 10] s")

    def authority(self, spec, balance):
        p = spec.plant
        balance.thrust_max = 4.0 * p[:, P.B] * p[:, P.THRUST_SCALE] * p[:, P.OMEGA_MAX] ** 2


COEFFICIENTS = Coefficients("coefficients", {
    "thrust_scale": Setting((1.0, 1.0), "True thrust / nominal thrust (coefficient error) [-].",
                            domain=Domain(strict=True), listed=True),
    "torque_scale": Setting((1.0, 1.0), "True drag torque / nominal [-].",
                            domain=Domain(strict=True), listed=True),
    "motor_time_constant": Setting(None, "Per-rotor motor lag range [s]; None keeps the "
                                   "nominal value.", "Range | None", listed=True),
}, PARAMS, VARIATES, draw)
