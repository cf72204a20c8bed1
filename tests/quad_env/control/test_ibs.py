"""The IBS base controller (paper §3 as corrected in docs/model.md).

Checks against independent references: the error polynomial
s³ + (c + c′)s² + (cc′ + 1 + λ)s + λc′ of docs/model.md (numpy's roots) against numeric
Jacobians of the closed loop (design-model derivative + IBS law + integrators), the Lyapunov
function of eq. (14) along a simulated step, the error-dynamics identity ė2 = −e1 − c′e2 at
random states (gyroscopic terms included), scipy's rotations for the force inversion, and
gain validation.
"""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quad_env.control import references
from quad_env.control.ibs import (
    GAINS_SIZE,
    N_INTEGRATORS,
    PAPER_GAINS,
    IBSGains,
    ibs_row,
)
from quad_env.control.ibs import G as GI
from quad_env.control.simulator import ClosedLoop, EpisodeSpec, Rates
from quad_env.physics import dynamics
from quad_env.physics.disturbance import no_disturbance
from quad_env.physics.params import DESIGN_PARAMS, pack_nominal, pack_plant

# State layout (docs/model.md / quad_env.physics.dynamics docstring), written out rather than
# imported.
PHI, DPHI, THETA, DTHETA, PSI, DPSI, Z, DZ, X, DX, Y, DY = range(12)
OMEGA = slice(12, 16)

# Design model without motor lag and with a speed limit nothing reaches: the IBS law then acts
# on the plant it was designed for, in continuous time.
NO_LAG = dataclasses.replace(
    DESIGN_PARAMS,
    actuators=dataclasses.replace(DESIGN_PARAMS.actuators, motor_time_constant=0.0,
                                  omega_max=1.0e4),
)
PLANT = pack_plant(NO_LAG)
NOMINAL = pack_nominal(NO_LAG)
M = NO_LAG.vehicle.mass
G = NO_LAG.vehicle.gravity
IXX, IYY, IZZ = NO_LAG.vehicle.inertia_xx, NO_LAG.vehicle.inertia_yy, NO_LAG.vehicle.inertia_zz

# Unequal roll/pitch inertias so that every body-gyro coefficient a1, a3, a5 is non-zero.
GYRO = dataclasses.replace(
    NO_LAG, vehicle=dataclasses.replace(NO_LAG.vehicle, inertia_xx=7.0e-3, inertia_yy=9.5e-3)
)

HOVER_POINT = (0.3, -0.2, 5.0)


def _random_gains(seed: int) -> IBSGains:
    rng = np.random.default_rng(seed)
    cs = {f"c{i}": float(rng.uniform(0.5, 8.0)) for i in range(1, 13)}
    lams = {f"lam{i}": float(rng.uniform(0.05, 50.0)) for i in range(1, 7)}
    return IBSGains(**cs, **lams)


GAIN_SETS = {"paper": PAPER_GAINS, "random": _random_gains(1)}
LOOP_NAMES = ("roll", "pitch", "yaw", "altitude", "x", "y")


def _hover_state(params=NO_LAG, point=HOVER_POINT, yaw=0.0) -> np.ndarray:
    x = dynamics.hover_state(1, pack_plant(params), z=point[2])[0]
    x[X], x[Y], x[PSI] = point[0], point[1], yaw
    return x


class _Ibs:
    """ibs_row with its scratch buffers; never touches the caller's integrators."""

    def __init__(self, params=NO_LAG, gains=PAPER_GAINS):
        self.nominal = pack_nominal(params)
        self.plant = pack_plant(params)
        self.gains = gains.pack()
        self.ref_buf = np.empty((3, 4))
        self.u_cmd = np.empty(4)
        self.omega = np.empty(4)
        self.u_app = np.empty(4)

    def __call__(self, x, ref, integ, t=0.0, comp=None, dt=1.0):
        integ = np.array(integ, dtype=np.float64)
        comp = np.zeros(4) if comp is None else np.asarray(comp, dtype=np.float64)
        clipped = ibs_row(np.ascontiguousarray(x, dtype=np.float64), t, ref, self.nominal,
                          self.gains, integ, comp, dt,
                          (self.ref_buf, self.u_cmd, self.omega, self.u_app))
        return clipped, self.u_cmd.copy(), self.omega.copy(), integ

    def closed_derivative(self, x, ref, integ, t=0.0, iterations=30):
        """Continuous closed loop without lag: rotor speeds equal their commands (fixed point).

        The IBS reads the rotor speeds for Ω_r (gyro terms), so the no-lag loop is an
        algebraic loop Ω = Ω_cmd(x, Ω); it contracts fast because J_TP is small.
        """
        xs = np.array(x, dtype=np.float64)
        for _ in range(iterations):
            clipped, u, om, _ = self(xs, ref, integ, t)
            assert not clipped
            if np.array_equal(xs[OMEGA], om):
                break
            xs[OMEGA] = om
        d = dynamics.derivative(xs[None], om, self.plant)[0]
        return d, u, xs


def _match_error(expected: np.ndarray, got: np.ndarray) -> float:
    """Largest relative distance between two root sets under the best pairing."""
    return min(
        max(abs(expected[i] - got[p[i]]) / abs(expected[i]) for i in range(len(expected)))
        for p in itertools.permutations(range(len(expected)))
    )


def _expected_poles(gains: IBSGains, loop: int) -> np.ndarray:
    c, cp, lam = gains.loop(loop)
    return np.roots([1.0, c + cp, c * cp + 1.0 + lam, lam * cp])


def _attitude_loop_rhs(ibs: _Ibs, loop: int, z: np.ndarray) -> np.ndarray:
    """(q̇, q̈, Ẋ) of roll/pitch/yaw/altitude for the reduced state (q, q̇, X) around hover."""
    q, dq, integ_index = {0: (PHI, DPHI, 0), 1: (THETA, DTHETA, 1), 2: (PSI, DPSI, 2),
                          3: (Z, DZ, 3)}[loop]
    ref = references.hover(1, position=HOVER_POINT)[0]
    x = _hover_state()
    x[q] += z[0]
    x[dq] += z[1]
    integ = np.zeros(N_INTEGRATORS)
    integ[integ_index] = z[2]
    d, _, _ = ibs.closed_derivative(x, ref, integ)
    # Ẋ = e: the desired attitude is 0 at hover with zero position errors (exact: n = e_z).
    target = {0: 0.0, 1: 0.0, 2: 0.0, 3: HOVER_POINT[2]}[loop]
    return np.array([d[q], d[dq], target - x[q]])


def _position_loop_rhs(ibs: _Ibs, loop: int, z: np.ndarray, yaw: float) -> np.ndarray:
    """(q̇, q̈, Ẋ) of the x or y loop with the attitude taken as exact (fast inner loop).

    The attitude the IBS wants is read back from its torque command at zero attitude, zero
    rates and zero attitude integrators, where U2 = Ixx·(1 + λ1 + c1c2)·φ_d exactly (same for
    pitch). The vehicle is then put at that attitude (so the attitude loop asks for no torque)
    and the design model gives the translational acceleration the inversion produces.
    """
    q, dq, integ_index, axis = {4: (X, DX, 4, 0), 5: (Y, DY, 5, 1)}[loop]
    ref = references.hover(1, position=HOVER_POINT, yaw=yaw)[0]
    x = _hover_state(yaw=yaw)
    x[q] += z[0]
    x[dq] += z[1]
    integ = np.zeros(N_INTEGRATORS)
    integ[integ_index] = z[2]
    g = ibs.gains
    _, u, _, _ = ibs(x, ref, integ)
    x[PHI] = u[1] / (IXX * (1.0 + g[12] + g[0] * g[1]))
    x[THETA] = u[2] / (IYY * (1.0 + g[13] + g[2] * g[3]))
    d, u2, _ = ibs.closed_derivative(x, ref, integ)
    assert abs(u2[1]) < 1e-9 and abs(u2[2]) < 1e-9, "attitude not at the desired attitude"
    return np.array([d[q], d[dq], HOVER_POINT[axis] - x[q]])


def _jacobian(f, h=1e-6) -> np.ndarray:
    jac = np.empty((3, 3))
    for k in range(3):
        dz = np.zeros(3)
        dz[k] = h
        jac[:, k] = (f(dz) - f(-dz)) / (2.0 * h)
    return jac


# --- 1. closed-loop poles ---------------------------------------------------------------------


@pytest.mark.parametrize("gain_set", GAIN_SETS)
@pytest.mark.parametrize("loop", range(4), ids=LOOP_NAMES[:4])
def test_attitude_and_altitude_loop_poles_match_error_polynomial(loop, gain_set):
    gains = GAIN_SETS[gain_set]
    ibs = _Ibs(gains=gains)
    jac = _jacobian(lambda z: _attitude_loop_rhs(ibs, loop, z))
    expected = _expected_poles(gains, loop)
    got = np.linalg.eigvals(jac)
    err = _match_error(expected, got)
    assert err < 1e-4, f"{LOOP_NAMES[loop]}: poles {got} vs {expected} (rel. error {err:.2e})"


@pytest.mark.parametrize("yaw", [0.0, 0.7], ids=["psi0", "psi0.7"])
@pytest.mark.parametrize("gain_set", GAIN_SETS)
@pytest.mark.parametrize("loop", [4, 5], ids=LOOP_NAMES[4:])
def test_position_loop_poles_with_exact_attitude(loop, gain_set, yaw):
    """x/y poles appear when the attitude follows its command exactly (time-scale separation).

    At ψ ≠ 0 this also checks that the inversion is exact for any yaw (erratum 6): otherwise
    the x and y loops would couple and the poles would move.
    """
    gains = GAIN_SETS[gain_set]
    ibs = _Ibs(gains=gains)
    jac = _jacobian(lambda z: _position_loop_rhs(ibs, loop, z, yaw))
    expected = _expected_poles(gains, loop)
    got = np.linalg.eigvals(jac)
    err = _match_error(expected, got)
    assert err < 1e-4, f"{LOOP_NAMES[loop]}: poles {got} vs {expected} (rel. error {err:.2e})"


def test_full_coupled_loop_at_hover_is_stable_with_paper_gains():
    """The whole 18-state linearisation (12 states + 6 integrators) with the paper's gains.

    Every eigenvalue is in the open left half-plane, and the x/y design poles reappear within a
    few per cent (the inner loop is ≈15× faster than the outer one). This is a property of the
    paper's gains, not of every gain set: the cascade needs the time-scale separation.
    """
    ibs = _Ibs()
    ref = references.hover(1, position=HOVER_POINT)[0]
    x0 = _hover_state()

    def f(z):
        x = x0.copy()
        x[:12] += z[:12]
        integ = z[12:].copy()
        _, _, om, integ_next = ibs(x, ref, integ, dt=1.0)  # X_next − X = e·1 s
        xs = x.copy()
        xs[OMEGA] = om
        d = dynamics.derivative(xs[None], om, PLANT)[0]
        return np.concatenate([d[:12], integ_next - integ])

    jac = np.empty((18, 18))
    h = 1e-6
    for k in range(18):
        dz = np.zeros(18)
        dz[k] = h
        jac[:, k] = (f(dz) - f(-dz)) / (2 * h)
    eig = np.linalg.eigvals(jac)
    assert eig.real.max() < 0, f"unstable closed loop at hover: {np.sort_complex(eig)}"
    for loop in (4, 5):
        for pole in _expected_poles(PAPER_GAINS, loop):
            nearest = np.min(np.abs(eig - pole)) / abs(pole)
            assert nearest < 0.05, f"{LOOP_NAMES[loop]} pole {pole} missing from {eig}"


# --- 2. Lyapunov function (eq. 14) ---------------------------------------------------------------


def _roll_errors(x, integ, gains=PAPER_GAINS):
    c1, _, lam1 = gains.loop(0)
    e1 = 0.0 - x[PHI]
    e2 = c1 * e1 + lam1 * integ[0] - x[DPHI]
    return e1, e2


def test_lyapunov_function_does_not_increase_along_roll_step():
    """V = ½λ1X1² + ½e1² + ½e2² along a 0.1 rad roll step, design model, 0.1 ms steps.

    φ_d stays exactly 0: the translational states are put back on the reference before every
    IBS evaluation (in the design model the attitude does not depend on them, only φ_d does).
    The step is 0.1 rad because 0.2 rad asks U2 ≈ 1.65 N·m, which drives rotor 2 to Ω_min = 0
    (w2 < 0): with a clipped rotor eq. (14)'s argument does not apply.
    """
    c1, c2, lam1 = PAPER_GAINS.loop(0)
    ibs = _Ibs()
    ref = references.hover(1, position=HOVER_POINT)[0]
    x = _hover_state()
    hover = x.copy()
    x[PHI] = 0.1
    integ = np.zeros(N_INTEGRATORS)
    dt = 1e-4
    buf, u, om, ua = np.empty((3, 4)), np.empty(4), np.empty(4), np.empty(4)
    values = []
    for k in range(20000):
        e1, e2 = _roll_errors(x, integ)
        values.append(0.5 * lam1 * integ[0] ** 2 + 0.5 * e1 ** 2 + 0.5 * e2 ** 2)
        x[6:12] = hover[6:12]
        clipped = ibs_row(x, k * dt, ref, ibs.nominal, ibs.gains, integ, np.zeros(4), dt,
                          (buf, u, om, ua))
        assert not clipped, f"rotor clipped at step {k}"
        x[:] = dynamics.rk4(x[None], om, PLANT, dt)[0][0]
    v = np.array(values)
    rises = np.diff(v)
    assert rises.max() <= 1e-12 * v[0], f"V rose by {rises.max():.3e} (V0 = {v[0]:.3f})"
    assert v[-1] < 1e-2 * v[0], "roll step did not converge in 2 s"  # slowest pole −2 s⁻¹
    assert abs(x[THETA]) < 1e-4 and abs(x[PSI]) < 1e-6, "roll leaked into pitch or yaw"


def test_lyapunov_function_does_not_increase_along_yaw_step_in_closed_loop():
    """Same for yaw through ClosedLoop itself: with zero position errors the thrust stays vertical
    whatever ψ is, so a yaw step is exactly isolated (φ_d = θ_d = 0)."""
    c5, c6, lam3 = PAPER_GAINS.loop(2)
    loop = ClosedLoop(1, NO_LAG, PAPER_GAINS, Rates(physics_dt=1e-4, substeps=10))
    state0 = _hover_state()[None].copy()
    state0[0, PSI] = 0.5
    loop.reset(EpisodeSpec(references.hover(1, position=HOVER_POINT), PLANT[None],
                           no_disturbance(1), state0))
    values = []
    for _ in range(4000):
        s, integ = loop.state[0], loop.integ[0]
        e5 = 0.0 - s[PSI]
        e6 = c5 * e5 + lam3 * integ[2] - s[DPSI]
        values.append(0.5 * lam3 * integ[2] ** 2 + 0.5 * e5 ** 2 + 0.5 * e6 ** 2)
        loop.advance(np.zeros((1, 4)))
    v = np.array(values)
    assert np.diff(v).max() <= 1e-12 * v[0]
    assert v[-1] < 0.01 * v[0]
    assert np.abs(loop.state[0, [PHI, THETA, X, Y]] - [0, 0, *HOVER_POINT[:2]]).max() < 1e-12


def _random_state(rng, ref_row, t, scale=1.0):
    """A state near the reference (position/velocity perturbed by ``scale``), random attitude."""
    r = np.empty((3, 4))
    references.reference_row(ref_row, t, r)
    x = _hover_state(GYRO, point=tuple(r[0, :3]), yaw=r[0, 3])
    x[[X, Y, Z]] += scale * rng.uniform(-0.3, 0.3, 3)
    x[[DX, DY, DZ]] = r[1, :3] + scale * rng.uniform(-0.5, 0.5, 3)
    # Small enough that no rotor reaches Ω_min = 0 (U2 ≈ Ixx·1021·e1 with the paper's gains).
    x[[PHI, THETA]] = rng.uniform(-0.05, 0.05, 2)
    x[PSI] += rng.uniform(-0.4, 0.4)
    x[[DPHI, DTHETA, DPSI]] = rng.uniform(-0.5, 0.5, 3)
    return x, r


@pytest.mark.parametrize("seed", range(5))
def test_roll_and_pitch_error_dynamics_identity_at_random_states(seed):
    """ė2 = −e1 − c2e2 (and its pitch twin) at random attitudes and rates, gyro terms on.

    Then dV/dt = −c1e1² − c2e2² ≤ 0 (eq. 14). Position and velocity sit on a hover reference
    with zero x/y integrators, so φ_d = θ_d = 0 exactly.
    """
    rng = np.random.default_rng(seed)
    ibs = _Ibs(GYRO)
    ref = references.hover(1, position=HOVER_POINT)[0]
    x, _ = _random_state(rng, ref, 0.0, scale=0.0)
    integ = np.zeros(N_INTEGRATORS)
    integ[:4] = rng.uniform(-1e-3, 1e-3, 4)
    d, _, xs = ibs.closed_derivative(x, ref, integ)
    for loop, (q, dq) in ((0, (PHI, DPHI)), (1, (THETA, DTHETA))):
        c, cp, lam = PAPER_GAINS.loop(loop)
        e = -xs[q]
        ep = c * e + lam * integ[loop] - xs[dq]
        de = -d[q]
        dep = c * de + lam * e - d[dq]
        assert dep == pytest.approx(-e - cp * ep, rel=1e-9, abs=1e-9)
        vdot = lam * integ[loop] * e + e * de + ep * dep
        assert vdot == pytest.approx(-c * e ** 2 - cp * ep ** 2, rel=1e-9, abs=1e-9)
        assert vdot <= 1e-12


@pytest.mark.parametrize("seed", range(5))
def test_yaw_and_altitude_error_dynamics_identity_with_moving_reference(seed):
    """ė6 = −e5 − c6e6 and ė8 = −e7 − c8e8 along a smooth random reference (feed-forward
    ψ̇_d, ψ̈_d, ż_d, z̈_d in use), random attitude, rates and integrators."""
    rng = np.random.default_rng(100 + seed)
    ibs = _Ibs(GYRO)
    ref = references.smooth_random(rng, 1, yaw_amplitude=0.5)[0]
    t = float(rng.uniform(0.0, 20.0))
    x, r = _random_state(rng, ref, t, scale=0.1)
    integ = rng.uniform(-1e-3, 1e-3, N_INTEGRATORS)
    d, _, xs = ibs.closed_derivative(x, ref, integ, t=t)
    for loop, q, dq, axis in ((2, PSI, DPSI, 3), (3, Z, DZ, 2)):
        c, cp, lam = PAPER_GAINS.loop(loop)
        e = r[0, axis] - xs[q]
        ep = c * e + r[1, axis] + lam * integ[loop] - xs[dq]
        de = r[1, axis] - d[q]
        dep = c * de + r[2, axis] + lam * e - d[dq]
        assert dep == pytest.approx(-e - cp * ep, rel=1e-8, abs=1e-8), f"loop {loop}"


# --- force inversion and compensation slot (docs/model.md, erratum 6) ---------------------------


def _desired_attitude(ibs: _Ibs, x, ref, comp):
    """φ_d, θ_d read back from U2, U3 at zero attitude, rates and attitude integrators."""
    _, u, _, _ = ibs(x, ref, np.zeros(N_INTEGRATORS), comp=comp)
    g = ibs.gains
    return u[1] / (IXX * (1.0 + g[12] + g[0] * g[1])), u[2] / (IYY * (1.0 + g[13] + g[2] * g[3]))


@pytest.mark.parametrize("seed", range(6))
def test_inversion_points_thrust_along_desired_force_for_any_yaw(seed):
    rng = np.random.default_rng(seed)
    ibs = _Ibs()
    yaw = float(rng.uniform(-math.pi, math.pi))
    ref = references.hover(1, position=HOVER_POINT, yaw=yaw)[0]
    x = _hover_state(yaw=yaw)
    comp = np.array([*rng.uniform(-4.0, 4.0, 2), rng.uniform(-3.0, 3.0), 0.0])
    force = np.array([comp[0], comp[1], M * G + comp[2]])
    phi_d, theta_d = _desired_attitude(ibs, x, ref, comp)
    rot = Rotation.from_euler("ZYX", [yaw, theta_d, phi_d]).as_matrix()
    np.testing.assert_allclose(rot[:, 2], force / np.linalg.norm(force), atol=1e-12)
    # At that attitude the thrust is |F*| (eq. 20 with the tilt correction).
    x[PHI], x[THETA] = phi_d, theta_d
    _, u, _, _ = ibs(x, ref, np.zeros(N_INTEGRATORS), comp=comp)
    assert u[0] == pytest.approx(np.linalg.norm(force), rel=1e-12)
    assert abs(u[1]) < 1e-12 and abs(u[2]) < 1e-12


def test_compensation_directions_and_yaw_moment():
    ibs = _Ibs()
    ref = references.hover(1, position=HOVER_POINT)[0]
    x = _hover_state()
    zero = np.zeros(N_INTEGRATORS)
    _, u0, _, _ = ibs(x, ref, zero)
    _, u_fz, _, _ = ibs(x, ref, zero, comp=[0, 0, 1.5, 0])
    _, u_mz, _, _ = ibs(x, ref, zero, comp=[0, 0, 0, 0.02])
    assert u_fz[0] - u0[0] == pytest.approx(1.5, rel=1e-12)  # level: ΔFz adds to U1
    assert u_mz[3] - u0[3] == pytest.approx(0.02, rel=1e-12)  # ΔMψ adds to U4
    np.testing.assert_array_equal(u_mz[:3], u0[:3])
    # +ΔFx tilts the thrust toward +x (θ > 0 at ψ = 0), +ΔFy toward +y (φ < 0).
    phi_x, theta_x = _desired_attitude(ibs, x, ref, [1.0, 0, 0, 0])
    phi_y, theta_y = _desired_attitude(ibs, x, ref, [0, 1.0, 0, 0])
    assert theta_x > 0 and abs(phi_x) < 1e-15
    assert phi_y < 0 and abs(theta_y) < 1e-15


def test_tilt_limit_and_thrust_floor():
    ibs = _Ibs()
    ref = references.hover(1, position=HOVER_POINT)[0]
    x = _hover_state()
    phi_d, theta_d = _desired_attitude(ibs, x, ref, [30.0, 20.0, 0.0, 0.0])
    tilt = math.acos(math.cos(phi_d) * math.cos(theta_d))
    assert tilt == pytest.approx(PAPER_GAINS.max_tilt, rel=1e-9)
    _, u, _, _ = ibs(x, ref, np.zeros(N_INTEGRATORS), comp=[0.0, 0.0, -50.0, 0.0])
    assert u[0] == pytest.approx(PAPER_GAINS.min_thrust_fraction * M * G, rel=1e-12)


def test_yaw_error_is_wrapped():
    ibs = _Ibs()
    near_pi = references.hover(1, position=HOVER_POINT, yaw=-math.pi + 0.1)[0]
    x = _hover_state(yaw=math.pi - 0.1)
    _, u_wrap, _, _ = ibs(x, near_pi, np.zeros(N_INTEGRATORS))
    small = references.hover(1, position=HOVER_POINT, yaw=0.2)[0]
    _, u_small, _, _ = ibs(_hover_state(), small, np.zeros(N_INTEGRATORS))
    assert u_wrap[3] == pytest.approx(u_small[3], rel=1e-9)
    assert u_wrap[3] > 0


def test_integrators_advance_by_error_times_dt_unless_a_rotor_clips():
    ibs = _Ibs(DESIGN_PARAMS)  # Ω_max = 400 rad/s
    ref = references.hover(1, position=HOVER_POINT, yaw=0.1)[0]
    x = _hover_state(DESIGN_PARAMS)
    x[PHI], x[THETA], x[Z] = 0.05, -0.03, HOVER_POINT[2] - 0.2
    integ0 = np.array([0.01, -0.02, 0.03, 0.04, 0.05, -0.06])
    dt = 0.002
    # Zero x/y integrators and position errors: φ_d = θ_d = 0, so e1 = −φ and e3 = −θ.
    level = integ0 * [1, 1, 1, 1, 0, 0]
    clipped, _, _, integ = ibs(x, ref, level, dt=dt, comp=np.zeros(4))
    assert not clipped
    np.testing.assert_allclose(integ - level, np.array([-0.05, 0.03, 0.1, 0.2, 0, 0]) * dt,
                               rtol=1e-10, atol=1e-15)
    xp = _hover_state(DESIGN_PARAMS)
    xp[X] += 0.1
    xp[Y] -= 0.2
    ref0 = references.hover(1, position=HOVER_POINT)[0]
    _, _, _, integ = ibs(xp, ref0, integ0, dt=dt)
    np.testing.assert_allclose(integ[4:] - integ0[4:], np.array([-0.1, 0.2]) * dt, rtol=1e-10)
    # A 40 N thrust demand needs Ω > 400 rad/s: rotors clip and every integrator holds.
    clipped, _, om, integ = ibs(x, ref, integ0, dt=dt, comp=[0.0, 0.0, 30.0, 0.0])
    assert clipped and np.all(om <= 400.0)
    np.testing.assert_array_equal(integ, integ0)


# --- 10. IBSGains validation ----------------------------------------------------------------------


def test_paper_gains_and_loop_accessor():
    g = PAPER_GAINS
    assert (g.c1, g.c2, g.c3, g.c4, g.c5, g.c6) == (10, 2, 10, 2, 2, 2)
    assert (g.c7, g.c8, g.lam1, g.lam2, g.lam3, g.lam4) == (3.5, 1.5, 1000, 1000, 0.01, 0.1)
    assert (g.c9, g.c10, g.lam5) == (g.c11, g.c12, g.lam6) == (2, 0.5, 1)
    assert g.loop(0) == (10, 2, 1000) and g.loop(2) == (2, 2, 0.01) and g.loop(3) == (3.5, 1.5, 0.1)
    packed = g.pack()
    assert packed.dtype == np.float64 and packed.shape == (GAINS_SIZE,) == (22,)
    assert packed[GI.MAX_TILT] == g.max_tilt
    assert packed[GI.MIN_THRUST_FRACTION] == g.min_thrust_fraction
    assert packed[GI.TAN_TILT] == math.tan(g.max_tilt)
    assert packed[GI.COS_TILT] == math.cos(g.max_tilt)
    # The loop gains in the slots the IBS reads them from (c1..c12 then λ1..λ6, as before).
    assert packed[:18].tolist() == [getattr(g, n) for n in GAIN_FIELDS_IN_ORDER]
    assert [int(GI[n.upper()]) for n in GAIN_FIELDS_IN_ORDER] == list(range(18))


GAIN_FIELDS_IN_ORDER = [f"c{i}" for i in range(1, 13)] + [f"lam{i}" for i in range(1, 7)]


GAIN_FIELDS = [f"c{i}" for i in range(1, 13)] + [f"lam{i}" for i in range(1, 7)]


@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
@pytest.mark.parametrize("name", GAIN_FIELDS)
def test_ibs_gains_reject_non_positive_or_non_finite(name, value):
    with pytest.raises(ValueError, match=rf"IBSGains\.{name} "):
        IBSGains(**{name: value})


@pytest.mark.parametrize(
    ("name", "value"),
    [("max_tilt", 0.0), ("max_tilt", math.pi / 2), ("max_tilt", -0.1), ("max_tilt", math.nan),
     ("min_thrust_fraction", 0.0), ("min_thrust_fraction", 1.0),
     ("min_thrust_fraction", math.inf)],
)
def test_ibs_gains_reject_bad_limits(name, value):
    with pytest.raises(ValueError, match=rf"IBSGains\.{name} "):
        IBSGains(**{name: value})
