"""The IBS's control authority: can the base controller hold an episode at all?

A quasi-steady force balance over the episode's horizon (docs/model.md, "Authority"); each
disturbance kind adds its share (:meth:`quad_env.physics.disturbance.Kind.authority`). To
follow the reference acceleration a_d(t) under the world-frame external force F_w(t) (wind
and gusts, the closed loop's own force model) the rotors must produce

    F(t) = m(t)·(a_d(t) + g e_z) − F_w(t)

with m(t) the true mass (payload changes included). The IBS can produce it only if its tilt
atan2(‖F_h‖, F_z) stays within the IBS tilt limit (the limit acts on the commanded force,
whose direction is the true one: a thrust-coefficient error scales its size only) and its norm
within the rotors' maximum thrust k_T·4bΩ_max² (k_T the true thrust scale).

An airspeed wind (mean air velocity and Dryden turbulence, quad_env.physics.turbulence) acts
through the aerodynamics, not as a given force: its share of F_w is
:func:`quad_env.physics.disturbance.air_force`, the plant's own
equivalent force along the wind that needs the tilt the vehicle was *measured* to trim at in
steady air at the mean speed plus a 3σ gust (:func:`trim_table`: the full plant's hub forces,
rolling moments, translational lift and drag together, which no simple force formula matches
above ≈ 10 m/s), held over the wind window.

Left out, and covered by the margins of :data:`TILT_MARGIN` and :data:`THRUST_MARGIN`: body
drag and rotor hub forces at the reference speeds (≤ 2 m/s), attitude-loop transients. A
reference step has no acceleration (the reference is a true step): steps are handled by the
termination rule instead (``Scenario.max_error``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from quad_env.control import references
from quad_env.control.references import N_SINES, REF_SIZE, R, reference_block
from quad_env.control.simulator import EpisodeSpec
from quad_env.jit import inline, kernel, serial_and_parallel
from quad_env.layout import Field, Layout
from quad_env.physics import dynamics, ieee, portable
from quad_env.physics.disturbance import (
    KINDS,
    N_GUST_SINES,
    Balance,
    D,
    external_force_times,
    payload_scales,
)
from quad_env.physics.dynamics import LANES, PARALLEL_MIN_BATCH
from quad_env.physics.params import P

TILT_MARGIN = 0.8
"""Inside authority: required tilt ≤ 0.8 × the IBS tilt limit."""
THRUST_MARGIN = 0.8
"""Inside authority: required thrust ≤ 0.8 × the rotors' maximum thrust."""
MIN_ALTITUDE = 1.0
"""Inside authority: the reference never comes closer to the floor than this [m]."""
GRID_DT = 0.05
"""Time step of the horizon grid the balance is checked on [s]."""


@dataclass(frozen=True)
class Requirement:
    """What ``n`` episodes ask of the vehicle, worst case over their horizon; arrays ``(n,)``.

    Attributes:
        tilt: largest required tilt of the rotor force [rad] (> π/2 if it must point down).
        thrust: largest required rotor thrust [N].
        thrust_max: the rotors' maximum thrust [N] (true plant).
        min_altitude: lowest reference altitude [m].
    """

    tilt: np.ndarray
    thrust: np.ndarray
    thrust_max: np.ndarray
    min_altitude: np.ndarray

    def inside(self, max_tilt: float, tilt_margin: float = TILT_MARGIN,
               thrust_margin: float = THRUST_MARGIN,
               min_altitude: float = MIN_ALTITUDE) -> np.ndarray:
        """Episodes the IBS can hold with margin ``(n,)`` bool."""
        return ((self.tilt <= tilt_margin * max_tilt)
                & (self.thrust <= thrust_margin * self.thrust_max)
                & (self.min_altitude >= min_altitude))

    def beyond(self, max_tilt: float, min_altitude: float = MIN_ALTITUDE) -> np.ndarray:
        """Episodes that need more tilt or thrust than the IBS has (no margin) ``(n,)`` bool.

        The reference still keeps clear of the floor: only the disturbance is infeasible.
        """
        return (((self.tilt > max_tilt) | (self.thrust > self.thrust_max))
                & (self.min_altitude >= min_altitude))


HOVER_HEIGHT = 10.0
"""Height of the trim hover (out of ground effect) [m]."""
TRIM_SPEEDS = np.arange(0.0, 21.0, 1.0)
"""Horizontal air speeds of the measured trim table [m/s]."""
TRIM_TIME = 20.0
"""Simulated time per trim measurement; the tilt is averaged over its last 5 s [s]."""


@functools.cache
def trim_table() -> tuple[np.ndarray, np.ndarray]:
    """Measured trim of the nominal vehicle in steady horizontal air: speeds and tilts [rad].

    Bare IBS holding a hover at 10 m in air moving at each of :data:`TRIM_SPEEDS` (the full
    plant: hub forces, rolling moments, translational lift, body drag); the tilt it settles at,
    or inf where it cannot hold the hover. Measured once per process (≈ 1 s).
    """
    from quad_env.control.simulator import ClosedLoop
    from quad_env.physics.disturbance import no_disturbance
    from quad_env.physics.params import DEFAULT_PARAMS, pack_plant

    n = TRIM_SPEEDS.size
    loop = ClosedLoop(n, DEFAULT_PARAMS)
    dist = no_disturbance(n)
    dist[:, D.AIR] = TRIM_SPEEDS
    plant = np.tile(pack_plant(DEFAULT_PARAMS), (n, 1))
    state0 = dynamics.hover_state(n, plant[0], HOVER_HEIGHT)
    loop.reset(EpisodeSpec(ref=references.hover(n, position=(0.0, 0.0, HOVER_HEIGHT)),
                           plant=plant, dist=dist, state0=state0))
    steps = int(round(TRIM_TIME / loop.rates.control_dt))
    tail = steps - int(round(5.0 / loop.rates.control_dt))
    tilt = np.zeros(n)
    worst = np.zeros(n)
    for k in range(steps):
        loop.advance(np.zeros((n, 4)))
        s = loop.state
        c = portable.cos(s[:, dynamics.S.PHI]) * portable.cos(s[:, dynamics.S.THETA])
        if k >= tail:
            tilt += portable.arccos(np.clip(c, -1.0, 1.0)) / (steps - tail)
            err = np.linalg.norm(loop.tracking_error()[:, :3], axis=1)
            worst = np.maximum(worst, err)
    held = (loop.status == 0) & (worst < 0.5)  # settled within 0.5 m over the last 5 s
    return TRIM_SPEEDS.copy(), np.where(held, tilt, np.inf)


LIMITS = Layout("BL", (
    Field("stop", "-", "1: stop a row at its first point outside the limits below"),
    Field("tilt", "rad", "largest tilt inside authority"),
    Field("thrust_share", "-", "largest share of the rotors' maximum thrust inside authority"),
    Field("altitude", "m", "lowest reference altitude inside authority"),
))
"""What the compiled balance stops a row at (``inside`` sampling)."""
BL = LIMITS.index
BALANCE = Layout("BO", (
    Field("tilt", "rad", "largest required tilt (so far, for a stopped row)"),
    Field("thrust", "N", "largest required thrust"),
    Field("altitude", "m", "lowest reference altitude"),
    Field("outside", "-", "1 if the row was stopped outside the limits"),
))
BO = BALANCE.index


@inline
def _track(worst: float, value: float, larger: bool) -> float:
    """Numpy's max (``larger``) or min along a row: a NaN anywhere makes it NaN."""
    if worst != worst or value != value:
        return math.nan
    return max(worst, value) if larger else min(worst, value)


SLACK = 1e-9
"""Relative slack of the bound check: far above the rounding of the exact balance (≈ 1e-15)."""


@inline
def _surely_inside(r, horizon, ref, plant, dist, air, tilt_limit, thrust_limit, altitude):
    """True if episode ``r`` is inside the limits at every time, by bounds alone.

    Over the whole horizon: the reference acceleration per axis is at most Σ|A|ω², the gusts
    at most Σ|amplitude|, the mass m or m·scale; the worst combination of those (and of the
    constant wind and moving air, on or off) bounds the required tilt and thrust, and the
    sinusoids bound the lowest altitude. Where the bounds clear the limits with
    :data:`SLACK` to spare, every exactly computed point does too, and the row is inside
    without evaluating its grid; otherwise (or for anything non-finite) the caller evaluates
    it point by point. A filter only: it never decides a row the exact balance would decide
    otherwise.
    """
    acc = np.zeros(3)
    for a in range(3):
        for k in range(N_SINES):
            j = R.SINES + 3 * k
            acc[a] += abs(ref[r, a, j]) * ref[r, a, j + 1] * ref[r, a, j + 1]
    low = ref[r, 2, R.OFFSET] + min(0.0, ref[r, 2, R.RATE] * horizon)
    if ref[r, 2, R.STEP_TIME] < horizon:
        low += min(0.0, ref[r, 2, R.STEP_HEIGHT])
    for k in range(N_SINES):
        low -= abs(ref[r, 2, R.SINES + 3 * k])
    m0 = plant[r, P.MASS]
    scaled = m0 * dist[r, D.MASS_SCALE] if dist[r, D.MASS_TIME] <= horizon else m0
    m_lo, m_hi = min(m0, scaled), max(m0, scaled)
    push = np.empty(3)
    for a in range(3):
        gust = 0.0
        for k in range(N_GUST_SINES):
            gust += abs(dist[r, D.GUST + (a * N_GUST_SINES + k) * 3])
        push[a] = abs(dist[r, D.WIND + a]) + gust + abs(air[r, a])
    g = plant[r, P.G]
    fx = m_hi * acc[0] + push[0]
    fy = m_hi * acc[1] + push[1]
    fz_lo = m_lo * (g - acc[2]) - push[2]
    fz_hi = m_hi * (g + acc[2]) + push[2]
    h = math.sqrt(fx * fx + fy * fy)
    if not (math.isfinite(h) and math.isfinite(fz_hi) and math.isfinite(low) and fz_lo > 0.0):
        return False
    return (ieee.atan2(h, fz_lo) <= tilt_limit * (1.0 - SLACK)
            and math.sqrt(h * h + fz_hi * fz_hi) <= thrust_limit * (1.0 - SLACK)
            and low >= altitude * (1.0 + SLACK))


@kernel
def _balance_row(r, t, ref, plant, dist, air, thrust_max, limits, out):
    """The force balance of episode ``r`` over the grid ``t``, 16 time points at a time.

    Each term is the closed loop's own: the reference (reference_block), the payload
    (payload_scales), the force wind and gusts (external_force_times), the moving air's
    equivalent force ``air[r]`` in its window; the arithmetic is numpy's in
    :func:`requirement`'s first form, in the same order, so the numbers are the same.
    """
    coeffs = np.empty((4, REF_SIZE, LANES))
    for a in range(4):
        for j in range(REF_SIZE):
            for v in range(LANES):
                coeffs[a, j, v] = ref[r, a, j]
    rb = np.empty((3, 4, LANES))
    tt = np.empty(LANES)
    f = np.empty((3, LANES))
    row = dist[r]
    m0, g = plant[r, P.MASS], plant[r, P.G]
    wx, wy, wz = air[r, 0], air[r, 1], air[r, 2]
    on, off = dist[r, D.WIND_ON], dist[r, D.WIND_OFF]
    stop = limits[BL.STOP] != 0.0
    tilt_limit = limits[BL.TILT]
    thrust_limit = limits[BL.THRUST_SHARE] * thrust_max[r]
    tilt_worst, thrust_worst, low = -math.inf, -math.inf, math.inf
    out[r, BO.OUTSIDE] = 0.0
    if stop and _surely_inside(r, t[-1], ref, plant, dist, air, tilt_limit, thrust_limit,
                               limits[BL.ALTITUDE]):
        out[r, BO.TILT] = math.nan  # not computed: bounded, and the bound is inside
        out[r, BO.THRUST] = math.nan
        out[r, BO.ALTITUDE] = math.nan
        return
    fh = np.empty(LANES)
    fzs = np.empty(LANES)
    thrusts = np.empty(LANES)
    # tan of the tilt limit with room for its own rounding and atan2's (< 1 ulp each): a point
    # clearly inside or outside needs no atan2; one near the limit is decided by it.
    tan_lo = ieee.tan(tilt_limit) * (1.0 - SLACK)
    tan_hi = ieee.tan(tilt_limit) * (1.0 + SLACK)
    for c0 in range(0, t.shape[0], LANES):
        lanes = min(LANES, t.shape[0] - c0)
        for v in range(lanes):
            tt[v] = t[c0 + v]
        reference_block(coeffs, tt, rb, lanes)
        external_force_times(row, tt, f, lanes)
        for v in range(lanes):  # arithmetic only: vectorised
            tv = tt[v]
            scale, _ = payload_scales(dist, r, tv, 1.0, 1.0)
            mass = m0 * scale
            fx = mass * rb[2, 0, v]
            fy = mass * rb[2, 1, v]
            fz = mass * rb[2, 2, v] + mass * g
            fx, fy, fz = fx - f[0, v], fy - f[1, v], fz - f[2, v]
            blowing = 1.0 if on <= tv < off else 0.0
            fx, fy, fz = fx - blowing * wx, fy - blowing * wy, fz - blowing * wz
            fh[v] = math.sqrt(fx * fx + fy * fy)
            fzs[v] = fz
            thrusts[v] = math.sqrt(fx * fx + fy * fy + fz * fz)
        if stop:
            for v in range(lanes):
                h, fz = fh[v], fzs[v]
                if fz > 0.0 and h <= tan_lo * fz:
                    tilt_ok = True  # surely ≤ the limit: atan2 would say so too
                elif fz > 0.0 and h >= tan_hi * fz:
                    tilt_ok = False
                else:
                    tilt_ok = ieee.atan2(h, fz) <= tilt_limit
                if not (tilt_ok and thrusts[v] <= thrust_limit
                        and rb[0, 2, v] >= limits[BL.ALTITUDE]):
                    out[r, BO.OUTSIDE] = 1.0
                    break
            if out[r, BO.OUTSIDE] != 0.0:
                break
        else:
            for v in range(lanes):
                tilt_worst = _track(tilt_worst, ieee.atan2(fh[v], fzs[v]), True)
                thrust_worst = _track(thrust_worst, thrusts[v], True)
                low = _track(low, rb[0, 2, v], False)
    # A stopped (inside-mode) row's worst values are not computed.
    out[r, BO.TILT] = math.nan if stop else tilt_worst
    out[r, BO.THRUST] = math.nan if stop else thrust_worst
    out[r, BO.ALTITUDE] = math.nan if stop else low


def _balance(t, ref, plant, dist, air, thrust_max, limits, out):
    for r in nb.prange(ref.shape[0]):
        _balance_row(np.int64(r), t, ref, plant, dist, air, thrust_max, limits, out)


_balance_serial, _balance_parallel = serial_and_parallel(_balance)


def _balanced(spec: EpisodeSpec, duration: float, grid_dt: float, limits: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r} is invalid; valid: finite > 0 s")
    t = np.arange(0.0, duration + 0.5 * grid_dt, grid_dt)
    balance = Balance(t=t,
                      thrust_max=4.0 * spec.plant[:, P.B] * spec.plant[:, P.OMEGA_MAX] ** 2,
                      air_trim=trim_table())
    for kind in KINDS:
        kind.authority(spec, balance)
    out = np.empty((spec.n, BALANCE.size))
    run = _balance_parallel if spec.n >= PARALLEL_MIN_BATCH else _balance_serial
    run(t, np.ascontiguousarray(spec.ref), np.ascontiguousarray(spec.plant),
        np.ascontiguousarray(spec.dist), np.ascontiguousarray(balance.air_force),
        np.ascontiguousarray(balance.thrust_max), limits, out)
    return out, balance.thrust_max


def requirement(spec: EpisodeSpec, duration: float, grid_dt: float = GRID_DT) -> Requirement:
    """The force balance of every episode in ``spec`` over ``[0, duration]`` s."""
    out, thrust_max = _balanced(spec, duration, grid_dt, LIMITS.pack(stop=0.0))
    return Requirement(tilt=out[:, BO.TILT], thrust=out[:, BO.THRUST], thrust_max=thrust_max,
                       min_altitude=out[:, BO.ALTITUDE])


def inside(spec: EpisodeSpec, duration: float, max_tilt: float,
           grid_dt: float = GRID_DT) -> np.ndarray:
    """:meth:`Requirement.inside` of ``requirement(spec, duration)`` ``(n,)`` bool.

    Each row stops at its first point outside: a rejected draw costs only what it takes to
    find that point.
    """
    out, _ = _balanced(spec, duration, grid_dt, LIMITS.pack(
        stop=1.0, tilt=TILT_MARGIN * max_tilt, thrust_share=THRUST_MARGIN,
        altitude=MIN_ALTITUDE))
    return out[:, BO.OUTSIDE] == 0.0
