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
bottom add batching and validation. There is no other copy of these equations.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env.jit import kernel, row, serial_and_parallel
from quad_env.mixer import rotor_map
from quad_env.params import (
    P_ARM,
    P_B,
    P_BODY_DRAG,
    P_CD,
    P_D,
    P_G,
    P_GROUND,
    P_HEIGHT,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_JTP,
    P_LIFT_SLOPE,
    P_MASS,
    P_MODEL,
    P_OMEGA_MAX,
    P_OMEGA_MIN,
    P_RADIUS,
    P_RHO,
    P_SIGMA_A,
    P_TAU1,
    P_THETA0,
    P_THETA_TW,
    P_THRUST_SCALE,
    P_TORQUE_SCALE,
    PLANT_SIZE,
    PlantModel,
)

STATE_SIZE = 20
"""Length of the plant state vector."""
PHI, DPHI, THETA, DTHETA, PSI, DPSI, Z, DZ, X, DX, Y, DY = range(12)
OMEGA = slice(12, 16)
INFLOW = slice(16, 20)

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

@row
def rotation_row(phi: float, theta: float, psi: float, out: np.ndarray) -> None:
    """Body-to-world rotation R = Rz(ψ)·Ry(θ)·Rx(φ) (eq. 1 corrected) into ``out (3, 3)``."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    out[0, 0] = ct * cp
    out[0, 1] = sf * st * cp - cf * sp
    out[0, 2] = cf * st * cp + sf * sp
    out[1, 0] = ct * sp
    out[1, 1] = cf * cp + sf * st * sp
    out[1, 2] = cf * st * sp - sf * cp
    out[2, 0] = -st
    out[2, 1] = sf * ct
    out[2, 2] = cf * ct


@row
def ground_effect(z: float, p: np.ndarray) -> float:
    """Share k_ge of the induced velocity removed near the floor (eq. 6 corrected).

    δv = v(R/4z_r)² with the rotor height z_r = max(z + h, R/2) (finite as z → 0), minus its
    value at two radii so that it vanishes exactly above z_r = 2R.
    """
    if p[P_GROUND] == 0.0:
        return 0.0
    radius = p[P_RADIUS]
    z_rotor = max(z + p[P_HEIGHT], 0.5 * radius)
    return max((radius / (4.0 * z_rotor)) ** 2 - GROUND_FADE, 0.0)


@row
def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [−π, π) [rad]."""
    shifted = angle + math.pi
    if 0.0 <= shifted < 2.0 * math.pi:
        # Already in range: the modulo would return ``shifted`` itself (same bits, no fmod).
        return shifted - math.pi
    return shifted % (2.0 * math.pi) - math.pi


@row
def _rotor_omega_dot(x: np.ndarray, omega_cmd: np.ndarray, p: np.ndarray, dx: np.ndarray) -> float:
    """Motor lag Ω̇ᵢ = (clip(Ω_cmd,ᵢ) − Ωᵢ)/τᵢ into ``dx[12:16]``; returns Ω̇_r = Σ sᵢΩ̇ᵢ."""
    omega_r_dot = 0.0
    for i in range(4):
        tau = p[P_TAU1 + i]
        if tau > 0.0:
            cmd = min(max(omega_cmd[i], p[P_OMEGA_MIN]), p[P_OMEGA_MAX])
            dx[12 + i] = (cmd - x[12 + i]) / tau
        else:
            dx[12 + i] = 0.0
        omega_r_dot += SPIN[i] * dx[12 + i]
    return omega_r_dot


@row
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
    """Time derivative of one vehicle's state.

    Args:
        x: state ``(20,)``.
        omega_cmd: commanded rotor speeds ``(4,)`` [rad/s] (clipped to the limits here).
        p: packed plant vector ``(PLANT_SIZE,)`` (see :func:`quad_env.params.pack_plant`).
        force_ext: external world-frame force ``(3,)`` [N] (the paper's force wind).
        air: world-frame air velocity ``(3,)`` [m/s] (airspeed wind; the design model, which
            has no aerodynamics, ignores it).
        mass_scale: multiplier on the mass (payload change) [-].
        inertia_scale: multiplier on Ixx, Iyy, Izz [-].
        dx: output ``(20,)``.
    """
    m = p[P_MASS] * mass_scale
    ixx = p[P_IXX] * inertia_scale
    iyy = p[P_IYY] * inertia_scale
    izz = p[P_IZZ] * inertia_scale
    jtp = p[P_JTP]
    arm = p[P_ARM]
    g = p[P_G]
    phi, dphi, theta, dtheta, psi, dpsi = x[0], x[1], x[2], x[3], x[4], x[5]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    # Third column of R (eq. 1): the thrust direction in the world frame.
    r02 = cf * st * cp + sf * sp
    r12 = cf * st * sp - sf * cp
    r22 = cf * ct
    omega_r = 0.0
    for i in range(4):
        omega_r += SPIN[i] * x[12 + i]
    omega_r_dot = _rotor_omega_dot(x, omega_cmd, p, dx)
    dx[0] = dphi
    dx[2] = dtheta
    dx[4] = dpsi
    dx[6] = x[7]
    dx[8] = x[9]
    dx[10] = x[11]

    if p[P_MODEL] == DESIGN_MODEL:
        # Design model, eq. (7) with the corrected b's (erratum 2).
        b = p[P_B] * p[P_THRUST_SCALE]
        d = p[P_D] * p[P_TORQUE_SCALE]
        u1, u2, u3, u4 = rotor_map(x[12] ** 2, x[13] ** 2, x[14] ** 2, x[15] ** 2, b, arm, d)
        dx[1] = dtheta * dpsi * (iyy - izz) / ixx - dtheta * jtp / ixx * omega_r + u2 / ixx
        dx[3] = dphi * dpsi * (izz - ixx) / iyy + dphi * jtp / iyy * omega_r + u3 / iyy
        dx[5] = dtheta * dphi * (ixx - iyy) / izz + u4 / izz
        dx[7] = -g + (r22 * u1 + force_ext[2]) / m
        dx[9] = (r02 * u1 + force_ext[0]) / m
        dx[11] = (r12 * u1 + force_ext[1]) / m
        for i in range(4):
            dx[16 + i] = 0.0
        return

    # Full plant. Air-relative velocity in the body frame v_b = Rᵀ (v − w).
    r00 = ct * cp
    r01 = sf * st * cp - cf * sp
    r10 = ct * sp
    r11 = cf * cp + sf * st * sp
    r20 = -st
    r21 = sf * ct
    vwx, vwy, vwz = x[9] - air[0], x[11] - air[1], x[7] - air[2]
    vbx = r00 * vwx + r10 * vwy + r20 * vwz
    vby = r01 * vwx + r11 * vwy + r21 * vwz
    vbz = r02 * vwx + r12 * vwy + r22 * vwz

    radius = p[P_RADIUS]
    rho = p[P_RHO]
    sigma_a = p[P_SIGMA_A]
    lift_slope = p[P_LIFT_SLOPE]
    theta0 = p[P_THETA0]
    theta_tw = p[P_THETA_TW]
    cd = p[P_CD]
    h = p[P_HEIGHT]
    area = math.pi * radius * radius
    rho_a = rho * area
    k_t = sigma_a * rho_a
    # Vortex-ring clamp: the hover induced velocity of the nominal vehicle.
    v_hover = math.sqrt(p[P_MASS] * g / (8.0 * rho_a))
    descent_limit = -DESCENT_CLAMP * v_hover
    k_ge = ground_effect(x[6], p)

    fbx = 0.0
    fby = 0.0
    fbz = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    apparent_mass = APPARENT_MASS * rho * radius**3
    for i in range(4):
        omega = x[12 + i]
        vi = max(x[16 + i], 0.0)
        rx = ROTOR_X[i] * arm
        ry = ROTOR_Y[i] * arm
        # Rotor hub velocity v_b + ω × rᵢ with rᵢ = (rx, ry, h).
        vx = vbx + dtheta * h - dpsi * ry
        vy = vby + dpsi * rx - dphi * h
        vc = max(vbz + dphi * ry - dtheta * rx, descent_limit)
        vxy2 = vx * vx + vy * vy
        lam = vc + vi
        # Momentum theory: 2ρA·vᵢ·|v_rotor + vᵢ| is the thrust the induced flow carries.
        momentum = 2.0 * rho_a * vi * math.sqrt(vxy2 + lam * lam)
        if omega < OMEGA_AERO_MIN:
            dx[16 + i] = -momentum / apparent_mass
            continue
        tip = omega * radius
        # Inflow with the ground-effect correction (eq. 6 corrected: δv = vᵢ(R/4z)²).
        lam_v = vc + vi * (1.0 - k_ge)
        # Eq. (2) multiplied out by (ΩR)²: λ(ΩR)² = (ΩR)·lam_v, μ²(ΩR)² = vxy².
        thrust = k_t * ((tip * tip / 6.0 + vxy2 / 4.0) * theta0
                        - (tip * tip + vxy2) * theta_tw / 8.0 - tip * lam_v / 4.0)
        # A thrust coefficient error scales the blade loads; the inflow follows the true thrust.
        thrust = max(thrust, 0.0) * p[P_THRUST_SCALE]
        # Pitt–Peters apparent mass: the induced velocity relaxes to the momentum value.
        dx[16 + i] = (thrust - momentum) / apparent_mass
        # Eq. (3): hub force, opposite to the in-plane airspeed of the hub.
        hub = k_t * (tip * cd / (4.0 * lift_slope) + lam_v * (theta0 - 0.5 * theta_tw) / 4.0)
        hx = -hub * vx
        hy = -hub * vy
        # Eq. (4): drag torque on the rotor; the body feels −sᵢQᵢ.
        q = (
            k_t
            * radius
            * ((tip * tip + vxy2) * cd / (8.0 * lift_slope)
               + lam_v * (tip * theta0 / 6.0 - tip * theta_tw / 8.0 - lam_v / 4.0))
            * p[P_TORQUE_SCALE]
        )
        # Eq. (5): rolling moment about the in-plane airspeed direction, sign set by the spin.
        rm = -SPIN[i] * k_t * radius * (tip * (theta0 / 6.0 - theta_tw / 8.0) - lam_v / 8.0)
        fbx += hx
        fby += hy
        fbz += thrust
        # Σ rᵢ × Fᵢ with Fᵢ = (hx, hy, T) (erratum 8) plus the rolling moments.
        tx += ry * thrust - h * hy + rm * vx
        ty += h * hx - rx * thrust + rm * vy
        tz += rx * hy - ry * hx - SPIN[i] * q

    tz -= jtp * omega_r_dot
    dx[1] = (dtheta * dpsi * (iyy - izz) - jtp * dtheta * omega_r + tx) / ixx
    dx[3] = (dphi * dpsi * (izz - ixx) + jtp * dphi * omega_r + ty) / iyy
    dx[5] = (dtheta * dphi * (ixx - iyy) + tz) / izz
    drag = p[P_BODY_DRAG]
    fwx = r00 * fbx + r01 * fby + r02 * fbz + force_ext[0] - drag * vwx * abs(vwx)
    fwy = r10 * fbx + r11 * fby + r12 * fbz + force_ext[1] - drag * vwy * abs(vwy)
    fwz = r20 * fbx + r21 * fby + r22 * fbz + force_ext[2] - drag * vwz * abs(vwz)
    dx[7] = fwz / m - g
    dx[9] = fwx / m
    dx[11] = fwy / m


@row
def rk4_row(
    x: np.ndarray,
    omega_cmd: np.ndarray,
    p: np.ndarray,
    force_ext: np.ndarray,
    air: np.ndarray,
    mass_scale: float,
    inertia_scale: float,
    dt: float,
    work: np.ndarray,
) -> bool:
    """Advance one vehicle by one RK4 step of ``dt`` seconds in place; returns True on a crash.

    ``work`` is scratch space ``(5, 20)``. The rotor command is held over the step. Ground
    contact is handled after the step: below z = 0 the vehicle rests on the floor; touching it
    faster than :data:`CRASH_SPEED` is a crash.
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xs = work[4]
    for i in range(4):
        if p[P_TAU1 + i] <= 0.0:
            # No motor lag on this rotor: its speed follows the command at once.
            x[12 + i] = min(max(omega_cmd[i], p[P_OMEGA_MIN]), p[P_OMEGA_MAX])
    derivative_row(x, omega_cmd, p, force_ext, air, mass_scale, inertia_scale, k1)
    for j in range(STATE_SIZE):
        xs[j] = x[j] + 0.5 * dt * k1[j]
    derivative_row(xs, omega_cmd, p, force_ext, air, mass_scale, inertia_scale, k2)
    for j in range(STATE_SIZE):
        xs[j] = x[j] + 0.5 * dt * k2[j]
    derivative_row(xs, omega_cmd, p, force_ext, air, mass_scale, inertia_scale, k3)
    for j in range(STATE_SIZE):
        xs[j] = x[j] + dt * k3[j]
    derivative_row(xs, omega_cmd, p, force_ext, air, mass_scale, inertia_scale, k4)
    for j in range(STATE_SIZE):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    crashed = False
    if x[Z] < 0.0:
        if x[DZ] < -CRASH_SPEED:
            crashed = True
        # Resting on the floor: no penetration, no sliding, level attitude.
        x[Z] = 0.0
        x[DZ] = max(x[DZ], 0.0)
        x[DX] = 0.0
        x[DY] = 0.0
        x[PHI] = 0.0
        x[THETA] = 0.0
        x[DPHI] = 0.0
        x[DTHETA] = 0.0
        x[DPSI] = 0.0
    return crashed


def _rk4_batch(state, omega_cmd, plant, force_ext, air, dt, n_steps, crashed):
    for r in nb.prange(state.shape[0]):
        work = np.empty((5, STATE_SIZE))
        for _ in range(n_steps):
            if rk4_row(state[r], omega_cmd[r], plant[r], force_ext[r], air[r], 1.0, 1.0, dt,
                       work):
                crashed[r] = True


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


def static_inflow(omega: np.ndarray, plant: np.ndarray, height: float = 10.0) -> np.ndarray:
    """Induced velocities [m/s] of rotors at ``omega (4,)`` at rest in still air.

    At zero airspeed eq. (2) and momentum theory give the quadratic
    2ρA v² + k(ΩR)(1 − k_ge)v/4 − k(ΩR)²c₀ = 0 with k = σaρA, c₀ = θ0/6 − θtw/8 — the
    steady state of this model's inflow ODE, used for initial states.
    """
    p = np.asarray(plant, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64)
    radius = p[P_RADIUS]
    rho_a = p[P_RHO] * math.pi * radius**2
    k_t = p[P_SIGMA_A] * rho_a
    k_ge = ground_effect(float(height), p)
    tip = omega * radius
    lin = k_t * (1.0 - k_ge) / 4.0 * tip
    const = k_t * (p[P_THETA0] / 6.0 - p[P_THETA_TW] / 8.0) * tip**2
    v = (-lin + np.sqrt(lin**2 + 8.0 * rho_a * const)) / (4.0 * rho_a)
    return np.where(omega >= OMEGA_AERO_MIN, v, 0.0)


def hover_state(n: int, params_vector: np.ndarray, z: float = 0.0) -> np.ndarray:
    """States ``(n, 20)`` at rest at height ``z`` [m], rotors at the hover speed bΩ² = mg/4."""
    p = np.asarray(params_vector, dtype=np.float64)
    omega_h = math.sqrt(p[P_MASS] * p[P_G] / (4.0 * p[P_B]))
    x = np.zeros((n, STATE_SIZE))
    x[:, Z] = z
    x[:, OMEGA] = omega_h
    if p[P_MODEL] != DESIGN_MODEL:
        x[:, INFLOW] = static_inflow(np.full(4, omega_h), p, z)
    return x
