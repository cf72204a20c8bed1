"""Integral back-stepping (IBS) base controller, paper §3 as corrected in docs/model.md.

The controller knows only the nominal design model (:func:`quad_env.physics.params.pack_nominal`),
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
from dataclasses import astuple, dataclass, fields

import numpy as np

from quad_env.control.references import reference_block
from quad_env.jit import inline, kernel
from quad_env.layout import Field, Layout
from quad_env.physics import ieee, trig
from quad_env.physics.dynamics import SPIN, S, load_column, store_column, wrap_angle
from quad_env.physics.mixer import mix_lane
from quad_env.physics.params import N
from quad_env.physics.trig import sincos

N_INTEGRATORS = 6
"""Integrator states X1..X6 = ∫e1, ∫e3, ∫e5, ∫e7, ∫e9, ∫e11."""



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
        """The gains as the float64 vector :data:`GAINS` read by the compiled core.

        Every field, then the tilt limit's tangent and cosine (``tan_tilt``, ``cos_tilt``),
        computed once here instead of at every IBS call.
        """
        return GAINS.pack(**{f.name: getattr(self, f.name) for f in fields(self)},
                          tan_tilt=ieee.tan(self.max_tilt),
                          cos_tilt=float(trig.sincos_array(self.max_tilt)[1]))

    def loop(self, index: int) -> tuple[float, float, float]:
        """(c, c′, λ) of loop ``index``: 0 roll, 1 pitch, 2 yaw, 3 altitude, 4 x, 5 y."""
        return (getattr(self, f"c{2 * index + 1}"), getattr(self, f"c{2 * index + 2}"),
                getattr(self, f"lam{index + 1}"))


GAINS = Layout("G", (
    *(Field(f.name, "rad" if f.name == "max_tilt" else "-", "IBSGains." + f.name)
      for f in fields(IBSGains)),
    Field("tan_tilt", "-", "tan of the tilt limit"),
    Field("cos_tilt", "-", "cos of the tilt limit"),
))
"""The packed IBS gains (:meth:`IBSGains.pack`): the loop gains c1..c12, λ1..λ6, the limits."""
G = GAINS.index
GAINS_SIZE = GAINS.size

PAPER_GAINS = IBSGains()
"""The paper's attitude and altitude gains with our position gains (2, 0.5, 1)."""


@inline
def _attitude_args(fx: float, fy: float, fz: float, psi: float):
    """The arguments of :func:`force_attitude`'s asin and atan2 (arithmetic only)."""
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    nx, ny, nz = fx / norm, fy / norm, fz / norm
    sp, cp = sincos(psi)
    return min(max(nx * sp - ny * cp, -1.0), 1.0), nx * cp + ny * sp, nz


@inline
def force_attitude(fx: float, fy: float, fz: float, psi: float) -> tuple[float, float]:
    """Roll and pitch [rad] that point the thrust along the world force (fx, fy, fz) at yaw ψ.

    The exact inversion of erratum 6: n = F/‖F‖, φ = asin(n_x sψ − n_y cψ),
    θ = atan2(n_x cψ + n_y sψ, n_z). ``fz`` must be > 0.
    """
    sin_phi, y, x = _attitude_args(fx, fy, fz, psi)
    return ieee.asin(sin_phi), ieee.atan2(y, x)


@kernel
def force_attitudes(force: np.ndarray, psi: np.ndarray, out: np.ndarray) -> None:
    """:func:`force_attitude` of each row: forces ``(n, 3)`` [N], yaws ``(n,)`` → ``out (n, 2)``."""
    for r in range(force.shape[0]):
        out[r, 0], out[r, 1] = force_attitude(force[r, 0], force[r, 1], force[r, 2], psi[r])


@inline
def _loop(e: float, rate_ff: float, acc_ff: float, integ: float, rate: float, c: float,
          c_next: float, lam: float) -> float:
    """One back-stepping loop's demand for the error ``e`` (eqs. 16–23 corrected).

    With e′ = c·e + q̇_d + λ·S.X − q̇: (1 − c² + λ)·e + (c + c′)·e′ − c·λ·S.X + q̈_d.
    """
    e_rate = c * e + rate_ff + lam * integ - rate
    return (1.0 - c * c + lam) * e + (c + c_next) * e_rate - c * lam * integ + acc_ff


@inline
def _attitude_loop(e: float, integ: float, rate: float, c: float, c_next: float,
                   lam: float) -> float:
    """:func:`_loop` with zero desired rate and acceleration (roll and pitch)."""
    e_rate = c * e + lam * integ - rate
    return (1.0 - c * c + lam) * e + (c + c_next) * e_rate - c * lam * integ


WORK = Layout("W", (  # layout-def
    Field("e7", "m", "altitude error e7"),
    Field("e9", "m", "x error e9"),
    Field("e11", "m", "y error e11"),
    Field("fz", "N", "vertical desired force after the floor"),
    Field("floor", "-", "1 where the thrust floor shaped the demand"),
    Field("tilt", "-", "1 where the tilt limit shaped the demand"),
    Field("sin_phi", "-", "argument of φ_d's asin"),
    Field("atan_y", "N", "first argument of θ_d's atan2"),
    Field("atan_x", "N", "second argument of θ_d's atan2"),
    Field("phi_d", "rad", "desired roll φ_d"),
    Field("theta_d", "rad", "desired pitch θ_d"),
    Field("e5", "rad", "yaw error e5, wrapped"),
))
"""Rows of the IBS's block scratch ``(W_SIZE, lanes)``: what its three lane loops pass on."""
W = WORK.index
W_SIZE = WORK.size


@inline
def ibs_block(s, t, ref, design, integ, comp, dt, active, out, n) -> None:
    """One IBS evaluation for the ``n`` vehicles in the first lanes of a block.

    Two loops over the lanes are arithmetic and selects only, so that they vectorise; the
    asin, atan2 (quad_env.physics.ieee, with branches) and the yaw error's wrap have a loop
    of their own.

    Args:
        s: plant states ``(20, lanes)`` (see :mod:`quad_env.physics.dynamics`).
        t: times ``(lanes,)`` [s].
        ref: references ``(4, REF_SIZE, lanes)``.
        design: ``(nominal, gains)``: the nominal design-model vector ``(NOMINAL_SIZE,)`` and
            the :meth:`IBSGains.pack` vector.
        integ: integrators X1..X6 ``(6, lanes)``, advanced by forward Euler over ``dt`` unless
            saturated, in active lanes only.
        comp: compensation ``(4, lanes)`` (ΔFx, ΔFy, ΔFz [N, world], ΔMψ [N·m]).
        dt: the period the command is held for [s].
        active: lanes to evaluate ``(lanes,)`` bool; the others' outputs and integrators are
            left as they are.
        out: ``(rb, w, u_cmd, omega_cmd, u_applied, clipped)``, written in place: the
            reference ``(3, 4, lanes)`` (see
            :func:`quad_env.control.references.reference_block`), scratch
            ``(W_SIZE, lanes)``, U requested ``(4, lanes)``, rotor speed commands
            ``(4, lanes)`` [rad/s], U after rotor-speed clipping ``(4, lanes)``, and
            ``(lanes,)`` bool: a rotor speed was clipped.
        n: lanes in use.
    """
    nominal, gains = design
    rb, w, u_cmd, omega_cmd, u_applied, clipped = out
    c1, c2, c3, c4, c5, c6 = (gains[G.C1], gains[G.C2], gains[G.C3], gains[G.C4], gains[G.C5],
                              gains[G.C6])
    c7, c8, c9, c10, c11, c12 = (gains[G.C7], gains[G.C8], gains[G.C9], gains[G.C10],
                                 gains[G.C11], gains[G.C12])
    lam1, lam2, lam3, lam4, lam5, lam6 = (gains[G.LAM1], gains[G.LAM2], gains[G.LAM3],
                                          gains[G.LAM4], gains[G.LAM5], gains[G.LAM6])
    floor = gains[G.MIN_THRUST_FRACTION] * nominal[N.MASS] * nominal[N.G]
    tan_tilt, cos_tilt = gains[G.TAN_TILT], gains[G.COS_TILT]
    m = nominal[N.MASS]
    ixx, iyy, izz = nominal[N.IXX], nominal[N.IYY], nominal[N.IZZ]
    jtp, g = nominal[N.JTP], nominal[N.G]
    a1 = (iyy - izz) / ixx
    a2 = jtp / ixx
    a3 = (izz - ixx) / iyy
    a4 = jtp / iyy
    a5 = (ixx - iyy) / izz
    b, arm, d = nominal[N.B], nominal[N.ARM], nominal[N.D]
    lo, hi = nominal[N.OMEGA_MIN] ** 2, nominal[N.OMEGA_MAX] ** 2

    reference_block(ref, t, rb, n)
    # Position and altitude loops (eqs. 19–23 with the missing feed-forward restored), the
    # desired force with the compensation added before the inversion (docs/model.md,
    # Compensation slot), its thrust floor and tilt limit.
    for v in range(n):
        e9 = rb[0, 0, v] - s[S.X, v]
        ax = _loop(e9, rb[1, 0, v], rb[2, 0, v], integ[4, v], s[S.DX, v], c9, c10, lam5)
        e11 = rb[0, 1, v] - s[S.Y, v]
        ay = _loop(e11, rb[1, 1, v], rb[2, 1, v], integ[5, v], s[S.DY, v], c11, c12, lam6)
        e7 = rb[0, 2, v] - s[S.Z, v]
        az = _loop(e7, rb[1, 2, v], rb[2, 2, v], integ[3, v], s[S.DZ, v], c7, c8, lam4)
        fx = m * ax + comp[0, v]
        fy = m * ay + comp[1, v]
        fz = m * (g + az) + comp[2, v]
        floor_active = fz < floor
        fz = floor if floor_active else fz
        fh = math.sqrt(fx * fx + fy * fy)
        fh_max = fz * tan_tilt
        tilt_active = fh > fh_max
        scale = fh_max / fh
        fx = fx * scale if tilt_active else fx
        fy = fy * scale if tilt_active else fy
        w[W.SIN_PHI, v], w[W.ATAN_Y, v], w[W.ATAN_X, v] = _attitude_args(fx, fy, fz, s[S.PSI, v])
        w[W.E7, v], w[W.E9, v], w[W.E11, v] = e7, e9, e11
        w[W.FZ, v] = fz
        w[W.FLOOR, v] = 1.0 if floor_active else 0.0
        w[W.TILT, v] = 1.0 if tilt_active else 0.0
    for v in range(n):
        w[W.PHI_D, v] = ieee.asin(w[W.SIN_PHI, v])
        w[W.THETA_D, v] = ieee.atan2(w[W.ATAN_Y, v], w[W.ATAN_X, v])
        w[W.E5, v] = wrap_angle(rb[0, 3, v] - s[S.PSI, v])
    # Attitude loops (eqs. 16–18 corrected, erratum 3; desired rates are zero), the mixer and
    # conditional integration: nothing integrates while a rotor is clipped; the outer loops
    # also hold while the thrust floor or the tilt limit shapes their demand.
    for v in range(n):
        phi, dphi, theta, dtheta, dpsi = s[S.PHI, v], s[S.DPHI, v], s[S.THETA, v], s[S.DTHETA, v], \
            s[S.DPSI, v]
        omega_r = 0.0
        for i in range(4):
            omega_r += SPIN[i] * s[S.OMEGA + i, v]
        tilt = max(trig.cos(phi) * trig.cos(theta), cos_tilt)
        u1 = w[W.FZ, v] / tilt
        e1 = w[W.PHI_D, v] - phi
        u2 = ixx * (_attitude_loop(e1, integ[0, v], dphi, c1, c2, lam1)
                    - dtheta * dpsi * a1 + dtheta * a2 * omega_r)
        e3 = w[W.THETA_D, v] - theta
        u3 = iyy * (_attitude_loop(e3, integ[1, v], dtheta, c3, c4, lam2)
                    - dphi * dpsi * a3 - dphi * a4 * omega_r)
        e5 = w[W.E5, v]
        u4 = izz * (_loop(e5, rb[1, 3, v], rb[2, 3, v], integ[2, v], dpsi, c5, c6, lam3)
                    - dtheta * dphi * a5) + comp[3, v]
        o1, o2, o3, o4, p1, p2, p3, p4, clip = mix_lane(u1, u2, u3, u4, b, arm, d, lo, hi)
        on = active[v]
        hold = clip | (not on)
        hold_z = hold | (w[W.FLOOR, v] != 0.0)
        hold_xy = hold_z | (w[W.TILT, v] != 0.0)
        integ[0, v] = integ[0, v] if hold else integ[0, v] + e1 * dt
        integ[1, v] = integ[1, v] if hold else integ[1, v] + e3 * dt
        integ[2, v] = integ[2, v] if hold else integ[2, v] + e5 * dt
        integ[3, v] = integ[3, v] if hold_z else integ[3, v] + w[W.E7, v] * dt
        integ[4, v] = integ[4, v] if hold_xy else integ[4, v] + w[W.E9, v] * dt
        integ[5, v] = integ[5, v] if hold_xy else integ[5, v] + w[W.E11, v] * dt
        u_cmd[0, v] = u1 if on else u_cmd[0, v]
        u_cmd[1, v] = u2 if on else u_cmd[1, v]
        u_cmd[2, v] = u3 if on else u_cmd[2, v]
        u_cmd[3, v] = u4 if on else u_cmd[3, v]
        omega_cmd[0, v] = o1 if on else omega_cmd[0, v]
        omega_cmd[1, v] = o2 if on else omega_cmd[1, v]
        omega_cmd[2, v] = o3 if on else omega_cmd[2, v]
        omega_cmd[3, v] = o4 if on else omega_cmd[3, v]
        u_applied[0, v] = p1 if on else u_applied[0, v]
        u_applied[1, v] = p2 if on else u_applied[1, v]
        u_applied[2, v] = p3 if on else u_applied[2, v]
        u_applied[3, v] = p4 if on else u_applied[3, v]
        clipped[v] = clip & on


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
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> bool:
    """:func:`ibs_block` for one vehicle; updates the integrators ``integ (6,)`` in place.

    Args:
        x: plant state ``(20,)`` (see :mod:`quad_env.physics.dynamics`).
        t: time [s].
        ref_coeffs: reference ``(4, REF_SIZE)``.
        nominal: nominal design-model vector ``(NOMINAL_SIZE,)``.
        gains: :meth:`IBSGains.pack` vector.
        integ: integrators X1..X6, advanced by forward Euler over ``dt`` unless saturated.
        comp: compensation (ΔFx, ΔFy, ΔFz [N, world], ΔMψ [N·m]).
        dt: the period the command is held for [s].
        out: ``(ref_buf, u_cmd, omega_cmd, u_applied)``, written in place: the reference at
            ``t`` ``(3, 4)``, U requested ``(4,)``, rotor speed commands ``(4,)`` [rad/s] and
            U after rotor-speed clipping ``(4,)``.

    Returns:
        True if any rotor speed was clipped.
    """
    ref_buf, u_cmd, omega_cmd, u_applied = out
    s = np.empty((x.shape[0], 1))
    load_column(x, s, 0)
    ref = np.empty((4, ref_coeffs.shape[1], 1))
    for a in range(4):
        for j in range(ref_coeffs.shape[1]):
            ref[a, j, 0] = ref_coeffs[a, j]
    ig = np.empty((N_INTEGRATORS, 1))
    load_column(integ, ig, 0)
    cp = np.empty((4, 1))
    load_column(comp, cp, 0)
    rb = np.empty((3, 4, 1))
    uc, om, ua = np.empty((4, 1)), np.empty((4, 1)), np.empty((4, 1))
    clipped = np.empty(1, dtype=np.bool_)
    ibs_block(s, np.full(1, t), ref, (nominal, gains), ig, cp, dt, np.ones(1, dtype=np.bool_),
              (rb, np.empty((W_SIZE, 1)), uc, om, ua, clipped), 1)
    store_column(ig, 0, integ)
    store_column(uc, 0, u_cmd)
    store_column(om, 0, omega_cmd)
    store_column(ua, 0, u_applied)
    for i in range(3):
        for a in range(4):
            ref_buf[i, a] = rb[i, a, 0]
    return clipped[0]
