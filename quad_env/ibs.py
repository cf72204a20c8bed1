"""Integral back-stepping (IBS) base controller, paper §3 as corrected in docs/model.md.

The controller knows only the nominal design model (:func:`quad_env.params.pack_nominal`),
never the plant's true parameters. Per loop (c, c′, λ) the error dynamics have the
characteristic polynomial s³ + (c + c′)s² + (cc′ + 1 + λ)s + λc′.

Outer loop (eqs. 19–23 corrected): desired accelerations a_x*, a_y*, a_z*, then the desired
force F* = m(a_x*, a_y*, g + a_z*) + ΔF (compensation slot), with a floor on its vertical part
(guard for U1 → 0) and a tilt limit on its direction. Exact inversion for any ψ (erratum 6):
n = F*/|F*|, φ_d = asin(n_x sψ − n_y cψ), θ_d = atan2(n_x cψ + n_y sψ, n_z), and
U1 = F*_z / (cφ cθ) as eq. (20). Inner loop: eqs. (16)–(18) corrected, U4 += ΔMψ.
Desired angle rates and accelerations are taken as zero (unit-DC-gain attitude loop, as OS4).
Anti-windup: conditional integration — every integrator holds while any rotor is saturated;
the altitude integrator also holds on the thrust floor, the x/y integrators on the thrust
floor or the tilt limit (the paper has none).
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass

import numpy as np

from quad_env.dynamics import (
    DPHI,
    DPSI,
    DTHETA,
    DX,
    DY,
    DZ,
    OMEGA,
    PHI,
    PSI,
    SPIN,
    THETA,
    X,
    Y,
    Z,
    wrap_angle,
)
from quad_env import trig
from quad_env.jit import inline
from quad_env.mixer import mix_row
from quad_env.params import N_G, N_IXX, N_IYY, N_IZZ, N_JTP, N_MASS
from quad_env.references import reference_row
from quad_env.trig import sincos

OMEGA0 = OMEGA.start
"""State index of Ω1 (rotor speeds Ω1..Ω4 follow)."""
N_INTEGRATORS = 6
"""Integrator states X1..X6 = ∫e1, ∫e3, ∫e5, ∫e7, ∫e9, ∫e11."""

G_MAX_TILT, G_MIN_THRUST, G_TAN_TILT, G_COS_TILT = range(18, 22)
"""Slots of :meth:`IBSGains.pack` after the 18 loop gains (c1..c12, λ1..λ6)."""
GAINS_SIZE = 22


@dataclass(frozen=True)
class IBSGains:
    """IBS gains (paper §3; c9–c12, λ5, λ6 are our choice, docs/model.md) and output limits."""

    c1: float = 10.0
    c2: float = 2.0
    c3: float = 10.0
    c4: float = 2.0
    c5: float = 2.0
    c6: float = 2.0
    c7: float = 3.5
    c8: float = 1.5
    c9: float = 2.0
    c10: float = 0.5
    c11: float = 2.0
    c12: float = 0.5
    lam1: float = 1000.0
    lam2: float = 1000.0
    lam3: float = 0.01
    lam4: float = 0.1
    lam5: float = 1.0
    lam6: float = 1.0
    max_tilt: float = math.radians(45.0)
    """Largest commanded tilt of the thrust direction [rad].

    45°, limited by the attitude loop, not the rotors. T/W ≈ 3.5 would allow more (at 45° the
    thrust that holds altitude is 1.41 mg, leaving T_max cos 45° = 2.5 mg of vertical
    authority), but the paper's attitude gains give a lightly damped loop (ζ ≈ 0.16): a
    position step that saturates the tilt command peaks at 60°, 67° and 74° for limits of
    40°, 45° and 50° (docs/model.md, "Authority"). 45° keeps that peak 13° below the 80° tilt
    termination and lets the horizontal force reach the vertical one (40°: 0.84 of it)."""
    min_thrust_fraction: float = 0.1
    """Floor on the vertical desired force as a fraction of the nominal weight [-]."""

    def __post_init__(self) -> None:
        for name, value in zip(self.__dataclass_fields__, astuple(self), strict=True):
            if name == "max_tilt":
                ok = math.isfinite(value) and 0.0 < value < math.pi / 2
                valid = "(0, π/2) rad"
            elif name == "min_thrust_fraction":
                ok = math.isfinite(value) and 0.0 < value < 1.0
                valid = "(0, 1)"
            else:
                ok = math.isfinite(value) and value > 0.0
                valid = "(0, inf)"
            if not ok:
                raise ValueError(f"IBSGains.{name} = {value!r} is invalid; valid range is {valid}")

    def pack(self) -> np.ndarray:
        """The gains as a float64 vector ``(GAINS_SIZE,)`` read by the compiled core.

        The fields in order (slots 0–19), then the tilt limit's tangent and cosine
        (``G_TAN_TILT``, ``G_COS_TILT``), computed once here instead of at every IBS call.
        """
        return np.array([*astuple(self), math.tan(self.max_tilt), float(trig.sincos_array(self.max_tilt)[1])],
                        dtype=np.float64)

    def loop(self, index: int) -> tuple[float, float, float]:
        """(c, c′, λ) of loop ``index``: 0 roll, 1 pitch, 2 yaw, 3 altitude, 4 x, 5 y."""
        g = self.pack()
        return float(g[2 * index]), float(g[2 * index + 1]), float(g[12 + index])


PAPER_GAINS = IBSGains()
"""The paper's attitude and altitude gains with our position gains (2, 0.5, 1)."""


@inline
def force_attitude(fx: float, fy: float, fz: float, psi: float) -> tuple[float, float]:
    """Roll and pitch [rad] that point the thrust along the world force (fx, fy, fz) at yaw ψ.

    The exact inversion of erratum 6: n = F/‖F‖, φ = asin(n_x sψ − n_y cψ),
    θ = atan2(n_x cψ + n_y sψ, n_z). ``fz`` must be > 0.
    """
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    nx, ny, nz = fx / norm, fy / norm, fz / norm
    sp, cp = sincos(psi)
    phi = math.asin(min(max(nx * sp - ny * cp, -1.0), 1.0))
    theta = math.atan2(nx * cp + ny * sp, nz)
    return phi, theta


@inline
def ibs_row(
    x: np.ndarray,
    t: float,
    ref_coeffs: np.ndarray,
    nominal: np.ndarray,
    gains: np.ndarray,
    integ: np.ndarray,
    comp: np.ndarray,
    dt: float,
    ref_buf: np.ndarray,
    u_cmd: np.ndarray,
    omega_cmd: np.ndarray,
    u_applied: np.ndarray,
) -> bool:
    """One IBS evaluation for one vehicle; updates the integrators ``integ (6,)`` in place.

    Args:
        x: plant state ``(20,)`` (see :mod:`quad_env.dynamics`).
        t: time [s].
        ref_coeffs: reference ``(4, REF_SIZE)``.
        nominal: nominal design-model vector ``(NOMINAL_SIZE,)``.
        gains: :meth:`IBSGains.pack` vector.
        integ: integrators X1..X6, advanced by forward Euler over ``dt`` unless saturated.
        comp: compensation (ΔFx, ΔFy, ΔFz [N, world], ΔMψ [N·m]).
        dt: the period the command is held for [s].
        ref_buf: scratch ``(3, 4)``.
        u_cmd: output U requested ``(4,)``.
        omega_cmd: output rotor speed commands ``(4,)`` [rad/s].
        u_applied: output U after rotor-speed clipping ``(4,)``.

    Returns:
        True if any rotor speed was clipped.
    """
    c1, c2, c3, c4, c5, c6 = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    c7, c8, c9, c10, c11, c12 = gains[6], gains[7], gains[8], gains[9], gains[10], gains[11]
    lam1, lam2, lam3, lam4, lam5, lam6 = (gains[12], gains[13], gains[14], gains[15],
                                          gains[16], gains[17])
    min_thrust = gains[G_MIN_THRUST]
    m = nominal[N_MASS]
    ixx, iyy, izz = nominal[N_IXX], nominal[N_IYY], nominal[N_IZZ]
    jtp, g = nominal[N_JTP], nominal[N_G]
    a1 = (iyy - izz) / ixx
    a2 = jtp / ixx
    a3 = (izz - ixx) / iyy
    a4 = jtp / iyy
    a5 = (ixx - iyy) / izz

    reference_row(ref_coeffs, t, ref_buf)
    phi, dphi, theta, dtheta, psi, dpsi = x[PHI], x[DPHI], x[THETA], x[DTHETA], x[PSI], x[DPSI]
    z, dz, px, dpx, py, dpy = x[Z], x[DZ], x[X], x[DX], x[Y], x[DY]
    omega_r = 0.0
    for i in range(4):
        omega_r += SPIN[i] * x[OMEGA0 + i]

    # Position and altitude loops (eqs. 19–23 with the missing feed-forward restored).
    e9 = ref_buf[0, 0] - px
    e10 = c9 * e9 + ref_buf[1, 0] + lam5 * integ[4] - dpx
    ax = (1.0 - c9 * c9 + lam5) * e9 + (c9 + c10) * e10 - c9 * lam5 * integ[4] + ref_buf[2, 0]
    e11 = ref_buf[0, 1] - py
    e12 = c11 * e11 + ref_buf[1, 1] + lam6 * integ[5] - dpy
    ay = (1.0 - c11 * c11 + lam6) * e11 + (c11 + c12) * e12 - c11 * lam6 * integ[5] + ref_buf[2, 1]
    e7 = ref_buf[0, 2] - z
    e8 = c7 * e7 + ref_buf[1, 2] + lam4 * integ[3] - dz
    az = (1.0 - c7 * c7 + lam4) * e7 + (c7 + c8) * e8 - c7 * lam4 * integ[3] + ref_buf[2, 2]

    # Desired force, the compensation added before the inversion (docs/model.md, Compensation
    # slot).
    fx = m * ax + comp[0]
    fy = m * ay + comp[1]
    fz = m * (g + az) + comp[2]
    floor_active = fz < min_thrust * m * g
    if floor_active:
        fz = min_thrust * m * g
    fh = math.sqrt(fx * fx + fy * fy)
    fh_max = fz * gains[G_TAN_TILT]
    tilt_active = fh > fh_max
    if tilt_active:
        fx *= fh_max / fh
        fy *= fh_max / fh
    phi_d, theta_d = force_attitude(fx, fy, fz, psi)
    tilt = max(trig.cos(phi) * trig.cos(theta), gains[G_COS_TILT])
    u_cmd[0] = fz / tilt

    # Attitude loops (eqs. 16–18 corrected, erratum 3); desired rates are zero.
    e1 = phi_d - phi
    e2 = c1 * e1 + lam1 * integ[0] - dphi
    u_cmd[1] = ixx * ((1.0 - c1 * c1 + lam1) * e1 + (c1 + c2) * e2 - c1 * lam1 * integ[0]
                      - dtheta * dpsi * a1 + dtheta * a2 * omega_r)
    e3 = theta_d - theta
    e4 = c3 * e3 + lam2 * integ[1] - dtheta
    u_cmd[2] = iyy * ((1.0 - c3 * c3 + lam2) * e3 + (c3 + c4) * e4 - c3 * lam2 * integ[1]
                      - dphi * dpsi * a3 - dphi * a4 * omega_r)
    e5 = wrap_angle(ref_buf[0, 3] - psi)
    e6 = c5 * e5 + ref_buf[1, 3] + lam3 * integ[2] - dpsi
    u_cmd[3] = izz * ((1.0 - c5 * c5 + lam3) * e5 + (c5 + c6) * e6 - c5 * lam3 * integ[2]
                      + ref_buf[2, 3] - dtheta * dphi * a5) + comp[3]

    clipped = mix_row(u_cmd, nominal, omega_cmd, u_applied)
    # Conditional integration: nothing integrates while a rotor is clipped; the outer loops
    # also hold while the thrust floor or the tilt limit shapes their demand.
    if not clipped:
        integ[0] += e1 * dt
        integ[1] += e3 * dt
        integ[2] += e5 * dt
        if not floor_active:
            integ[3] += e7 * dt
        if not (tilt_active or floor_active):
            integ[4] += e9 * dt
            integ[5] += e11 * dt
    return clipped
