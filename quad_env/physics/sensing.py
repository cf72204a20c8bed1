"""The measurement model between the plant and everything that reads it (docs/model.md, Sensing).

Nothing flies on the true state: the IBS, the observation every contender reads, and so each
compensator, read *measured* state — the true state delayed, biased and noisy:

* **estimator outputs** — position, velocity (a state estimator fusing GNSS/vision/mocap with
  the IMU) and attitude: white noise sampled at the estimator's output rate, the control
  period (50 Hz), and held in between; a constant bias per episode; position and velocity
  delayed by the estimator's latency, attitude by the IMU's;
* **IMU** — gyro (the Euler rates φ̇, θ̇, ψ̇, which this model's rotational equations use as
  body rates) and accelerometer (specific force ``Rᵀ(a + g e_z)`` in the body frame, ``a``
  the mean acceleration over each physics step): white noise at every physics step (the IMU
  rate, 500 Hz), a bias per episode, delayed by the IMU's latency.

The rotor speeds the IBS reads for its gyroscopic term are the ESC telemetry's: exact. The
reward, the termination check and every score use the true state.

Each episode draws its grade — noise deviations, biases (per axis, a random sign) and
latencies — from ranges of its scenario (the :data:`SENSING` kind, drawn last, only in
families that have sensing); the noise itself is counter-based (:mod:`quad_env.physics.noise`)
from a per-episode key: seeds reproduce, a batch equals a loop, and every CPU draws the same
numbers. A family without sensing measures the true state exactly (the paper's runs).
"""

from __future__ import annotations

import numpy as np

from quad_env.jit import inline
from quad_env.layout import Field, Layout
from quad_env.physics.disturbance.kind import Kind, Setting
from quad_env.physics.dynamics import S, rotation_entries
from quad_env.physics.noise import KEY_LIMIT, gaussian_pair

HISTORY = 64
"""Physics steps of true state a vehicle keeps for the latencies (the longest is one less); a
power of two, so that step k's slot is ``k & (HISTORY − 1)`` (k mod HISTORY, also for k < 0)."""
SLOT_MASK = HISTORY - 1
MAX_LATENCY = 0.12
"""Longest latency a scenario may draw [s] (at the 2 ms physics step, under HISTORY steps)."""
GROUPS = ("position", "velocity", "attitude", "rate", "accel")
UNITS = ("m", "m/s", "rad", "rad/s", "m/s²")

MEAS = Layout("MS", (
    Field("position", "m", "x, y, z (world, z up)", 3),
    Field("velocity", "m/s", "ẋ, ẏ, ż", 3),
    Field("attitude", "rad", "φ, θ, ψ", 3),
    Field("rate", "rad/s", "gyro: φ̇, θ̇, ψ̇", 3),
    Field("accel", "m/s²", "accelerometer: specific force, body frame", 3,
          ("accel_x", "accel_y", "accel_z")),
))
"""One measurement (or one true sample of what is measured) of a vehicle."""
MS = MEAS.index
MEAS_SIZE = MEAS.size
SENSE = Layout("SE", (
    Field("on", "-", "1 if the episode has sensing, else 0 (true state measured exactly)"),
    Field("key", "-", "the episode's noise key (an integer below 2**52)"),
    *(Field(f"{g}_noise", u, f"white noise deviation, {g}") for g, u in zip(GROUPS, UNITS,
                                                                           strict=True)),
    *(Field(f"{g}_bias", u, f"constant bias per axis, {g}", 3) for g, u in zip(GROUPS, UNITS,
                                                                              strict=True)),
    # Seconds as an episode draws them; whole physics steps in the closed loop's rows, once
    # latency_steps has converted them (the loop reads steps).
    Field("estimator_delay", "s, then steps", "position and velocity latency"),
    Field("imu_delay", "s, then steps", "attitude, gyro and accelerometer latency"),
))
"""A vehicle's drawn sensing grade (``EpisodeSpec.sense``)."""
SE = SENSE.index
SENSE_SIZE = SENSE.size


# --- the scenario side: what an episode draws ----------------------------------------------------
FIELDS = tuple(f"{g}_{what}" for what in ("noise", "bias") for g in GROUPS) + (
    "estimator_latency", "imu_latency")
"""The scenario's sensing fields (ranges, drawn uniformly per episode)."""
PARAMS = Layout("SNP", tuple(Field(name, "", f"Scenario.{name} range", 2) for name in FIELDS))
SNP = PARAMS.index
VARIATES = Layout("SNV", (
    *(Field(f"{g}_noise", u, "") for g, u in zip(GROUPS, UNITS, strict=True)),
    *(Field(f"{g}_bias", u, "", 3) for g, u in zip(GROUPS, UNITS, strict=True)),
    Field("estimator_latency", "s", ""),
    Field("imu_latency", "s", ""),
    Field("key", "-", ""),
))
SNV = VARIATES.index


@inline
def draw(rng, n, p, v):
    """Noise deviations, then signed biases (magnitude in range, sign ±), latencies, key."""
    for g in range(5):
        u = rng.uniform(p[SNP.POSITION_NOISE + 2 * g], p[SNP.POSITION_NOISE + 2 * g + 1],
                        size=n)
        for i in range(n):
            v[i, SNV.POSITION_NOISE + g] = u[i]
    for g in range(5):
        lo, hi = p[SNP.POSITION_BIAS + 2 * g], p[SNP.POSITION_BIAS + 2 * g + 1]
        size = rng.uniform(lo, hi, size=(n, 3))
        sign = rng.integers(0, 2, size=(n, 3))
        for i in range(n):
            for a in range(3):
                v[i, SNV.POSITION_BIAS + 3 * g + a] = size[i, a] if sign[i, a] else -size[i, a]
    for j, col in ((SNP.ESTIMATOR_LATENCY, SNV.ESTIMATOR_LATENCY),
                   (SNP.IMU_LATENCY, SNV.IMU_LATENCY)):
        u = rng.uniform(p[j], p[j + 1], size=n)
        for i in range(n):
            v[i, col] = u[i]
    key = rng.integers(0, KEY_LIMIT, size=n)
    for i in range(n):
        v[i, SNV.KEY] = float(key[i])


class Sensing(Kind):
    """Measurement noise, bias and latency (:data:`FIELDS`); no authority margin.

    Drawn last, and only where a family has sensing, so that every other family keeps its
    episodes. ``apply`` fills the episodes' :data:`SENSE` rows (``spec.sense``); the physics
    step in the episode's latency is fixed by the loop's rate, so the rows hold latencies in
    seconds until :func:`latency_steps` converts them.
    """

    def active(self, s) -> bool:
        return any(getattr(s, name) != (0.0, 0.0) for name in FIELDS)

    def random(self, s) -> bool:
        return self.active(s)  # the noise itself differs with every seed

    def pack(self, s):
        return PARAMS.pack(**{name: getattr(s, name) for name in FIELDS})

    def apply(self, s, v, spec, start):
        out = spec.sense
        out[:, SE.ON] = 1.0
        out[:, SE.KEY] = v[:, SNV.KEY]
        out[:, SE.POSITION_NOISE:SE.POSITION_NOISE + 5] = v[:, SNV.POSITION_NOISE:
                                                           SNV.POSITION_NOISE + 5]
        out[:, SE.POSITION_BIAS:SE.POSITION_BIAS + 15] = v[:, SNV.POSITION_BIAS:
                                                          SNV.POSITION_BIAS + 15]
        out[:, SE.ESTIMATOR_DELAY] = v[:, SNV.ESTIMATOR_LATENCY]
        out[:, SE.IMU_DELAY] = v[:, SNV.IMU_LATENCY]

    def check(self, s) -> None:
        """Raise a one-line ValueError for a latency range beyond :data:`MAX_LATENCY`."""
        for name in ("estimator_latency", "imu_latency"):
            lo, hi = getattr(s, name)
            if hi > MAX_LATENCY:
                raise ValueError(f"Scenario.{name} = {(lo, hi)!r} is invalid; valid: "
                                 f"latencies in [0, {MAX_LATENCY}] s")


_DOCS = {
    "position_noise": "White noise deviation of the estimated position [m], drawn per "
                      "episode; held over each control period (the estimator's output rate).",
    "velocity_noise": "Velocity estimate noise deviation [m/s] (held over the control period).",
    "attitude_noise": "Attitude estimate noise deviation [rad] (held over the control period).",
    "rate_noise": "Gyro noise deviation [rad/s], at every physics step (the IMU rate).",
    "accel_noise": "Accelerometer noise deviation [m/s²], at every physics step.",
    **{f"{g}_bias": f"Magnitude of the constant {g} bias per axis [{u}] (a random sign per "
                    "axis)." for g, u in zip(GROUPS, UNITS, strict=True)},
    "estimator_latency": "Latency of the position and velocity estimates [s] (≤ 0.12 s, in "
                         "physics steps).",
    "imu_latency": "Latency of the attitude, gyro and accelerometer [s].",
}
SENSING = Sensing("sensing", {
    name: Setting((0.0, 0.0), _DOCS[name],
                  listed=name in ("position_noise", "velocity_noise", "estimator_latency"))
    for name in FIELDS}, PARAMS, VARIATES, draw)


def latency_steps(sense: np.ndarray, physics_dt: float) -> np.ndarray:
    """``sense`` rows ``(n, SENSE_SIZE)`` with their latencies [s] as whole physics steps.

    Rounded to the nearest step of ``physics_dt`` [s] (a copy; rows without sensing keep 0).
    """
    out = np.array(sense, dtype=np.float64)
    for slot in (SE.ESTIMATOR_DELAY, SE.IMU_DELAY):
        steps = np.rint(out[:, slot] / physics_dt)
        if np.any(steps >= HISTORY) or np.any(steps < 0):
            raise ValueError(f"latencies must lie in [0, {(HISTORY - 1) * physics_dt:g}] s at "
                             f"a {physics_dt:g} s physics step; got {out[:, slot].max():g} s")
        out[:, slot] = steps
    return out


# --- the loop side: the compiled measurement ----------------------------------------------------
FLOWN = 12
"""Entries of a measurement the IBS reads: position, velocity, attitude and the gyro (it takes
the rotor speeds from the ESCs; the accelerometer is only observed)."""
MEASURED_STATE = np.array([S.X, S.Y, S.Z, S.DX, S.DY, S.DZ, S.PHI, S.THETA, S.PSI,
                           S.DPHI, S.DTHETA, S.DPSI], dtype=np.int64)
"""The state entry each of the first :data:`FLOWN` entries of a measurement is of."""

@inline
def truths_into(s, vel_before, h, g, out, n):
    """What lanes ``0…n−1`` of a block ``s (20, lanes)`` truly are, into ``out (15, lanes)``.

    ``vel_before (3, lanes)``: the velocities [m/s] before the physics step of ``h`` [s] that
    ended here. One loop over the lanes that vectorises (no call in it).

    The accelerometer's specific force is the mean acceleration over the physics step that
    ended here, ``(v − vel_before)/h`` [m/s²], plus g e_z (``g (lanes,)`` [m/s²]), in the body
    frame: Rᵀ (a + g e_z).
    """
    for j in range(FLOWN):
        row = MEASURED_STATE[j]
        for v in range(n):
            out[j, v] = s[row, v]
    for v in range(n):
        ax = (s[S.DX, v] - vel_before[0, v]) / h
        ay = (s[S.DY, v] - vel_before[1, v]) / h
        az = (s[S.DZ, v] - vel_before[2, v]) / h + g[v]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(
            s[S.PHI, v], s[S.THETA, v], s[S.PSI, v])
        out[MS.ACCEL, v] = r00 * ax + r10 * ay + r20 * az
        out[MS.ACCEL + 1, v] = r01 * ax + r11 * ay + r21 * az
        out[MS.ACCEL + 2, v] = r02 * ax + r12 * ay + r22 * az


# The loop-side functions take the batch arrays and a row index, not row views: a view's
# reference count would cost an atomic pair per call, at every physics step of every vehicle.


@inline
def estimator_noise(sense, r, period, zs, v):
    """Row ``r``'s estimator noise (standard normal) of control period ``period``: zs[v, :9].

    Held over the period: the same for every physics step of it, so a loop draws it once.
    """
    key = np.int64(sense[r, SE.KEY])
    for p in range(5):
        zs[v, 2 * p], b = gaussian_pair(key, period, 2 * p)
        if p < 4:
            zs[v, 2 * p + 1] = b


GYRO_COMPONENT = 10
"""The noise counter component of the first of the gyro's two normal pairs of a physics step
(the second's is 2 more): its three normals in ``z[9:12]``, the spare ``z[12]`` the
accelerometer's x."""


@inline
def gyro_noise(sense, r, step, zs, v):
    """Row ``r``'s gyro standard-normal noise of physics step ``step``, into ``zs[v, 9:13]``."""
    key = np.int64(sense[r, SE.KEY])
    for p in range(2):
        zs[v, 9 + 2 * p], zs[v, 10 + 2 * p] = gaussian_pair(key, step, GYRO_COMPONENT + 2 * p)


@inline
def measure_flown(sense, hist, r, step, zs, v, out):
    """What row ``r``'s IBS reads at physics step ``step``: the first :data:`FLOWN` of ``out``.

    :func:`measure` is this plus the accelerometer's entries, so the two agree by construction.

    ``sense (n, SENSE_SIZE)``, ``hist (n, HISTORY, 15)``: the batch's; ``zs[v]`` holds the
    period's :func:`estimator_noise` in ``[:9]`` and the step's :func:`gyro_noise` in
    ``[9:13]`` (the closed loop draws the latter for a block of lanes at once,
    :func:`quad_env.physics.noise.gaussian_pairs_block`).
    """
    pv = (step - np.int64(sense[r, SE.ESTIMATOR_DELAY])) & SLOT_MASK
    imu = (step - np.int64(sense[r, SE.IMU_DELAY])) & SLOT_MASK
    for j in range(FLOWN):
        group = j // 3
        slot = pv if group < 2 else imu
        out[j] = (hist[r, slot, j] + sense[r, SE.POSITION_BIAS + j]
                  + sense[r, SE.POSITION_NOISE + group] * zs[v, j])


@inline
def measure(sense, hist, r, step, n_sub, meas, zs, v):
    """Row ``r``'s measurement of physics step ``step`` from its history, into ``meas[r]``.

    ``sense (n, SENSE_SIZE)``: the rows' :data:`SENSE` (latencies in steps); ``hist (n,
    HISTORY, 15)``: their true samples, step k in slot k mod HISTORY; ``zs[v]`` scratch (15).
    Estimator noise is held over each control period of ``n_sub`` physics steps; the IMU's
    changes every step.
    """
    # Counter components: the estimator's 0–9 of its control period, the IMU's 10–15 of its
    # physics step (period · 16 + c never meets step · 16 + c', c ≠ c'). The first FLOWN
    # entries are what the IBS reads; the accelerometer's pair 14 (with z[12], the second of
    # the gyro's pair 12) completes the row.
    estimator_noise(sense, r, step // n_sub, zs, v)
    gyro_noise(sense, r, step, zs, v)
    measure_flown(sense, hist, r, step, zs, v, meas[r])
    imu = (step - np.int64(sense[r, SE.IMU_DELAY])) & SLOT_MASK
    zs[v, 13], zs[v, 14] = gaussian_pair(np.int64(sense[r, SE.KEY]), step, 14)
    for j in range(FLOWN, MEAS_SIZE):
        meas[r, j] = (hist[r, imu, j] + sense[r, SE.POSITION_BIAS + j]
                      + sense[r, SE.POSITION_NOISE + j // 3] * zs[v, j])


@inline
def record_truth(hist, r, step, truths, v):
    """Keep column ``v`` of ``truths (15, lanes)`` as step ``step`` of row ``r``'s history."""
    slot = step & SLOT_MASK
    for j in range(MEAS_SIZE):
        hist[r, slot, j] = truths[j, v]


@inline
def fill_history(hist, sample):
    """A history ``(HISTORY, 15)`` that has always been ``sample``: the start of an episode."""
    for k in range(HISTORY):
        for j in range(MEAS_SIZE):
            hist[k, j] = sample[j]


def start_sample(state0: np.ndarray, thrust_coefficient: float, mass: float) -> np.ndarray:
    """True measurement rows ``(n, 15)`` of start states ``(n, 20)``: the episode's history.

    At rest or on the reference, a start state's rotors produce the force its attitude was
    built for (quad_env.episodes): the accelerometer reads that thrust per kilogram along body
    z, ``b·ΣΩᵢ²/m`` with the nominal ``thrust_coefficient`` b [N·s²] and ``mass`` m [kg].
    """
    x = np.asarray(state0, dtype=np.float64)
    out = np.zeros((x.shape[0], MEAS.size))
    out[:, MS.POSITION:MS.POSITION + 3] = x[:, [S.X, S.Y, S.Z]]
    out[:, MS.VELOCITY:MS.VELOCITY + 3] = x[:, [S.DX, S.DY, S.DZ]]
    out[:, MS.ATTITUDE:MS.ATTITUDE + 3] = x[:, [S.PHI, S.THETA, S.PSI]]
    out[:, MS.RATE:MS.RATE + 3] = x[:, [S.DPHI, S.DTHETA, S.DPSI]]
    omega = x[:, S.OMEGA:S.OMEGA + 4]
    out[:, MS.ACCEL + 2] = thrust_coefficient * (omega * omega).sum(axis=1) / mass
    return out
