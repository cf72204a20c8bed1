"""Batched closed-loop simulator: plant + IBS + the compensation slot (docs/model.md).

One compiled kernel advances every vehicle by one control period: at each physics step the
IBS computes U from the state, the reference and the held compensation, the mixer turns it
into rotor commands, and RK4 integrates the plant under the disturbances. It works on blocks
of up to ``dynamics.LANES`` running vehicles, rows grouped by their references' sinusoids
(:func:`block_order`): the IBS and the plant for the block at once (vectorised across
vehicles, with each vehicle's arithmetic unchanged). The single env, the vector env, the
evaluator and the paper reproduction all drive this one kernel through :class:`ClosedLoop`.
The disturbances it reads (wind force, gusts, moving air, payload) are laid out in
:mod:`quad_env.physics.disturbance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba as nb
import numpy as np
from numba.experimental import structref

from quad_env.control import references
from quad_env.control.ibs import N_INTEGRATORS, PAPER_GAINS, W_SIZE, IBSGains, ibs_block
from quad_env.jit import (
    RecordType,
    announce_compile,
    define_record,
    inline,
    kernel,
    serial_and_parallel,
)
from quad_env.physics import turbulence
from quad_env.physics.disturbance import (
    D,
    air_velocity_row,
    external_force_times,
    init_turbulence,
    no_disturbance,
    payload_scales,
    turbulence_coef,
)
from quad_env.physics.dynamics import (
    LANES,
    PARALLEL_MIN_BATCH,
    STATE_SIZE,
    S,
    load_column,
    rk4_block,
    rk4_scratch,
    store_column,
)
from quad_env.physics.noise import gaussian_pairs_block
from quad_env.physics.params import (
    DEFAULT_PARAMS,
    PLANT_SIZE,
    N,
    P,
    QuadParams,
    pack_nominal,
    pack_plant,
)
from quad_env.physics.sensing import (
    FLOWN,
    GYRO_COMPONENT,
    HISTORY,
    MEAS,
    MEASURED_STATE,
    SE,
    SENSE_SIZE,
    estimator_noise,
    latency_steps,
    measure,
    measure_flown,
    record_truth,
    start_sample,
    truths_into,
)

STATUS_OK, STATUS_CRASHED, STATUS_NONFINITE = 0, 1, 2
MEAS_SIZE = MEAS.size
"""Closed-loop row status: running, crashed (floor hit too fast), non-finite state."""


LOOP_FIELDS = ("state", "integ", "step", "status", "comp", "plant", "dist", "ref", "nominal",
               "gains", "dt", "n_sub", "n_rk4", "u_out", "sat_out", "turb_coef", "turb",
               "order", "sense", "hist", "meas")
"""The closed loop's arrays and rates, as one record (:class:`LoopRecord`)."""


@structref.register
class LoopRecordType(RecordType):
    """numba type of :class:`LoopRecord`."""


class LoopRecord(structref.StructRefProxy):
    """The closed loop's arrays and rates as one argument of the kernel (:data:`LOOP_FIELDS`).

    Built once per :class:`ClosedLoop`; its arrays are the loop's, only ever updated in place.
    """


define_record(LoopRecord, LoopRecordType, LOOP_FIELDS)


@inline
def _measured_block(s, rows, sense, hist, steps, running, sm, scratch, n):
    """The block's state as its IBS reads it, into ``sm (20, lanes)``: sensed lanes measured.

    A lane without sensing, and the rotor speeds of every lane (ESC telemetry), are copied
    exactly; a sensed lane's position, velocity, attitude and rates are its measurement at
    its current physics step (:func:`quad_env.physics.sensing.measure_flown`). ``scratch`` is
    ``(zs, sample, keys, gyro)``: ``zs[v]`` holding lane v's estimator noise of the period,
    the lanes' noise keys ``(lanes,)`` and ``gyro (4, lanes)``, the step's gyro noise, drawn
    for every lane at once — the same numbers as :func:`quad_env.physics.sensing.gyro_noise`,
    in one vectorised loop a pair.
    """
    zs, sample, keys, gyro = scratch
    for j in range(STATE_SIZE):
        for v in range(n):
            sm[j, v] = s[j, v]
    gaussian_pairs_block(keys, steps, GYRO_COMPONENT, gyro[0], gyro[1], n)
    gaussian_pairs_block(keys, steps, GYRO_COMPONENT + 2, gyro[2], gyro[3], n)
    for v in range(n):
        r = rows[v]
        if running[v] and sense[r, SE.ON] != 0.0:
            for j in range(4):
                zs[v, 9 + j] = gyro[j, v]
            measure_flown(sense, hist, r, steps[v], zs, v, sample)
            for j in range(FLOWN):
                sm[MEASURED_STATE[j], v] = sample[j]


@kernel
def _advance_block(b, lp):
    """Advance block ``b`` (rows order[b·LANES … b·LANES + LANES − 1]) by one control period.

    The body of :func:`_advance`, compiled once for its serial and parallel builds; ``lp`` is
    the loop's :class:`LoopRecord`.
    """
    state, integ, step, status, comp = lp.state, lp.integ, lp.step, lp.status, lp.comp
    plant, dist, ref, nominal, gains = lp.plant, lp.dist, lp.ref, lp.nominal, lp.gains
    dt, n_sub, n_rk4, u_out, sat_out = lp.dt, lp.n_sub, lp.n_rk4, lp.u_out, lp.sat_out
    turb_coef, turb, order = lp.turb_coef, lp.turb, lp.order
    sense, hist, meas = lp.sense, lp.hist, lp.meas
    n = state.shape[0]
    # One block of up to LANES running vehicles: the IBS (ibs.ibs_block), the plant and RK4
    # (dynamics.rk4_block) for the block at once, in structure-of-arrays scratch.
    rows = np.empty(LANES, dtype=np.int64)
    lanes = 0
    for q in range(b * LANES, min(n, (b + 1) * LANES)):
        r = order[q]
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
    rk4_work = rk4_scratch(LANES)
    loads = (force, air, ms, js)
    crashed = np.zeros(LANES, dtype=np.bool_)
    steps = np.empty(LANES, dtype=np.int64)
    n_sat = np.zeros(LANES, dtype=np.int64)
    running = np.ones(LANES, dtype=np.bool_)
    codes = np.full(LANES, STATUS_OK, dtype=np.int64)
    u_app = np.zeros((4, LANES))
    refs = np.empty((4, ref.shape[2], LANES))
    ig = np.empty((N_INTEGRATORS, LANES))
    cp = np.empty((4, LANES))
    t = np.empty(LANES)
    rb = np.empty((3, 4, LANES))
    scratch = np.empty((W_SIZE, LANES))
    u_cmd = np.zeros((4, LANES))
    clipped = np.zeros(LANES, dtype=np.bool_)
    design = (nominal, gains)
    ibs_out = (rb, scratch, u_cmd, cmd, u_app, clipped)
    t1 = np.empty(1)
    f = np.empty((3, 1))
    w = np.empty(3)
    # Sensing (quad_env.physics.sensing): the IBS of a lane that has it reads the measured
    # state `sm`, built each physics step from the lane's history of true samples.
    sensed = False
    for v in range(lanes):
        sensed |= sense[rows[v], SE.ON] != 0.0
    sm = np.empty((STATE_SIZE, LANES))
    vel_before = np.empty((3, LANES))
    sample = np.empty(MEAS_SIZE)
    truths = np.empty((MEAS_SIZE, LANES))
    zs = np.empty((LANES, MEAS_SIZE))
    keys = np.zeros(LANES, dtype=np.int64)
    gyro = np.empty((4, LANES))
    for v in range(lanes):
        r = rows[v]
        keys[v] = np.int64(sense[r, SE.KEY])
        load_column(state[r], s, v)
        load_column(plant[r], p, v)
        load_column(integ[r], ig, v)
        load_column(comp[r], cp, v)
        for a in range(4):
            for j in range(ref.shape[2]):
                refs[a, j, v] = ref[r, a, j]
        steps[v] = step[r]
        # Wind (force and air) and gusts are held over the control period.
        t1[0] = step[r] * dt
        external_force_times(dist[r], t1, f, 1)
        air_velocity_row(dist[r], turb_coef[r], turb[r], step[r] * dt, w)
        for j in range(3):
            force[j, v] = f[j, 0]
            air[j, v] = w[j]
        # The estimator's noise is held over the period (an episode starts at step 0 and a
        # period is n_sub steps, so every step below is of this one): drawn once here.
        if sense[r, SE.ON] != 0.0:
            estimator_noise(sense, r, step[r] // n_sub, zs, v)
    n_running = lanes
    for _ in range(n_sub):
        if n_running == 0:
            break
        for v in range(lanes):
            t[v] = steps[v] * dt
        if sensed:
            _measured_block(s, rows, sense, hist, steps, running, sm, (zs, sample, keys, gyro),
                            lanes)
            ibs_block(sm, t, refs, design, ig, cp, dt, running, ibs_out, lanes)
        else:
            ibs_block(s, t, refs, design, ig, cp, dt, running, ibs_out, lanes)
        for v in range(lanes):
            if not running[v]:
                continue
            r = rows[v]
            if clipped[v]:
                n_sat[v] += 1
            ms[v], js[v] = payload_scales(dist, r, t[v], ms[v], js[v])
            crashed[v] = False
        for v in range(lanes):
            vel_before[0, v], vel_before[1, v], vel_before[2, v] = s[S.DX, v], s[S.DY, v], \
                s[S.DZ, v]
        for _ in range(n_rk4):
            rk4_block(s, cmd, p, loads, dt / n_rk4, rk4_work, lanes, crashed)
        if sensed:  # every lane's true sample (a vectorised loop), kept where sensing is on
            truths_into(s, vel_before, dt, p[P.G], truths, lanes)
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
            elif sense[rows[v], SE.ON] != 0.0:
                record_truth(hist, rows[v], steps[v], truths, v)
    if not sensed:  # the observation's true sample of the period's last physics step
        truths_into(s, vel_before, dt, p[P.G], truths, lanes)
    for v in range(lanes):
        r = rows[v]
        if running[v]:
            store_column(s, v, state[r])
            # What the observation reads: the measurement the IBS takes next (sensing), else
            # the true state and the specific force of the period's last physics step.
            if sense[r, SE.ON] != 0.0:
                measure(sense, hist, r, steps[v], n_sub, meas, zs, v)
            else:
                for j in range(MEAS_SIZE):
                    meas[r, j] = truths[j, v]
        store_column(ig, v, integ[r])
        for i in range(4):
            u_out[r, i] = u_app[i, v]
        sat_out[r] = n_sat[v] / n_sub
        period = step[r] // n_sub
        step[r] = steps[v]
        status[r] = codes[v]
        turbulence.step_row(turb_coef[r], np.int64(dist[r, D.TURB_KEY]), period, turb[r])


@kernel
def _measure_rows(rows, lp):
    """The measurement of each of ``rows`` at its current step, into ``lp.meas`` (a reset)."""
    z = np.empty((1, MEAS_SIZE))
    for k in range(rows.shape[0]):
        r = rows[k]
        measure(lp.sense, lp.hist, r, lp.step[r], lp.n_sub, lp.meas, z, 0)


def _advance(lp):
    for b in nb.prange((lp.state.shape[0] + LANES - 1) // LANES):
        # int64: a parallel loop's index is uint64, which would compile the block again.
        _advance_block(np.int64(b), lp)


advance_serial, advance_parallel = serial_and_parallel(_advance)
"""The closed loop's kernel on one core and on all (:meth:`ClosedLoop.advance` picks by batch
size); its one argument is the loop's :class:`LoopRecord`."""


def block_order(sines: np.ndarray) -> np.ndarray:
    """Rows ``(n,)`` int64 sorted by which sinusoids their references use.

    ``sines``: each row's :func:`quad_env.control.references.sines_used` mask ``(n,)``.

    A block evaluates a sinusoid for all its lanes if any lane has it: vehicles with the same
    sinusoids side by side make blocks that skip the rest (a ``train`` batch's blocks use 4 of
    their 16 slots instead of 14). Each vehicle's arithmetic does not depend on its block, so
    the order changes no finite result, only the time (a NaN's sign bit may depend on the lane,
    see :mod:`quad_env.physics.dynamics`).
    """
    return np.argsort(sines, kind="stable").astype(np.int64, copy=False)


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
    sense: np.ndarray | None = None
    """Sensing grades ``(n, SENSE_SIZE)`` (quad_env.physics.sensing; default none: the true
    state is measured)."""

    FIELDS: ClassVar[tuple[str, ...]] = ("ref", "plant", "dist", "state0", "sense")

    def __post_init__(self) -> None:
        if self.sense is None:
            self.sense = np.zeros((self.ref.shape[0], SENSE_SIZE))

    @property
    def n(self) -> int:
        return self.ref.shape[0]

    def assign(self, rows: np.ndarray, other: EpisodeSpec, which: np.ndarray) -> None:
        """Overwrite this spec's ``rows`` with ``other``'s rows ``which`` (index or mask)."""
        for name in self.FIELDS:
            getattr(self, name)[rows] = getattr(other, name)[which]

    def tiled(self, copies: int) -> EpisodeSpec:
        """The episodes ``copies`` times over, one block after another."""
        return EpisodeSpec(*(np.concatenate([getattr(self, f)] * copies) for f in self.FIELDS))

    def take(self, rows) -> EpisodeSpec:
        """The episodes ``rows`` (an index array or mask), as a spec of their own (copies)."""
        return EpisodeSpec(*(getattr(self, f)[rows] for f in self.FIELDS))

    def row(self, i: int) -> EpisodeSpec:
        """The ``i``-th vehicle as a batch of one."""
        return self.take(slice(i, i + 1))


class ClosedLoop:
    """State of ``n`` closed loops and the compiled step that advances them.

    Args:
        n: number of vehicles.
        params: nominal parameters (what the IBS knows; also the default plant).
        gains: IBS gains.
        rates: physics and control rates.
        sensing: whether episodes may have sensing (quad_env.physics.sensing): the loop then
            keeps :data:`~quad_env.physics.sensing.HISTORY` steps of true state per vehicle
            (7.7 kB) for the measurements' latencies; False saves that memory where none will
            (the task passes whether its scenario senses).
    """

    def __init__(
        self,
        n: int,
        params: QuadParams = DEFAULT_PARAMS,
        gains: IBSGains = PAPER_GAINS,
        rates: Rates | None = None,
        sensing: bool = True,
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
        """Exactly sampled Dryden filters per row (quad_env.physics.turbulence), set at reset."""
        self.turb = np.zeros((n, turbulence.STATE_SIZE))
        """Dryden filter states per row."""
        self._order = np.arange(n, dtype=np.int64)
        # The rows in the order the kernel takes them into blocks of LANES, grouped by their
        # references' sinusoids (block_order): a permutation, set at reset and only ever
        # updated in place (the serial step binds it once). The kernel trusts it unchecked.
        self._sines = references.sines_used(self.ref)
        # Each row's sinusoid mask, updated for the rows a reset starts (not the whole batch).
        self.compensation = np.zeros((n, 4))
        """The compensation the next :meth:`advance` holds ``(n, 4)`` [N, N, N, N·m]."""
        self.sensing = bool(sensing)
        self.sense = np.zeros((n, SENSE_SIZE))
        """Each vehicle's sensing grade (quad_env.physics.sensing.SENSE; latencies in steps)."""
        self.hist = np.zeros((n, HISTORY if self.sensing else 1, MEAS_SIZE))
        """Each sensed vehicle's recent true samples (slot k mod HISTORY holds step k)."""
        self.meas = np.zeros((n, MEAS_SIZE))
        """What each vehicle's observation reads (quad_env.physics.sensing.MEAS): its
        measurement, or its true state and specific force where it has no sensing."""
        self.record = LoopRecord(
            self.state, self.integ, self.step_count, self.status, self.compensation, self.plant,
            self.dist, self.ref, self.nominal, self._gains, self.rates.physics_dt,
            self.rates.substeps, self.rates.rk4_substeps, self.u_applied, self.saturation,
            self.turb_coef, self.turb, self._order, self.sense, self.hist, self.meas)
        """Every array above as the kernel's one argument (arrays only updated in place)."""
        self._kernel = advance_parallel if n >= PARALLEL_MIN_BATCH else advance_serial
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
        tau = spec.plant[:, P.TAU:P.TAU + 4]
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
        # Only rows with turbulence have filters (the others' are never read: K.ON is 0).
        windy = idx[np.any(self.dist[idx, D.TURB_SIGMA:D.TURB_SIGMA + 3] > 0, axis=1)]
        self.turb_coef[idx] = 0.0
        if windy.size:
            self.turb_coef[windy] = turbulence_coef(self.dist[windy], self.rates.control_dt)
        init_turbulence(self.turb_coef, self.dist, idx.astype(np.int64), self.turb)
        sense = latency_steps(spec.sense, self.rates.physics_dt)
        sensed = sense[:, SE.ON] != 0.0
        if sensed.any() and not self.sensing:
            raise ValueError("these episodes have sensing; build the ClosedLoop with "
                             "sensing=True (it keeps the history their latencies read)")
        self.sense[idx] = sense
        start = start_sample(spec.state0, self.nominal[N.B], self.nominal[N.MASS])
        self.meas[idx] = start
        if self.sensing:
            self.hist[idx] = start[:, None, :]
            _measure_rows(idx[sensed].astype(np.int64), self.record)
        if self.n > LANES:  # else one block holds every row, in any order
            self._sines[idx] = references.sines_used(spec.ref)
            self._order[:] = block_order(self._sines)

    def advance(self, compensation: np.ndarray | None = None) -> None:
        """Advance every running vehicle by one control period under ``compensation (n, 4)``.

        ``compensation`` is physical: (ΔFx, ΔFy, ΔFz) [N, world frame], ΔMψ [N·m]; None holds
        what :attr:`compensation` holds.
        """
        if compensation is not None:
            comp = np.asarray(compensation, dtype=np.float64)
            if comp.shape != (self.n, 4):
                raise ValueError(f"compensation must be shaped ({self.n}, 4); got {comp.shape}")
            self.compensation[:] = comp
        self._kernel(self.record)

    @property
    def order(self) -> np.ndarray:
        """The rows in the order the kernel takes them into blocks (a read-only view)."""
        view = self._order.view()
        view.flags.writeable = False
        return view

    def reference(self) -> np.ndarray:
        """Reference at the current time ``(n, 3, 4)``: position, velocity, acceleration."""
        return references.evaluate(self.ref, self.time)

    def tracking_error(self, ref: np.ndarray | None = None) -> np.ndarray:
        """E = q − q_d and ė ``(n, 8)`` for (x, y, z, ψ) — the paper's sign, ψ wrapped."""
        r = self.reference() if ref is None else ref
        s = self.state
        pos = s[:, [S.X, S.Y, S.Z, S.PSI]]
        vel = s[:, [S.DX, S.DY, S.DZ, S.DPSI]]
        e = pos - r[:, 0]
        e[:, 3] = (e[:, 3] + np.pi) % (2 * np.pi) - np.pi
        return np.concatenate([e, vel - r[:, 1]], axis=1)
