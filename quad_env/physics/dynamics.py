"""The plant: the paper's quadrotor model, compiled once, batched on a leading axis.

State layout ``(20,)`` per vehicle, the paper's order plus rotor speeds and induced velocities
(z up, ZYX Euler): ``[φ, φ̇, θ, θ̇, ψ, ψ̇, z, ż, x, ẋ, y, ẏ, Ω1..Ω4, v1..v4]`` in rad, rad/s, m,
m/s, rad/s, m/s.

Two models share this file (docs/model.md):

* the **design model**, eq. (7) with the corrected b1 = 1/Ixx, b2 = 1/Iyy, b3 = 1/Izz and the
  rotor map U ↔ Ω² — what the IBS controller assumes;
* the **full plant**: per-rotor blade-element thrust, hub force, drag torque and rolling
  moment (eqs. 2–5) with momentum-theory inflow per rotor, the corrected ground effect
  (eq. 6), body and propeller gyroscopic terms, hub-force moments Σ rᵢ × Fᵢ, body drag and the
  inertial counter-torque −J_TP Ω̇_r. Every aerodynamic term (rotor hub velocities, hence
  inflow, T, H, Q, Rm, and the body drag) sees the velocity relative to the air, v − w for a
  world-frame air velocity w; the rigid-body kinematics keep the ground-relative velocity.

Both integrate first-order motor lag toward the commanded speed clipped to [Ω_min, Ω_max].
The induced velocity of each rotor is a state: it relaxes to the momentum-theory value through
the Pitt–Peters apparent air mass (8/3)ρR³ (time constant ≈ 6 ms at hover), so the model is a
plain ODE — no iterative solve, exact RK4 order, and the same steady state as quasi-static
momentum theory.
The rotational equations keep the paper's near-hover form: Euler rates stand in for body
rates (J ω̇ = moments), as in eq. (7) and its moment lists.

Everything here is a numba-compiled function over plain arrays; the Python wrappers at the
bottom add batching and validation. The equations are written once, for a *block* of up to
:data:`LANES` vehicles in structure-of-arrays layout (:func:`derivative_block`,
:func:`rk4_block`), which the compiler vectorises across vehicles; :func:`derivative_row` is
that block with one lane. There is no other copy of these equations.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env.jit import inline, kernel, select, serial_and_parallel
from quad_env.layout import Field, Layout
from quad_env.physics.mixer import rotor_map
from quad_env.physics.params import PLANT_SIZE, P, PlantModel
from quad_env.physics.trig import sincos

STATE = Layout("S", (  # layout-def
    Field("phi", "rad", "roll φ"),
    Field("dphi", "rad/s", "roll rate φ̇"),
    Field("theta", "rad", "pitch θ"),
    Field("dtheta", "rad/s", "pitch rate θ̇"),
    Field("psi", "rad", "yaw ψ"),
    Field("dpsi", "rad/s", "yaw rate ψ̇"),
    Field("z", "m", "altitude z (up)"),
    Field("dz", "m/s", "vertical velocity ż"),
    Field("x", "m", "position x"),
    Field("dx", "m/s", "velocity ẋ"),
    Field("y", "m", "position y"),
    Field("dy", "m/s", "velocity ẏ"),
    Field("omega", "rad/s", "rotor speeds Ω1..Ω4", 4),
    Field("inflow", "m/s", "induced velocities v1..v4", 4),
))
"""The plant state, the paper's order plus rotor speeds and induced velocities."""
S = STATE.index
STATE_SIZE = STATE.size
OMEGA = STATE.slice("omega")
INFLOW = STATE.slice("inflow")

SPIN = np.array([1.0, -1.0, 1.0, -1.0])
"""Spin signs sᵢ: rotor i turns with angular velocity sᵢΩᵢ about body z (Ω_r = Σ sᵢΩᵢ)."""
ROTOR_X = np.array([-1.0, 0.0, 1.0, 0.0])
"""Rotor x positions in units of the arm length (docs/model.md: 1 at −l, 3 at +l)."""
ROTOR_Y = np.array([0.0, -1.0, 0.0, 1.0])
"""Rotor y positions in units of the arm length (2 at −l, 4 at +l)."""

CRASH_SPEED = 3.0
"""Downward speed at floor contact reported as a crash [m/s]."""
OMEGA_AERO_MIN = 1.0
"""Below this rotor speed the blade-element loads are taken as zero [rad/s]."""
APPARENT_MASS = 8.0 / 3.0
"""Pitt–Peters apparent mass of the air in the rotor disk, in units of ρR³ [-]."""
DESCENT_CLAMP = 0.5
"""Axial descent speed is clamped at this fraction of the hover induced velocity (vortex ring)."""
GROUND_FADE = 1.0 / 64.0
"""(R/4z)² at z = 2R: subtracted so the ground effect vanishes exactly above two radii."""

DESIGN_MODEL = float(PlantModel.DESIGN)
"""The packed plant's model code for the design model (compiled in as a constant)."""

@inline
def rotation_entries(phi: float, theta: float, psi: float):
    """Body-to-world rotation R = Rz(ψ)·Ry(θ)·Rx(φ) (eq. 1 corrected), row by row: R00 … R22.

    In registers, so that a loop over lanes vectorises.
    """
    sf, cf = sincos(phi)
    st, ct = sincos(theta)
    sp, cp = sincos(psi)
    return (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
            ct * sp, cf * cp + sf * st * sp, cf * st * sp - sf * cp,
            -st, sf * ct, cf * ct)


@inline
def rotation_row(phi: float, theta: float, psi: float, out: np.ndarray) -> None:
    """:func:`rotation_entries` into ``out (3, 3)``."""
    (out[0, 0], out[0, 1], out[0, 2], out[1, 0], out[1, 1], out[1, 2],
     out[2, 0], out[2, 1], out[2, 2]) = rotation_entries(phi, theta, psi)


@inline
def ground_effect_of(z: float, on: float, radius: float, height: float) -> float:
    """:func:`ground_effect` from the plant's entries: ``on`` (P.GROUND), R and h [m]."""
    if on == 0.0:
        return 0.0
    z_rotor = max(z + height, 0.5 * radius)
    return max((radius / (4.0 * z_rotor)) ** 2 - GROUND_FADE, 0.0)


@inline
def ground_effect(z: float, p: np.ndarray) -> float:
    """Share k_ge of the induced velocity removed near the floor (eq. 6 corrected).

    δv = v(R/4z_r)² with the rotor height z_r = max(z + h, R/2) (finite as z → 0), minus its
    value at two radii so that it vanishes exactly above z_r = 2R.
    """
    return ground_effect_of(z, p[P.GROUND], p[P.RADIUS], p[P.HEIGHT])


@inline
def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [−π, π) [rad]."""
    shifted = angle + math.pi
    if 0.0 <= shifted < 2.0 * math.pi:
        # Already in range: the modulo would return ``shifted`` itself (same bits, no fmod).
        return shifted - math.pi
    return shifted % (2.0 * math.pi) - math.pi


# --- The plant over a block of vehicles -------------------------------------------------------
# A block holds up to LANES vehicles in structure-of-arrays layout: states (20, lanes), plant
# vectors (PLANT_SIZE, lanes), one vehicle per column. Every stage of the derivative is a loop
# over the lanes with no calls in it (the trigonometry has a loop of its own) and no branch
# that cannot become a select, so the compiler evaluates several vehicles per instruction.
# Each lane does the scalar arithmetic in the scalar order (no fastmath: no reassociation, no
# fused multiply-add), so a vehicle's result does not depend on its lane, its block or the
# batch size: batch = loop bit for bit (for finite values; once a state is NaN, which stops
# its row, the NaN's sign bit may depend on the lane). Not so with Intel's SVML (jit.py).

LANES = 16
"""Vehicles per block (a block's scratch, ≈ 25 kB, stays in the L1 cache)."""

SCRATCH = Layout("T", (  # layout-def
    *(Field(n, "-", f"{what} of the stage's attitude") for n, what in (
        ("cf", "cos φ"), ("sf", "sin φ"), ("ct", "cos θ"), ("st", "sin θ"), ("cp", "cos ψ"),
        ("sp", "sin ψ"))),
    *(Field(f"r{i}{j}", "-", f"R[{i}, {j}] (body to world)") for i in range(3) for j in range(3)),
    *(Field(f"vw{a}", "m/s", f"air-relative velocity v − w, world {a}") for a in "xyz"),
    *(Field(f"vb{a}", "m/s", f"air-relative velocity Rᵀ(v − w), body {a}") for a in "xyz"),
    Field("rho_a", "kg/m", "ρA of a rotor disk (per RK4 step)"),
    Field("k_t", "kg/(m·rad)", "σaρA (per RK4 step)"),
    Field("descent", "m/s", "vortex-ring clamp on the axial speed (per RK4 step)"),
    Field("k_ge", "-", "ground-effect share of the induced velocity (of the stage's z)"),
    Field("apparent", "kg", "Pitt–Peters apparent air mass (per RK4 step)"),
    Field("omega_r", "rad/s", "Ω_r = Σ sᵢΩᵢ"),
    Field("omega_r_dot", "rad/s²", "Ω̇_r"),
    *(Field(f"fb{a}", "N", f"summed rotor force, body {a}") for a in "xyz"),
    *(Field(f"t{a}", "N·m", f"summed rotor moment, body {a}") for a in "xyz"),
    Field("hub_pitch", "rad", "(θ0 − θtw/2)/4 of the hub force (per RK4 step)"),
    Field("rm_pitch", "rad", "θ0/6 − θtw/8 of the rolling moment (per RK4 step)"),
))
"""Rows of a block's scratch ``(T_SIZE, lanes)``: trigonometry, R, air-relative velocity in
the world and body frames, the vehicle constants (once per RK4 step,
:func:`_vehicle_constants`), the ground effect (of the stage's z), Ω_r, Ω̇_r and the load
sums."""
T = SCRATCH.index
T_SIZE = SCRATCH.size


@inline
def derivative_block(s, cmd, p, force, air, mass_scale, inertia_scale, ds, tmp, n):
    """Time derivatives of the ``n`` vehicles in the first lanes of a block.

    Args:
        s: states ``(20, lanes)``, one vehicle per column.
        cmd: commanded rotor speeds ``(4, lanes)`` [rad/s] (clipped to the limits here).
        p: packed plant vectors ``(PLANT_SIZE, lanes)`` (see
        :func:`quad_env.physics.params.pack_plant`).
        force: external world-frame forces ``(3, lanes)`` [N] (the paper's force wind).
        air: world-frame air velocities ``(3, lanes)`` [m/s] (airspeed wind; the design model,
            which has no aerodynamics, ignores it).
        mass_scale: multipliers on the mass ``(lanes,)`` (payload change) [-].
        inertia_scale: multipliers on Ixx, Iyy, Izz ``(lanes,)`` [-].
        ds: output ``(20, lanes)``.
        tmp: scratch ``(T_SIZE, lanes)``.
        n: lanes in use.
    """
    _vehicle_constants(p, tmp, n)
    _derivative_stages(s, cmd, p, force, air, mass_scale, inertia_scale, ds, tmp, n)


@inline
def _vehicle_constants(p, tmp, n):
    """Each lane's vehicle constants: what the derivative reads from the plant vector alone.

    Computed once per RK4 step (the plant vector does not change within it), not per stage.
    """
    for v in range(n):
        radius = p[P.RADIUS, v]
        rho = p[P.RHO, v]
        area = math.pi * radius * radius
        rho_a = rho * area
        tmp[T.RHO_A, v] = rho_a
        tmp[T.K_T, v] = p[P.SIGMA_A, v] * rho_a
        # Vortex-ring clamp: the hover induced velocity of the nominal vehicle.
        v_hover = math.sqrt(p[P.MASS, v] * p[P.G, v] / (8.0 * rho_a))
        tmp[T.DESCENT, v] = -DESCENT_CLAMP * v_hover
        tmp[T.APPARENT, v] = APPARENT_MASS * rho * radius**3
        theta0, theta_tw = p[P.THETA0, v], p[P.THETA_TW, v]
        # The hub term was lam_v·(θ0 − θtw/2)/4; lam_v·((θ0 − θtw/2)/4) is the same number, a
        # division by 4 being exact (short of subnormals and overflow).
        tmp[T.HUB_PITCH, v] = (theta0 - 0.5 * theta_tw) / 4.0
        tmp[T.RM_PITCH, v] = theta0 / 6.0 - theta_tw / 8.0


@inline
def _derivative_stages(s, cmd, p, force, air, mass_scale, inertia_scale, ds, tmp, n):
    """:func:`derivative_block` once :func:`_vehicle_constants` has filled ``tmp``."""
    for v in range(n):
        tmp[T.SF, v], tmp[T.CF, v] = sincos(s[S.PHI, v])
        tmp[T.ST, v], tmp[T.CT, v] = sincos(s[S.THETA, v])
        tmp[T.SP, v], tmp[T.CP, v] = sincos(s[S.PSI, v])
    # Each stage owns its loop over the lanes: an inlined call inside the loop would bring the
    # refcount calls of its array arguments into the loop body and stop the vectoriser.
    _kinematics(s, cmd, p, air, ds, tmp, n)
    for i in range(4):
        _rotor_loads(s, p, ds, tmp, i, n)
    _body_accelerations(s, p, force, mass_scale, inertia_scale, ds, tmp, n)
    for v in range(n):
        if p[P.MODEL, v] == DESIGN_MODEL:
            _design_lane(s, p, force, mass_scale[v], inertia_scale[v], ds, tmp, v)


@inline
def _kinematics(s, cmd, p, air, ds, tmp, n):
    """R, the air-relative velocity, motor lag, kinematics and the ground effect (of z)."""
    for v in range(n):
        cf, sf, ct, st = tmp[T.CF, v], tmp[T.SF, v], tmp[T.CT, v], tmp[T.ST, v]
        cp, sp = tmp[T.CP, v], tmp[T.SP, v]
        # R (eq. 1); its third column is the thrust direction in the world frame.
        r00 = ct * cp
        r01 = sf * st * cp - cf * sp
        r02 = cf * st * cp + sf * sp
        r10 = ct * sp
        r11 = cf * cp + sf * st * sp
        r12 = cf * st * sp - sf * cp
        r20 = -st
        r21 = sf * ct
        r22 = cf * ct
        tmp[T.R00, v] = r00
        tmp[T.R01, v] = r01
        tmp[T.R02, v] = r02
        tmp[T.R10, v] = r10
        tmp[T.R11, v] = r11
        tmp[T.R12, v] = r12
        tmp[T.R20, v] = r20
        tmp[T.R21, v] = r21
        tmp[T.R22, v] = r22
        omega_r = 0.0
        omega_r_dot = 0.0
        for i in range(4):
            omega_r += SPIN[i] * s[S.OMEGA + i, v]
            # Motor lag Ω̇ᵢ = (clip(Ω_cmd,ᵢ) − Ωᵢ)/τᵢ (τᵢ = 0: RK4 sets the speed, Ω̇ᵢ = 0).
            tau = p[P.TAU + i, v]
            clipped = min(max(cmd[i, v], p[P.OMEGA_MIN, v]), p[P.OMEGA_MAX, v])
            rate = (clipped - s[S.OMEGA + i, v]) / tau if tau > 0.0 else 0.0
            ds[S.OMEGA + i, v] = rate
            omega_r_dot += SPIN[i] * rate
        tmp[T.OMEGA_R, v] = omega_r
        tmp[T.OMEGA_R_DOT, v] = omega_r_dot
        ds[S.PHI, v] = s[S.DPHI, v]
        ds[S.THETA, v] = s[S.DTHETA, v]
        ds[S.PSI, v] = s[S.DPSI, v]
        ds[S.Z, v] = s[S.DZ, v]
        ds[S.X, v] = s[S.DX, v]
        ds[S.Y, v] = s[S.DY, v]
        # Air-relative velocity v − w (world) and v_b = Rᵀ (v − w) (body).
        vwx, vwy, vwz = s[S.DX, v] - air[0, v], s[S.DY, v] - air[1, v], s[S.DZ, v] - air[2, v]
        tmp[T.VWX, v] = vwx
        tmp[T.VWY, v] = vwy
        tmp[T.VWZ, v] = vwz
        tmp[T.VBX, v] = r00 * vwx + r10 * vwy + r20 * vwz
        tmp[T.VBY, v] = r01 * vwx + r11 * vwy + r21 * vwz
        tmp[T.VBZ, v] = r02 * vwx + r12 * vwy + r22 * vwz
        tmp[T.K_GE, v] = ground_effect_of(s[S.Z, v], p[P.GROUND, v], p[P.RADIUS, v],
                                          p[P.HEIGHT, v])
        tmp[T.FBX, v] = 0.0
        tmp[T.FBY, v] = 0.0
        tmp[T.FBZ, v] = 0.0
        tmp[T.TX, v] = 0.0
        tmp[T.TY, v] = 0.0
        tmp[T.TZ, v] = 0.0


@inline
def _rotor_loads(s, p, ds, tmp, i, n):
    """Rotor ``i`` of every lane: inflow rate, blade-element loads (eqs. 2–6), their sums."""
    for v in range(n):
        arm = p[P.ARM, v]
        h = p[P.HEIGHT, v]
        radius = p[P.RADIUS, v]
        theta0 = p[P.THETA0, v]
        theta_tw = p[P.THETA_TW, v]
        cd = p[P.CD, v]
        lift_slope = p[P.LIFT_SLOPE, v]
        k_t = tmp[T.K_T, v]
        apparent_mass = tmp[T.APPARENT, v]
        dphi, dtheta, dpsi = s[S.DPHI, v], s[S.DTHETA, v], s[S.DPSI, v]
        omega = s[S.OMEGA + i, v]
        vi = max(s[S.INFLOW + i, v], 0.0)
        rx = ROTOR_X[i] * arm
        ry = ROTOR_Y[i] * arm
        # Rotor hub velocity v_b + ω × rᵢ with rᵢ = (rx, ry, h).
        vx = tmp[T.VBX, v] + dtheta * h - dpsi * ry
        vy = tmp[T.VBY, v] + dpsi * rx - dphi * h
        vc = max(tmp[T.VBZ, v] + dphi * ry - dtheta * rx, tmp[T.DESCENT, v])
        vxy2 = vx * vx + vy * vy
        lam = vc + vi
        # Momentum theory: 2ρA·vᵢ·|v_rotor + vᵢ| is the thrust the induced flow carries.
        momentum = 2.0 * tmp[T.RHO_A, v] * vi * math.sqrt(vxy2 + lam * lam)
        tip = omega * radius
        # Inflow with the ground-effect correction (eq. 6 corrected: δv = vᵢ(R/4z)²).
        lam_v = vc + vi * (1.0 - tmp[T.K_GE, v])
        # Eq. (2) multiplied out by (ΩR)²: λ(ΩR)² = (ΩR)·lam_v, μ²(ΩR)² = vxy².
        thrust = k_t * ((tip * tip / 6.0 + vxy2 / 4.0) * theta0
                        - (tip * tip + vxy2) * theta_tw / 8.0 - tip * lam_v / 4.0)
        # A thrust coefficient error scales the blade loads; the inflow follows the true thrust.
        thrust = max(thrust, 0.0) * p[P.THRUST_SCALE, v]
        # Eq. (3): hub force, opposite to the in-plane airspeed of the hub.
        hub = k_t * (tip * cd / (4.0 * lift_slope) + lam_v * tmp[T.HUB_PITCH, v])
        hx = -hub * vx
        hy = -hub * vy
        # Eq. (4): drag torque on the rotor; the body feels −sᵢQᵢ.
        q = (
            k_t
            * radius
            * ((tip * tip + vxy2) * cd / (8.0 * lift_slope)
               + lam_v * (tip * theta0 / 6.0 - tip * theta_tw / 8.0 - lam_v / 4.0))
            * p[P.TORQUE_SCALE, v]
        )
        # Eq. (5): rolling moment about the in-plane airspeed direction, sign set by the spin.
        rm = -SPIN[i] * k_t * radius * (tip * tmp[T.RM_PITCH, v] - lam_v / 8.0)
        # Below OMEGA_AERO_MIN the blade loads are zero: only the induced flow decays. Written as
        # selects (each sum keeps its value) so that the lanes stay branch-free: as ternaries,
        # LLVM sank the loads into a branch and this loop, the derivative's largest, stayed
        # scalar (1.8× slower plant).
        idle = omega < OMEGA_AERO_MIN
        # Pitt–Peters apparent mass: the induced velocity relaxes to the momentum value.
        ds[S.INFLOW + i, v] = select(idle, -momentum, thrust - momentum) / apparent_mass
        fbx, fby, fbz = tmp[T.FBX, v], tmp[T.FBY, v], tmp[T.FBZ, v]
        tx, ty, tz = tmp[T.TX, v], tmp[T.TY, v], tmp[T.TZ, v]
        # Σ rᵢ × Fᵢ with Fᵢ = (hx, hy, T) (erratum 8) plus the rolling moments.
        sum_fx, sum_fy, sum_fz = fbx + hx, fby + hy, fbz + thrust
        sum_tx = tx + (ry * thrust - h * hy + rm * vx)
        sum_ty = ty + (h * hx - rx * thrust + rm * vy)
        sum_tz = tz + (rx * hy - ry * hx - SPIN[i] * q)
        tmp[T.FBX, v] = select(idle, fbx, sum_fx)
        tmp[T.FBY, v] = select(idle, fby, sum_fy)
        tmp[T.FBZ, v] = select(idle, fbz, sum_fz)
        tmp[T.TX, v] = select(idle, tx, sum_tx)
        tmp[T.TY, v] = select(idle, ty, sum_ty)
        tmp[T.TZ, v] = select(idle, tz, sum_tz)


@inline
def _body_accelerations(s, p, force, mass_scale, inertia_scale, ds, tmp, n):
    """Rigid-body accelerations of every lane from the summed rotor loads and body drag."""
    for v in range(n):
        m = p[P.MASS, v] * mass_scale[v]
        ixx = p[P.IXX, v] * inertia_scale[v]
        iyy = p[P.IYY, v] * inertia_scale[v]
        izz = p[P.IZZ, v] * inertia_scale[v]
        jtp = p[P.JTP, v]
        dphi, dtheta, dpsi = s[S.DPHI, v], s[S.DTHETA, v], s[S.DPSI, v]
        omega_r = tmp[T.OMEGA_R, v]
        tz = tmp[T.TZ, v] - jtp * tmp[T.OMEGA_R_DOT, v]
        ds[S.DPHI, v] = (dtheta * dpsi * (iyy - izz) - jtp * dtheta * omega_r + tmp[T.TX, v]) / ixx
        ds[S.DTHETA, v] = (dphi * dpsi * (izz - ixx) + jtp * dphi * omega_r + tmp[T.TY, v]) / iyy
        ds[S.DPSI, v] = (dtheta * dphi * (ixx - iyy) + tz) / izz
        drag = p[P.BODY_DRAG, v]
        vwx, vwy, vwz = tmp[T.VWX, v], tmp[T.VWY, v], tmp[T.VWZ, v]
        fbx, fby, fbz = tmp[T.FBX, v], tmp[T.FBY, v], tmp[T.FBZ, v]
        fwx = (tmp[T.R00, v] * fbx + tmp[T.R01, v] * fby + tmp[T.R02, v] * fbz + force[0, v]
               - drag * vwx * abs(vwx))
        fwy = (tmp[T.R10, v] * fbx + tmp[T.R11, v] * fby + tmp[T.R12, v] * fbz + force[1, v]
               - drag * vwy * abs(vwy))
        fwz = (tmp[T.R20, v] * fbx + tmp[T.R21, v] * fby + tmp[T.R22, v] * fbz + force[2, v]
               - drag * vwz * abs(vwz))
        ds[S.DZ, v] = fwz / m - p[P.G, v]
        ds[S.DX, v] = fwx / m
        ds[S.DY, v] = fwy / m


@inline
def _design_lane(s, p, force, mass_scale, inertia_scale, ds, tmp, v):
    """Lane ``v`` under the design model, eq. (7) with the corrected b's (erratum 2)."""
    m = p[P.MASS, v] * mass_scale
    ixx = p[P.IXX, v] * inertia_scale
    iyy = p[P.IYY, v] * inertia_scale
    izz = p[P.IZZ, v] * inertia_scale
    jtp = p[P.JTP, v]
    g = p[P.G, v]
    dphi, dtheta, dpsi = s[S.DPHI, v], s[S.DTHETA, v], s[S.DPSI, v]
    omega_r = tmp[T.OMEGA_R, v]
    b = p[P.B, v] * p[P.THRUST_SCALE, v]
    d = p[P.D, v] * p[P.TORQUE_SCALE, v]
    u1, u2, u3, u4 = rotor_map(s[S.OMEGA, v] ** 2, s[S.OMEGA + 1, v] ** 2, s[S.OMEGA + 2, v] ** 2,
                               s[S.OMEGA + 3, v] ** 2, b,
                               p[P.ARM, v], d)
    ds[S.DPHI, v] = dtheta * dpsi * (iyy - izz) / ixx - dtheta * jtp / ixx * omega_r + u2 / ixx
    ds[S.DTHETA, v] = dphi * dpsi * (izz - ixx) / iyy + dphi * jtp / iyy * omega_r + u3 / iyy
    ds[S.DPSI, v] = dtheta * dphi * (ixx - iyy) / izz + u4 / izz
    ds[S.DZ, v] = -g + (tmp[T.R22, v] * u1 + force[2, v]) / m
    ds[S.DX, v] = (tmp[T.R02, v] * u1 + force[0, v]) / m
    ds[S.DY, v] = (tmp[T.R12, v] * u1 + force[1, v]) / m
    for i in range(4):
        ds[S.INFLOW + i, v] = 0.0


@inline
def rk4_block(s, cmd, p, loads, dt, scratch, n, crashed):
    """Advance the ``n`` vehicles of a block by one RK4 step of ``dt`` seconds in place.

    Arrays as :func:`derivative_block`, with ``loads = (force, air, mass_scale,
    inertia_scale)``; ``scratch = (k, xs, tmp)`` from :func:`rk4_scratch`: ``k (4, 20, lanes)``
    for the four slopes, ``xs (20, lanes)`` and ``tmp``; ``crashed (lanes,)`` is set True for a
    vehicle that crashes (never reset here). The rotor command is held over the step. Ground
    contact is handled after the step: below z = 0 the vehicle rests on the floor; touching it
    faster than :data:`CRASH_SPEED` is a crash.
    """
    force, air, mass_scale, inertia_scale = loads
    k, xs, tmp = scratch
    for v in range(n):
        for i in range(4):
            if p[P.TAU + i, v] <= 0.0:
                # No motor lag on this rotor: its speed follows the command at once.
                s[S.OMEGA + i, v] = min(max(cmd[i, v], p[P.OMEGA_MIN, v]), p[P.OMEGA_MAX, v])
    _vehicle_constants(p, tmp, n)
    # The four stages share one call site: each inlined call is another copy to compile.
    x_stage = s
    for stage in range(4):
        slope = k[stage]
        _derivative_stages(x_stage, cmd, p, force, air, mass_scale, inertia_scale, slope, tmp, n)
        if stage < 3:
            h = dt if stage == 2 else 0.5 * dt
            for j in range(STATE_SIZE):
                for v in range(n):
                    xs[j, v] = s[j, v] + h * slope[j, v]
            x_stage = xs
    for j in range(STATE_SIZE):
        for v in range(n):
            s[j, v] += dt / 6.0 * (k[0, j, v] + 2.0 * k[1, j, v] + 2.0 * k[2, j, v] + k[3, j, v])
    for v in range(n):
        if s[S.Z, v] < 0.0:
            if s[S.DZ, v] < -CRASH_SPEED:
                crashed[v] = True
            # Resting on the floor: no penetration, no sliding, level attitude.
            s[S.Z, v] = 0.0
            s[S.DZ, v] = max(s[S.DZ, v], 0.0)
            s[S.DX, v] = 0.0
            s[S.DY, v] = 0.0
            s[S.PHI, v] = 0.0
            s[S.THETA, v] = 0.0
            s[S.DPHI, v] = 0.0
            s[S.DTHETA, v] = 0.0
            s[S.DPSI, v] = 0.0


@inline
def load_column(values, out, v):
    """Copy ``values (k,)`` into column ``v`` of ``out (k, lanes)``."""
    for j in range(values.shape[0]):
        out[j, v] = values[j]


@inline
def store_column(block, v, out):
    """Copy column ``v`` of ``block (k, lanes)`` into ``out (k,)``."""
    for j in range(out.shape[0]):
        out[j] = block[j, v]


@inline
def rk4_scratch(lanes):
    """Scratch ``k``, ``xs`` and ``tmp`` of :func:`rk4_block` for ``lanes`` lanes."""
    return (np.empty((4, STATE_SIZE, lanes)), np.empty((STATE_SIZE, lanes)),
            np.empty((T_SIZE, lanes)))


@inline
def derivative_row(
    x: np.ndarray,
    omega_cmd: np.ndarray,
    p: np.ndarray,
    force_ext: np.ndarray,
    air: np.ndarray,
    mass_scale: float,
    inertia_scale: float,
    dx: np.ndarray,
) -> None:
    """Time derivative of one vehicle's state: :func:`derivative_block` with one lane.

    Args:
        x: state ``(20,)``.
        omega_cmd: commanded rotor speeds ``(4,)`` [rad/s] (clipped to the limits here).
        p: packed plant vector ``(PLANT_SIZE,)`` (see :func:`quad_env.physics.params.pack_plant`).
        force_ext: external world-frame force ``(3,)`` [N] (the paper's force wind).
        air: world-frame air velocity ``(3,)`` [m/s].
        mass_scale: multiplier on the mass (payload change) [-].
        inertia_scale: multiplier on Ixx, Iyy, Izz [-].
        dx: output ``(20,)``.
    """
    s = np.empty((STATE_SIZE, 1))
    cmd = np.empty((4, 1))
    pb = np.empty((p.shape[0], 1))
    f = np.empty((3, 1))
    w = np.empty((3, 1))
    load_column(x, s, 0)
    load_column(omega_cmd, cmd, 0)
    load_column(p, pb, 0)
    load_column(force_ext, f, 0)
    load_column(air, w, 0)
    ds = np.empty((STATE_SIZE, 1))
    derivative_block(s, cmd, pb, f, w, np.full(1, mass_scale), np.full(1, inertia_scale), ds,
                     np.empty((T_SIZE, 1)), 1)
    store_column(ds, 0, dx)


def _rk4_batch(state, omega_cmd, plant, force_ext, air, dt, n_steps, crashed):
    n = state.shape[0]
    for b in nb.prange((n + LANES - 1) // LANES):
        lo = b * LANES
        lanes = min(LANES, n - lo)
        s = np.empty((STATE_SIZE, LANES))
        cmd = np.empty((4, LANES))
        p = np.empty((plant.shape[1], LANES))
        f = np.empty((3, LANES))
        w = np.empty((3, LANES))
        k, xs, tmp = rk4_scratch(LANES)
        ones = np.ones(LANES)
        hit = np.zeros(LANES, dtype=np.bool_)
        for v in range(lanes):
            r = lo + v
            load_column(state[r], s, v)
            load_column(omega_cmd[r], cmd, v)
            load_column(plant[r], p, v)
            load_column(force_ext[r], f, v)
            load_column(air[r], w, v)
        for _ in range(n_steps):
            rk4_block(s, cmd, p, (f, w, ones, ones), dt, (k, xs, tmp), lanes, hit)
        for v in range(lanes):
            store_column(s, v, state[lo + v])
            crashed[lo + v] = hit[v]


_rk4_batch_serial, _rk4_batch_parallel = serial_and_parallel(_rk4_batch)


@kernel
def _derivative_batch(state, omega_cmd, plant, force_ext, air, out):
    for r in range(state.shape[0]):
        derivative_row(state[r], omega_cmd[r], plant[r], force_ext[r], air[r], 1.0, 1.0, out[r])


@kernel
def _rotation_batch(angles, out):
    for r in range(angles.shape[0]):
        rotation_row(angles[r, 0], angles[r, 1], angles[r, 2], out[r])


PARALLEL_MIN_BATCH = 32
"""Batches at least this large run on all cores; smaller ones on one (no thread overhead)."""


def as_batch(name: str, value: np.ndarray | None, n: int, width: int, default: float = 0.0):
    """``value`` as a C-contiguous float64 ``(n, width)`` array (a single row broadcasts).

    Raises:
        ValueError: naming ``name`` for a wrong shape or NaN/inf entries.
    """
    if value is None:
        return np.full((n, width), default)
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (width,):
        arr = np.broadcast_to(arr, (n, width))
    if arr.shape != (n, width):
        raise ValueError(f"{name} must be shaped ({width},) or ({n}, {width}); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    # A writable C-contiguous copy: one compiled signature for every caller.
    return np.array(arr, dtype=np.float64, order="C")


def _state_batch(state: np.ndarray) -> np.ndarray:
    arr = np.asarray(state, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != STATE_SIZE:
        raise ValueError(f"state must be shaped (n, {STATE_SIZE}); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("state contains NaN or infinite values")
    return np.array(arr, dtype=np.float64, order="C")


def derivative(
    state: np.ndarray,
    omega_cmd: np.ndarray,
    plant: np.ndarray,
    force_ext: np.ndarray | None = None,
    air: np.ndarray | None = None,
) -> np.ndarray:
    """Batched state derivative ``(n, 20)``.

    ``plant`` is a packed vector ``(PLANT_SIZE,)`` or one per row ``(n, PLANT_SIZE)``;
    ``omega_cmd`` rotor commands [rad/s]; ``force_ext`` a world-frame force [N]; ``air`` the
    world-frame air velocity [m/s] (default still air).
    """
    x = _state_batch(state)
    n = x.shape[0]
    cmd = as_batch("omega_cmd", omega_cmd, n, 4)
    p = as_batch("plant", plant, n, PLANT_SIZE)
    f = as_batch("force_ext", force_ext, n, 3)
    w = as_batch("air", air, n, 3)
    out = np.empty_like(x)
    _derivative_batch(x, cmd, p, f, w, out)
    return out


def rk4(
    state: np.ndarray,
    omega_cmd: np.ndarray,
    plant: np.ndarray,
    dt: float,
    n_steps: int = 1,
    force_ext: np.ndarray | None = None,
    air: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate ``n_steps`` RK4 steps of ``dt`` [s] with the rotor command held constant.

    ``force_ext`` [N] and ``air`` (world-frame air velocity [m/s]) are held over the steps.

    Returns the new state ``(n, 20)`` and a crash flag ``(n,)``.
    """
    try:
        step = math.nan if isinstance(dt, bool | str | bytes) else float(dt)
    except (TypeError, ValueError):
        step = math.nan
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"dt = {dt!r} is invalid; valid: a finite step > 0 s")
    dt = step
    if int(n_steps) != n_steps or int(n_steps) < 1:
        raise ValueError(f"n_steps = {n_steps!r} is invalid; valid: an integer >= 1")
    x = _state_batch(state)
    n = x.shape[0]
    cmd = as_batch("omega_cmd", omega_cmd, n, 4)
    p = as_batch("plant", plant, n, PLANT_SIZE)
    f = as_batch("force_ext", force_ext, n, 3)
    w = as_batch("air", air, n, 3)
    crashed = np.zeros(n, dtype=np.bool_)
    kernel = _rk4_batch_parallel if n >= PARALLEL_MIN_BATCH else _rk4_batch_serial
    kernel(x, cmd, p, f, w, float(dt), int(n_steps), crashed)
    return x, crashed


def rotation_matrix(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrices ``(..., 3, 3)`` for ZYX Euler angles [rad]."""
    angles = np.stack(np.broadcast_arrays(phi, theta, psi), axis=-1).astype(np.float64)
    flat = np.ascontiguousarray(angles.reshape(-1, 3))
    out = np.empty((flat.shape[0], 3, 3))
    _rotation_batch(flat, out)
    return out.reshape(angles.shape[:-1] + (3, 3))


def static_inflow(omega: np.ndarray, plant: np.ndarray,
                  height: float | np.ndarray = 10.0) -> np.ndarray:
    """Induced velocities [m/s] of rotors at ``omega (..., 4)`` at rest in still air.

    ``height`` [m] broadcasts against ``omega`` (one per vehicle: ``(n, 1)``). At zero airspeed
    eq. (2) and momentum theory give the quadratic 2ρA v² + k(ΩR)(1 − k_ge)v/4 − k(ΩR)²c₀ = 0
    with k = σaρA, c₀ = θ0/6 − θtw/8 — the steady state of this model's inflow ODE, used for
    initial states.
    """
    p = np.asarray(plant, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64)
    radius = p[P.RADIUS]
    rho_a = p[P.RHO] * math.pi * radius**2
    k_t = p[P.SIGMA_A] * rho_a
    if np.ndim(height) == 0:
        k_ge = ground_effect(float(height), p)
    elif p[P.GROUND] == 0.0:
        k_ge = np.zeros(np.shape(height))
    else:  # ground_effect_of's arithmetic, element by element
        z_rotor = np.maximum(np.asarray(height, dtype=np.float64) + p[P.HEIGHT], 0.5 * radius)
        k_ge = np.maximum((radius / (4.0 * z_rotor)) ** 2 - GROUND_FADE, 0.0)
    tip = omega * radius
    lin = k_t * (1.0 - k_ge) / 4.0 * tip
    const = k_t * (p[P.THETA0] / 6.0 - p[P.THETA_TW] / 8.0) * tip**2
    v = (-lin + np.sqrt(lin**2 + 8.0 * rho_a * const)) / (4.0 * rho_a)
    return np.where(omega >= OMEGA_AERO_MIN, v, 0.0)


def hover_state(n: int, params_vector: np.ndarray, z: float = 0.0) -> np.ndarray:
    """States ``(n, 20)`` at rest at height ``z`` [m], rotors at the hover speed bΩ² = mg/4."""
    p = np.asarray(params_vector, dtype=np.float64)
    omega_h = math.sqrt(p[P.MASS] * p[P.G] / (4.0 * p[P.B]))
    x = np.zeros((n, STATE_SIZE))
    x[:, S.Z] = z
    x[:, OMEGA] = omega_h
    if p[P.MODEL] != DESIGN_MODEL:
        x[:, INFLOW] = static_inflow(np.full(4, omega_h), p, z)
    return x
