"""Batched closed-loop simulator: plant + IBS + the compensation slot (docs/model.md).

One compiled kernel advances every vehicle by one control period: at each physics step the
IBS computes U from the state, the reference and the held compensation, the mixer turns it
into rotor commands, and RK4 integrates the plant under the disturbances. It works on blocks
of up to ``dynamics.LANES`` running vehicles: the IBS per vehicle, the plant for the block at
once (vectorised across vehicles, with each vehicle's arithmetic unchanged). The single env,
the vector env, the evaluator and the paper reproduction all drive this one kernel through
:class:`ClosedLoop`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from quad_env import references, turbulence
from quad_env.dynamics import (
    DPSI,
    DX,
    DY,
    DZ,
    LANES,
    PARALLEL_MIN_BATCH,
    PSI,
    STATE_SIZE,
    X,
    Y,
    Z,
    load_column,
    rk4_block,
    rk4_scratch,
    store_column,
)
from quad_env.ibs import N_INTEGRATORS, PAPER_GAINS, IBSGains, ibs_row
from quad_env.jit import announce_compile, inline, kernel, serial_and_parallel
from quad_env.params import (
    DEFAULT_PARAMS,
    P_TAU1,
    PLANT_SIZE,
    QuadParams,
    pack_nominal,
    pack_plant,
)

# Disturbance vector layout (per vehicle).
D_WIND = 0
"""World-frame constant wind force (3,) [N]."""
D_WIND_ON, D_WIND_OFF = 3, 4
"""Window [s) in which wind and gusts act."""
D_MASS_TIME, D_MASS_SCALE, D_INERTIA_SCALE = 5, 6, 7
"""From D_MASS_TIME [s] on, mass and inertia are multiplied by these factors."""
D_GUST = 8
"""Gust coefficients: per axis, N_GUST_SINES (amplitude [N], frequency [rad/s], phase)."""
N_GUST_SINES = 4
D_AIR = D_GUST + 3 * 3 * N_GUST_SINES
"""Mean world-frame air velocity (3,) [m/s] (airspeed wind, through the aerodynamics)."""
D_TURB_SIGMA = D_AIR + 3
"""Dryden intensities σ_u, σ_v, σ_w (3,) [m/s] (quad_env.turbulence; 0: none)."""
D_TURB_LENGTH = D_TURB_SIGMA + 3
"""Dryden scale lengths L_u, L_v, L_w (3,) [m]."""
D_TURB_KEY = D_TURB_LENGTH + 3
"""Key of the episode's turbulence noise (an integer below 2**52, stored exactly)."""
DIST_SIZE = D_TURB_KEY + 1

STATUS_OK, STATUS_CRASHED, STATUS_NONFINITE = 0, 1, 2


def no_disturbance(n: int) -> np.ndarray:
    """Disturbance rows ``(n, DIST_SIZE)`` that do nothing."""
    d = np.zeros((n, DIST_SIZE))
    d[:, D_WIND_ON] = 0.0
    d[:, D_WIND_OFF] = np.inf
    d[:, D_MASS_TIME] = np.inf
    d[:, D_MASS_SCALE] = 1.0
    d[:, D_INERTIA_SCALE] = 1.0
    return d


def pack_disturbance(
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
        d[:, D_AIR:D_AIR + 3] = a
    if turbulence_sigma is not None:
        sigma = np.asarray(turbulence_sigma, dtype=np.float64).reshape(n, 3)
        length = np.asarray(turbulence_length, dtype=np.float64).reshape(n, 3)
        turbulence.check(sigma, np.where(sigma > 0, length, 1.0), np.ones(n))
        key = np.asarray(turbulence_key, dtype=np.float64).reshape(n)
        if np.any((key < 0) | (key >= turbulence.KEY_LIMIT) | (key != np.floor(key))):
            raise ValueError(f"turbulence keys must be integers in [0, 2**52); got {key[:3]}")
        d[:, D_TURB_SIGMA:D_TURB_SIGMA + 3] = sigma
        d[:, D_TURB_LENGTH:D_TURB_LENGTH + 3] = np.where(sigma > 0, length, 1.0)
        d[:, D_TURB_KEY] = key
    d[:, D_WIND:D_WIND + 3] = wind
    d[:, D_WIND_ON] = wind_on
    d[:, D_WIND_OFF] = wind_off
    d[:, D_GUST:D_AIR] = np.stack([gust_amplitude, gust_frequency, gust_phase],
                             axis=-1).reshape(n, -1)
    d[:, D_MASS_TIME] = mass_time
    d[:, D_MASS_SCALE] = mass_scale
    d[:, D_INERTIA_SCALE] = inertia_scale
    return d


@inline
def _external_force(dist: np.ndarray, t: float, out: np.ndarray) -> None:
    if dist[D_WIND_ON] <= t < dist[D_WIND_OFF]:
        for a in range(3):
            f = dist[D_WIND + a]
            for k in range(N_GUST_SINES):
                j = D_GUST + (a * N_GUST_SINES + k) * 3
                if dist[j] != 0.0:
                    f += dist[j] * math.sin(dist[j + 1] * t + dist[j + 2])
            out[a] = f
    else:
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0


@kernel
def _external_force_grid(dist, t, out):
    for r in range(dist.shape[0]):
        for k in range(t.shape[0]):
            _external_force(dist[r], t[k], out[r, k])


def external_force(dist: np.ndarray, t: np.ndarray) -> np.ndarray:
    """World-frame wind + gust force ``(n, T, 3)`` [N] at times ``t (T,)`` [s].

    The closed loop's own force model for disturbances ``(n, DIST_SIZE)``, on a time grid.
    """
    d = np.ascontiguousarray(dist, dtype=np.float64)
    tt = np.ascontiguousarray(np.atleast_1d(t), dtype=np.float64)
    out = np.empty((d.shape[0], tt.size, 3))
    _external_force_grid(d, tt, out)
    return out


@inline
def _air_velocity(dist, coef, turb, t, out):
    """Air velocity over the control period starting at ``t`` [s]: mean + turbulence."""
    if dist[D_WIND_ON] <= t < dist[D_WIND_OFF]:
        for a in range(3):
            out[a] = dist[D_AIR + a]
        turbulence.velocity_row(coef, turb, out)
    else:
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0


@kernel
def _air_record(dist, coef, turb, dt, steps, out):
    for r in range(dist.shape[0]):
        for k in range(steps):
            _air_velocity(dist[r], coef[r], turb[r], k * dt, out[r, k])
            turbulence.step_row(coef[r], np.int64(dist[r, D_TURB_KEY]), k, turb[r])


def turbulence_coef(dist: np.ndarray, control_dt: float) -> np.ndarray:
    """The exactly sampled Dryden filters ``(n, turbulence.COEF_SIZE)`` of disturbance rows."""
    mean = dist[:, D_AIR:D_AIR + 3]
    return turbulence.discretise(dist[:, D_TURB_SIGMA:D_TURB_SIGMA + 3],
                                 dist[:, D_TURB_LENGTH:D_TURB_LENGTH + 3],
                                 turbulence.advection_speed(mean), mean, control_dt)


def air_velocity(dist: np.ndarray, control_dt: float, steps: int) -> np.ndarray:
    """World-frame air velocity ``(n, steps, 3)`` [m/s] over control periods 0…steps−1.

    The closed loop's own air model (mean wind, Dryden turbulence, wind window) for
    disturbances ``(n, DIST_SIZE)``, without flying: what each episode's vehicle meets.
    """
    d = np.ascontiguousarray(dist, dtype=np.float64)
    n = d.shape[0]
    coef = turbulence_coef(d, control_dt)
    turb = np.zeros((n, turbulence.STATE_SIZE))
    _init_turbulence(coef, d, np.arange(n, dtype=np.int64), turb)
    out = np.empty((n, int(steps), 3))
    _air_record(d, coef, turb, float(control_dt), int(steps), out)
    return out


@kernel
def _init_turbulence(coef, dist, rows, turb):
    for r in rows:
        turbulence.init_row(coef[r], np.int64(dist[r, D_TURB_KEY]), turb[r])


@kernel
def _advance_block(b, state, integ, step, status, comp, plant, dist, ref, nominal, gains, dt,
                   n_sub, n_rk4, u_out, sat_out, turb_coef, turb):
    """Advance block ``b`` (rows b·LANES … b·LANES + LANES − 1) by one control period.

    The body of :func:`_advance`, compiled once for its serial and parallel builds.
    """
    n = state.shape[0]
    # One block of up to LANES running vehicles: the IBS per vehicle, the plant and RK4
    # for the block at once (dynamics.rk4_block), in structure-of-arrays scratch.
    rows = np.empty(LANES, dtype=np.int64)
    lanes = 0
    for r in range(b * LANES, min(n, (b + 1) * LANES)):
        if status[r] == STATUS_OK:
            rows[lanes] = r
            lanes += 1
    if lanes == 0:
        return
    s = np.empty((STATE_SIZE, LANES))
    cmd = np.empty((4, LANES))
    p = np.empty((plant.shape[1], LANES))
    force = np.empty((3, LANES))
    air = np.empty((3, LANES))
    ms = np.ones(LANES)
    js = np.ones(LANES)
    k, xs, tmp = rk4_scratch(LANES)
    crashed = np.zeros(LANES, dtype=np.bool_)
    steps = np.empty(LANES, dtype=np.int64)
    n_sat = np.zeros(LANES, dtype=np.int64)
    running = np.ones(LANES, dtype=np.bool_)
    codes = np.full(LANES, STATUS_OK, dtype=np.int64)
    u_app = np.zeros((4, LANES))
    x = np.empty(STATE_SIZE)
    ref_buf = np.empty((3, 4))
    u_cmd = np.empty(4)
    omega_cmd = np.empty(4)
    applied = np.empty(4)
    f = np.empty(3)
    w = np.empty(3)
    for v in range(lanes):
        r = rows[v]
        load_column(state[r], s, v)
        load_column(plant[r], p, v)
        steps[v] = step[r]
        # Wind (force and air) and gusts are held over the control period.
        _external_force(dist[r], step[r] * dt, f)
        _air_velocity(dist[r], turb_coef[r], turb[r], step[r] * dt, w)
        for j in range(3):
            force[j, v] = f[j]
            air[j, v] = w[j]
    n_running = lanes
    for _ in range(n_sub):
        if n_running == 0:
            break
        for v in range(lanes):
            if not running[v]:
                continue
            r = rows[v]
            t = steps[v] * dt
            store_column(s, v, x)
            if ibs_row(x, t, ref[r], nominal, gains, integ[r], comp[r], dt, ref_buf, u_cmd,
                       omega_cmd, applied):
                n_sat[v] += 1
            for i in range(4):
                cmd[i, v] = omega_cmd[i]
                u_app[i, v] = applied[i]
            if t >= dist[r, D_MASS_TIME]:
                ms[v] = dist[r, D_MASS_SCALE]
                js[v] = dist[r, D_INERTIA_SCALE]
            crashed[v] = False
        for _ in range(n_rk4):
            rk4_block(s, cmd, p, force, air, ms, js, dt / n_rk4, k, xs, tmp,
                      lanes, crashed)
        for v in range(lanes):
            if not running[v]:
                continue
            steps[v] += 1
            finite = True
            for j in range(STATE_SIZE):
                if not math.isfinite(s[j, v]):
                    finite = False
            if not finite:
                codes[v] = STATUS_NONFINITE
            elif crashed[v]:
                codes[v] = STATUS_CRASHED
            if codes[v] != STATUS_OK:
                # Stopped here: keep this state (the lane keeps computing, unread).
                running[v] = False
                n_running -= 1
                store_column(s, v, state[rows[v]])
    for v in range(lanes):
        r = rows[v]
        if running[v]:
            store_column(s, v, state[r])
        for i in range(4):
            u_out[r, i] = u_app[i, v]
        sat_out[r] = n_sat[v] / n_sub
        period = step[r] // n_sub
        step[r] = steps[v]
        status[r] = codes[v]
        turbulence.step_row(turb_coef[r], np.int64(dist[r, D_TURB_KEY]), period, turb[r])


def _advance(state, integ, step, status, comp, plant, dist, ref, nominal, gains, dt,
             n_sub, n_rk4, u_out, sat_out, turb_coef, turb):
    for b in nb.prange((state.shape[0] + LANES - 1) // LANES):
        _advance_block(b, state, integ, step, status, comp, plant, dist, ref, nominal, gains,
                       dt, n_sub, n_rk4, u_out, sat_out, turb_coef, turb)


_advance_serial, _advance_parallel = serial_and_parallel(_advance)

RK4_TAU_RATIO = 2.5
"""RK4 is stable on a first-order lag while step / τ < 2.78; we require step / τ <= 2.5."""


@dataclass(frozen=True)
class Rates:
    """Simulation rates."""

    physics_dt: float = 0.002
    """IBS period [s]: the controller's sample time, with the rotor command held over it."""
    substeps: int = 10
    """IBS periods per control period (the compensation slot's rate = 1/(dt·substeps))."""
    rk4_substeps: int = 1
    """RK4 steps per IBS period; chosen by the step-halving measurement (docs/model.md)."""

    def __post_init__(self) -> None:
        # RK4 is stable for the 3–7 ms motor lags and the ≈6 ms inflow mode up to ≈8 ms.
        if not (math.isfinite(self.physics_dt) and 0.0 < self.physics_dt <= 0.005):
            raise ValueError(
                f"Rates.physics_dt = {self.physics_dt!r} is invalid; valid range is (0, 0.005] s"
            )
        for name in ("substeps", "rk4_substeps"):
            s = getattr(self, name)
            if (isinstance(s, bool) or not isinstance(s, int | float | np.integer)
                    or not math.isfinite(s) or s != int(s) or s < 1):
                raise ValueError(f"Rates.{name} = {s!r} is invalid; valid: integer >= 1")
            object.__setattr__(self, name, int(s))

    @property
    def control_dt(self) -> float:
        """Control (env step) period [s]."""
        return self.physics_dt * self.substeps


@dataclass
class EpisodeSpec:
    """Per-vehicle episode description: arrays batched on the leading axis.

    Attributes:
        ref: reference coefficients ``(n, 4, REF_SIZE)``.
        plant: packed true plant ``(n, PLANT_SIZE)``.
        dist: disturbances ``(n, DIST_SIZE)``.
        state0: initial state ``(n, 20)``.
    """

    ref: np.ndarray
    plant: np.ndarray
    dist: np.ndarray
    state0: np.ndarray

    @property
    def n(self) -> int:
        return self.ref.shape[0]

    def row(self, i: int) -> EpisodeSpec:
        """The ``i``-th vehicle as a batch of one."""
        s = slice(i, i + 1)
        return EpisodeSpec(self.ref[s], self.plant[s], self.dist[s], self.state0[s])


class ClosedLoop:
    """State of ``n`` closed loops and the compiled step that advances them.

    Args:
        n: number of vehicles.
        params: nominal parameters (what the IBS knows; also the default plant).
        gains: IBS gains.
        rates: physics and control rates.
    """

    def __init__(
        self,
        n: int,
        params: QuadParams = DEFAULT_PARAMS,
        gains: IBSGains = PAPER_GAINS,
        rates: Rates | None = None,
    ) -> None:
        if int(n) != n or n < 1:
            raise ValueError(f"n = {n!r} is invalid; valid: integer >= 1")
        self.n = int(n)
        self.params = params
        self.gains = gains
        self.rates = rates or Rates()
        self.nominal = pack_nominal(params)
        self._gains = gains.pack()
        self.state = np.zeros((n, STATE_SIZE))
        self.integ = np.zeros((n, N_INTEGRATORS))
        self.step_count = np.zeros(n, dtype=np.int64)
        self.status = np.zeros(n, dtype=np.int64)
        self.ref = references.hover(n)
        self.plant = np.tile(pack_plant(params), (n, 1))
        self.dist = no_disturbance(n)
        self.u_applied = np.zeros((n, 4))
        self.saturation = np.zeros(n)
        self.turb_coef = np.zeros((n, turbulence.COEF_SIZE))
        """Exactly sampled Dryden filters per row (quad_env.turbulence), set at reset."""
        self.turb = np.zeros((n, turbulence.STATE_SIZE))
        """Dryden filter states per row."""
        self._kernel = _advance_parallel if n >= PARALLEL_MIN_BATCH else _advance_serial
        announce_compile("simulator._advance_block")

    @property
    def time(self) -> np.ndarray:
        """Simulated time of each vehicle ``(n,)`` [s]."""
        return self.step_count * self.rates.physics_dt

    def reset(self, spec: EpisodeSpec, rows: np.ndarray | None = None) -> None:
        """Start new episodes on ``rows`` (all by default) from ``spec`` (one row per reset)."""
        idx = np.arange(self.n) if rows is None else np.asarray(rows)
        if spec.n != idx.size:
            raise ValueError(f"spec has {spec.n} rows for {idx.size} vehicles to reset")
        if spec.plant.shape[1:] != (PLANT_SIZE,):
            raise ValueError(f"spec.plant must be shaped (n, {PLANT_SIZE}); got {spec.plant.shape}")
        tau = spec.plant[:, P_TAU1:P_TAU1 + 4]
        h = self.rates.physics_dt / self.rates.rk4_substeps
        if np.any((tau != 0.0) & (tau < h / RK4_TAU_RATIO)):
            raise ValueError(
                f"motor time constants {np.unique(tau[(tau != 0) & (tau < h / RK4_TAU_RATIO)])} s "
                f"are too fast for the RK4 step {h} s; valid: 0 (no lag) or >= "
                f"{h / RK4_TAU_RATIO:.2e} s (raise Rates.rk4_substeps for faster motors)"
            )
        self.ref[idx] = spec.ref
        self.plant[idx] = spec.plant
        self.dist[idx] = spec.dist
        self.state[idx] = spec.state0
        self.integ[idx] = 0.0
        self.step_count[idx] = 0
        self.status[idx] = STATUS_OK
        self.u_applied[idx] = 0.0
        self.saturation[idx] = 0.0
        self.turb_coef[idx] = turbulence_coef(self.dist[idx], self.rates.control_dt)
        _init_turbulence(self.turb_coef, self.dist, idx.astype(np.int64), self.turb)

    def advance(self, compensation: np.ndarray) -> None:
        """Advance every running vehicle by one control period under ``compensation (n, 4)``.

        ``compensation`` is physical: (ΔFx, ΔFy, ΔFz) [N, world frame], ΔMψ [N·m].
        """
        comp = np.ascontiguousarray(compensation, dtype=np.float64)
        if comp.shape != (self.n, 4):
            raise ValueError(f"compensation must be shaped ({self.n}, 4); got {comp.shape}")
        self._kernel(self.state, self.integ, self.step_count, self.status, comp,
                     self.plant, self.dist, self.ref, self.nominal, self._gains,
                     self.rates.physics_dt, self.rates.substeps, self.rates.rk4_substeps,
                     self.u_applied, self.saturation, self.turb_coef, self.turb)

    def reference(self) -> np.ndarray:
        """Reference at the current time ``(n, 3, 4)``: position, velocity, acceleration."""
        return references.evaluate(self.ref, self.time)

    def tracking_error(self, ref: np.ndarray | None = None) -> np.ndarray:
        """E = q − q_d and ė ``(n, 8)`` for (x, y, z, ψ) — the paper's sign, ψ wrapped."""
        r = self.reference() if ref is None else ref
        s = self.state
        pos = s[:, [X, Y, Z, PSI]]
        vel = s[:, [DX, DY, DZ, DPSI]]
        e = pos - r[:, 0]
        e[:, 3] = (e[:, 3] + np.pi) % (2 * np.pi) - np.pi
        return np.concatenate([e, vel - r[:, 1]], axis=1)
