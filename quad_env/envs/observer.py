"""The disturbance observer (DOB): its model, gains and compiled update (docs/model.md).

The observer is the field's model-based answer to unknown forces; it lives here, beside the
observation it reads, so that the env can run it inside the loop as the base of a residual
(``TrackingTask(base="dob")``) and the compensator :class:`baselines.dob.DisturbanceObserver`
can run it in the slot — one implementation.

The observer inverts the nominal translational and yaw dynamics of the plant,

    m p̈ = F_rotor − m g e_z + d,        d/dt (Izz ψ̇ + J_TP Ω_r) = U4 + (Ixx − Iyy) φ̇ θ̇ + d_ψ,

with F_rotor = U1·R(φ, θ, ψ)e_z the world-frame rotor force of the *applied* (rotor-clipped)
IBS command, Ω_r = Σ s_i Ω_i the rotors' net speed for that command (the nominal mixer), and
d, d_ψ everything the nominal model misses: wind force, gusts, a payload (−Δm (p̈ + g e_z)),
thrust and torque coefficient errors, the aerodynamics of moving air. Over each control
period Δt it forms one raw sample from the ``extended`` observation alone,

    Δv = Δė + ½ (a_ref,k + a_ref,k−1) Δt          (the reference velocity is not observed)
    d_k = m Δv/Δt − ½ (F_k + F_k−1) + m g e_z      (the mean applied rotor force)
    d_ψ,k = Δ(Izz ψ̇ + J_TP Ω_r)/Δt − ½ (U4,k + U4,k−1) − ½ (Ixx − Iyy)(φ̇θ̇_k + φ̇θ̇_k−1),

or — the observer's filter on the accelerometer (``source="accelerometer"``; the env's base
``"dob-imu"``, the contender of the same name) — the force sample from the ``imu`` observation,

    d_k = R(φ, θ, ψ)(m a_spec,k − U1,k e_z)          (a_spec: the accelerometer, body frame)

— everything the nominal model m p̈ = U1 R e_z − m g e_z misses, with the accelerometer's
noise rather than a differenced velocity's; the yaw channel is the same in both. It then
filters each channel with d̂_k = d̂_k−1 + (1 − e^{−Δt/τ})(d_k − d̂_k−1) and cancels a share k
of the estimate through the slot: ΔF = −k d̂, ΔMψ = −k d̂_ψ, clipped to the action range; a
downward ΔFz is further limited so that the commanded thrust keeps a floor
(:attr:`DOBGains.thrust_floor`).

Because F_k is the command the rotors were actually given, a rotor at its limit cannot wind
the estimate up: the estimate stays the force the plant meets, and the clipped slot leaves
the rest to the IBS's integrators. The observer needs nothing the learned residual cannot
have: the ``extended`` observation (``quad_env.envs.task``) is offered to every contender. The
kernel is plain arithmetic and ``sqrt`` (correctly rounded; α is computed once with the C
library's ``expm1``), no numpy ufunc whose SIMD path depends on the CPU: the same actions bit
for bit on every x86-64 machine with glibc's FMA builds (docs/reproducibility.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from quad_env.envs.observation import OBS_EXTENDED, OBS_IMU, OBS_INDEX
from quad_env.jit import inline, kernel
from quad_env.layout import Field, Layout
from quad_env.physics import ieee
from quad_env.physics.dynamics import rotation_row


@dataclass(frozen=True)
class Source:
    """Where the observer's force sample comes from.

    Attributes:
        name: ``velocity`` or ``accelerometer``.
        observation: the observation mode it reads (quad_env.envs.observation).
        width: that mode's entries.
        contender: the observer's name in the slot and as the env's in-loop base.
        code: its packed value (:data:`MODEL` field ``source``).
    """

    name: str
    observation: str
    width: int
    contender: str
    code: float


SOURCES = {s.name: s for s in (Source("velocity", "extended", OBS_EXTENDED, "dob", 0.0),
                               Source("accelerometer", "imu", OBS_IMU, "dob-imu", 1.0))}
"""The force samples: the differenced velocity (``dob``, reads ``extended``, 28 entries) or
the accelerometer (``dob-imu``, reads ``imu``, 31)."""
_PHI, _THETA, _PSI = OBS_INDEX["phi"], OBS_INDEX["theta"], OBS_INDEX["psi"]
"""Attitude φ, θ, ψ [rad]."""
_ACCEL = OBS_INDEX["accel_x"]
"""Accelerometer specific force, body frame [m/s²] (three entries from here)."""
_DE = OBS_INDEX["de_x"]
"""ė for x, y, z [m/s] (three entries from here)."""
_DPHI, _DTHETA, _DPSI = OBS_INDEX["dphi"], OBS_INDEX["dtheta"], OBS_INDEX["dpsi"]
"""Euler rates φ̇, θ̇, ψ̇ [rad/s]."""
_REF_ACC = OBS_INDEX["ref_ddx"]
"""Reference acceleration ẍ_d, ÿ_d, z̈_d [m/s²] (three entries from here)."""
_U1 = OBS_INDEX["ibs_thrust_minus_weight"]
"""Applied U1 − m g [N]; then U2, U3, U4 [N·m]."""
_U4 = OBS_INDEX["ibs_yaw_torque"]
_PREV_ACTION_Z = OBS_INDEX["prev_action_z"]
"""Previous action, z channel [-]."""
_ROTOR_FORCE = OBS_INDEX["rotor_force_x"]
"""World-frame rotor force U1·R e_z of the applied command [N] (three entries from here)."""

_SPIN = (1.0, -1.0, 1.0, -1.0)
"""Rotor spin signs s_i (quad_env.physics.dynamics.SPIN): Ω_r = Σ s_i Ω_i."""

NOISE_WINDOW = 1.0
"""Time constant of the force innovation's running mean square [s] (the noise guard)."""
MEMORY = Layout("M", (
    Field("de", "m/s", "the previous sample's ė (x, y, z)", 3),
    Field("acc", "m/s²", "its reference acceleration", 3),
    Field("f", "N", "its world-frame rotor force", 3),
    Field("yaw", "kg·m²/s", "its yaw angular momentum of body and rotors"),
    Field("u4", "N·m", "its applied U4"),
    Field("gyro", "N·m", "its (Ixx − Iyy)φ̇θ̇"),
    Field("innovation", "N²", "running mean square of the force innovation d_k − d̂ (x, y, z)",
          3),
))
"""Per-row memory of the observer between calls."""
M = MEMORY.index
MODEL = Layout("DP", (
    Field("mass", "kg", "nominal mass m"),
    Field("gravity", "m/s²", "g"),
    Field("ixx", "kg·m²", "Ixx"),
    Field("iyy", "kg·m²", "Iyy"),
    Field("izz", "kg·m²", "Izz"),
    Field("dt", "s", "control period Δt"),
    Field("jtp", "kg·m²", "rotor inertia J_TP"),
    Field("b", "N·s²", "thrust factor b"),
    Field("d", "N·m·s²", "drag factor d"),
    Field("arm", "m", "arm length l"),
    Field("alpha", "-", "filter weights 1 − e^{−Δt/τ} for x, y, z, ψ", 4),
    Field("out", "1/N, 1/(N·m)", "−k / action_scale for x, y, z, ψ: estimate → action", 4),
    Field("floor", "N", "smallest commanded thrust the observer's downward ΔFz may leave"),
    Field("scale_z", "N", "the z channel's action scale"),
    Field("source", "-", "the force sample: 0 the differenced velocity, 1 the accelerometer"),
    Field("bound", "N", "largest |d̂| of each force channel (inf: no bound)"),
    Field("noise_ref", "N", "RMS force innovation above which the bandwidth falls (inf: never)"),
    Field("noise_alpha", "-", "weight 1 − e^{−Δt/1 s} of the innovation's running mean square"),
))
"""The packed model and gains the observer's kernel reads."""
DP = MODEL.index


@kernel
def _rotor_momentum(o, p) -> float:
    """J_TP Ω_r of the applied command: Ω_i from U through the nominal mixer (mixer.mix_row)."""
    b, d, arm = p[DP.B], p[DP.D], p[DP.ARM]
    base = (o[_U1] + p[DP.MASS] * p[DP.GRAVITY]) / (4.0 * b)
    roll = o[_U1 + 1] / (2.0 * b * arm)
    pitch = o[_U1 + 2] / (2.0 * b * arm)
    yaw = o[_U4] / (4.0 * d)
    w = (base + pitch - yaw, base - roll + yaw, base - pitch - yaw, base + roll + yaw)
    omega_r = 0.0
    for i in range(4):
        omega_r += _SPIN[i] * math.sqrt(max(w[i], 0.0))
    return p[DP.JTP] * omega_r


@inline
def _accelerometer_force(o, m, g, rot, out) -> None:
    """The accelerometer's force sample R(φ, θ, ψ)(m a_spec − U1 e_z) [N, world].

    Of one ``imu`` observation row ``o`` into ``out (3,)``, for nominal mass ``m`` [kg] and
    ``g`` [m/s²]; ``rot (3, 3)`` is scratch.
    """
    rotation_row(o[_PHI], o[_THETA], o[_PSI], rot)
    bx, by = m * o[_ACCEL], m * o[_ACCEL + 1]
    bz = m * o[_ACCEL + 2] - (o[_U1] + m * g)
    for a in range(3):
        out[a] = rot[a, 0] * bx + rot[a, 1] * by + rot[a, 2] * bz


@kernel
def _accelerometer_forces(obs, m, g, out) -> None:
    rot = np.empty((3, 3))
    for r in range(obs.shape[0]):
        _accelerometer_force(obs[r], m, g, rot, out[r])


def accelerometer_force(obs: np.ndarray, model: NominalModel) -> np.ndarray:
    """The accelerometer's force sample ``(n, 3)`` [N, world frame] of ``imu`` rows.

    ``obs (n, ≥ 31)`` float64: what the observer's accelerometer source filters.

    Raises:
        ValueError: for an array that is not float64 ``(n, ≥ 31)``.
    """
    if not (isinstance(obs, np.ndarray) and obs.dtype == np.float64 and obs.ndim == 2
            and obs.shape[1] >= OBS_IMU):
        raise ValueError(f"accelerometer_force needs float64 imu rows (n, ≥ {OBS_IMU}); got "
                         f"{getattr(obs, 'shape', type(obs))}")
    out = np.empty((obs.shape[0], 3))
    _accelerometer_forces(obs, model.mass, model.gravity, out)
    return out


@kernel
def _observe(obs, rows, memory, estimate, count, p, out) -> int:
    """One control step of ``rows``: update their estimates and write their actions.

    ``obs`` and ``out`` are indexed by row like the state arrays. Returns the first of the
    rows holding NaN/inf (nothing is updated then), else −1.
    """
    accelerometer = p[DP.SOURCE] == 1.0
    width = OBS_IMU if accelerometer else OBS_EXTENDED
    for k in range(rows.shape[0]):
        r = rows[k]
        for j in range(width):
            if not math.isfinite(obs[r, j]):
                return r
    m, g, dt = p[DP.MASS], p[DP.GRAVITY], p[DP.DT]
    rot = np.empty((3, 3))
    sample = np.empty(3)
    for k in range(rows.shape[0]):
        r = rows[k]
        o = obs[r]
        mem = memory[r]
        gyro = (p[DP.IXX] - p[DP.IYY]) * o[_DPHI] * o[_DTHETA]
        body = p[DP.IZZ] * o[_DPSI]
        # Angular momentum about z of body and rotors: the full plant's inertial counter-torque
        # −J_TP Ω̇_r gives a yaw step ≈ 11× its one-period impulse at hover.
        yaw = body + _rotor_momentum(o, p)
        if count[r] == 0:
            # The first observation only starts the history. At reset the env reports no
            # applied command (U = 0); the rotors do turn, all at one speed (the start state's
            # trim), so U4 = 0 and Ω_r = 0 are right, the rotor force of 0 is not.
            for c in range(4):
                out[r, c] = 0.0
            yaw = body
        else:
            if count[r] == 1:
                # Hence the first sample holds the current rotor force over the whole period.
                for a in range(3):
                    mem[M.F + a] = o[_ROTOR_FORCE + a]
            if accelerometer:
                _accelerometer_force(o, m, g, rot, sample)
            for a in range(3):
                if accelerometer:
                    raw = sample[a]
                else:
                    dv = o[_DE + a] - mem[M.DE + a] + 0.5 * (o[_REF_ACC + a]
                                                              + mem[M.ACC + a]) * dt
                    raw = m * dv / dt - 0.5 * (o[_ROTOR_FORCE + a] + mem[M.F + a])
                    if a == 2:
                        raw += m * g
                # Guards (both off by default, then this is d̂ += α (d − d̂) exactly): the
                # bandwidth falls as the innovation's RMS rises above noise_ref (the Kalman
                # trade-off), and |d̂| is bounded so that one bad sample cannot tilt the vehicle.
                innovation = raw - estimate[r, a]
                weight = p[DP.ALPHA + a]
                if p[DP.NOISE_REF] < math.inf:
                    mem[M.INNOVATION + a] += p[DP.NOISE_ALPHA] * (innovation * innovation
                                                                  - mem[M.INNOVATION + a])
                    level = math.sqrt(mem[M.INNOVATION + a]) / p[DP.NOISE_REF]
                    if level > 1.0:
                        weight /= level
                estimate[r, a] += weight * innovation
                estimate[r, a] = min(max(estimate[r, a], -p[DP.BOUND]), p[DP.BOUND])
            raw = ((yaw - mem[M.YAW]) / dt - 0.5 * (o[_U4] + mem[M.U4])
                   - 0.5 * (gyro + mem[M.GYRO]))
            estimate[r, 3] += p[DP.ALPHA + 3] * (raw - estimate[r, 3])
            for c in range(4):
                out[r, c] = min(max(p[DP.OUT + c] * estimate[r, c], -1.0), 1.0)
            # Thrust floor: the IBS's own thrust (the applied U1 less the last ΔFz) plus this
            # ΔFz may not fall below the floor — rotors slowed in an updraft lose the attitude
            # loop (docs/model.md, Disturbance observer). It never pushes up.
            own = o[_U1] + m * g - o[_PREV_ACTION_Z] * p[DP.SCALE_Z]
            lowest = min(0.0, (p[DP.FLOOR] - own) / p[DP.SCALE_Z])
            if out[r, 2] < lowest:
                out[r, 2] = lowest
        for a in range(3):
            mem[M.DE + a] = o[_DE + a]
            mem[M.ACC + a] = o[_REF_ACC + a]
            mem[M.F + a] = o[_ROTOR_FORCE + a]
        mem[M.YAW] = yaw
        mem[M.U4] = o[_U4]
        mem[M.GYRO] = gyro
        count[r] += 1
    return -1


def _in_range(cls: str, name: str, value: Any, low: float, high: float,
              include_low: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    ok = (low <= v if include_low else low < v) and v <= high
    if not ok:
        bracket = "[" if include_low else "("
        raise ValueError(f"{cls}.{name} = {value!r} is invalid; valid: {bracket}{low:g}, "
                         f"{high:g}]")
    return v


@dataclass(frozen=True)
class DOBGains:
    """The observer's bandwidths and cancellation shares, per channel group (xy, z, ψ).

    Raises:
        ValueError: if a time constant is outside (0, 10] s, a share outside [0, 2] or the
            floor outside [0, 1].
    """

    tau_xy: float = 0.2
    """Filter time constant τ of the horizontal force estimates [s]: slow enough that the
    estimate fed back through the attitude loop stays below its resonance (docs/model.md)."""
    tau_z: float = 0.05
    """Filter time constant of the vertical force estimate [s]."""
    tau_psi: float = 0.1
    """Filter time constant of the yaw-moment estimate [s]."""
    gain_xy: float = 1.0
    """Share k of the horizontal estimate cancelled, ΔF = −k d̂ [-]."""
    gain_z: float = 1.0
    """Share of the vertical estimate cancelled [-]."""
    gain_psi: float = 1.0
    """Share of the yaw-moment estimate cancelled [-]."""
    thrust_floor: float = 0.4
    """The observer's downward ΔFz never takes the commanded thrust below this fraction of
    the nominal weight m g [-] (0: no floor); it never pushes up."""
    estimate_bound: float = 0.0
    """Guard: each force estimate is bounded to this fraction of the nominal weight m g [-],
    so that one bad sample cannot tilt the vehicle (0: no bound)."""
    noise_reference: float = 0.0
    """Guard: where the force innovation's RMS (over about 1 s) exceeds this [N], each force
    filter's weight falls in proportion, a lower bandwidth for noisier measurements — the
    Kalman trade-off (0: a fixed bandwidth)."""

    def __post_init__(self) -> None:
        for name in ("tau_xy", "tau_z", "tau_psi"):
            object.__setattr__(self, name, _in_range("DOBGains", name, getattr(self, name),
                                                     0.0, 10.0))
        for name in ("gain_xy", "gain_z", "gain_psi"):
            object.__setattr__(self, name, _in_range("DOBGains", name, getattr(self, name),
                                                     0.0, 2.0, include_low=True))
        object.__setattr__(self, "thrust_floor", _in_range(
            "DOBGains", "thrust_floor", self.thrust_floor, 0.0, 1.0, include_low=True))
        object.__setattr__(self, "estimate_bound", _in_range(
            "DOBGains", "estimate_bound", self.estimate_bound, 0.0, 10.0, include_low=True))
        object.__setattr__(self, "noise_reference", _in_range(
            "DOBGains", "noise_reference", self.noise_reference, 0.0, 1e3, include_low=True))

    @property
    def time_constants(self) -> tuple[float, float, float, float]:
        """τ per channel (x, y, z, ψ) [s]."""
        return (self.tau_xy, self.tau_xy, self.tau_z, self.tau_psi)

    @property
    def shares(self) -> tuple[float, float, float, float]:
        """Cancellation share k per channel (x, y, z, ψ) [-]."""
        return (self.gain_xy, self.gain_xy, self.gain_z, self.gain_psi)

    def to_dict(self) -> dict[str, float]:
        """The one serialised form of the gains: field → value (:meth:`from_dict` reads it)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: Any) -> DOBGains:
        """Gains from :meth:`to_dict`'s form; missing fields keep their defaults.

        Raises:
            ValueError: for a value that is not a mapping, an unknown field, or a value out of
                its range.
        """
        if not isinstance(data, dict):
            raise ValueError(f"observer gains must be a table of fields, got {data!r}")
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(valid))
        if unknown:
            raise ValueError(f"unknown observer gains {unknown}; valid: {', '.join(valid)}")
        return cls(**data)


DEFAULT_DOB_GAINS = DOBGains()
"""τ = 0.2 s (x, y), 0.05 s (z), 0.1 s (ψ), full cancellation (k = 1), thrust floor 0.4 m g:
chosen on 256 validation episodes of the training family ``train-air`` (with sensing) by the
learned side's selection rule (``python -m experiments.study.defaults``, results/defaults/;
docs/model.md, Disturbance observer)."""


@dataclass(frozen=True)
class NominalModel:
    """What the observer knows of the vehicle: the IBS's nominal design model and its rate.

    Attributes:
        mass: m [kg].
        inertia_xx: Ixx [kg·m²].
        inertia_yy: Iyy [kg·m²].
        inertia_zz: Izz [kg·m²].
        rotor_inertia: J_TP, one rotor about its axis [kg·m²].
        arm_length: l [m].
        thrust_coefficient: b, T = bΩ² [N·s²].
        drag_coefficient: d, Q = dΩ² [N·m·s²].
        gravity: g [m/s²].
        control_period: Δt of the compensation slot [s].

    Raises:
        ValueError: if a field is not finite and > 0.
    """

    mass: float
    inertia_xx: float
    inertia_yy: float
    inertia_zz: float
    rotor_inertia: float
    arm_length: float
    thrust_coefficient: float
    drag_coefficient: float
    gravity: float
    control_period: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = _in_range("NominalModel", f.name, getattr(self, f.name), 0.0, math.inf)
            if not math.isfinite(value):
                raise ValueError(f"NominalModel.{f.name} = inf is invalid; valid: finite > 0")
            object.__setattr__(self, f.name, value)

    @classmethod
    def of(cls, vehicle: Any, control_period: float) -> NominalModel:
        """From anything with the vehicle fields (``quad_env.physics.params.VehicleParams``)."""
        return cls(**{f.name: getattr(vehicle, f.name) for f in fields(cls)
                      if f.name != "control_period"}, control_period=control_period)

    @property
    def weight(self) -> float:
        """Nominal weight m g [N]."""
        return self.mass * self.gravity


ACTION_DIM = 4


def pack_model(model: NominalModel, gains: DOBGains, action_scale: np.ndarray,
               source: str = "velocity") -> np.ndarray:
    """The observer's packed :data:`MODEL` vector.

    For ``model``, ``gains``, the slot scale and the force sample's ``source``
    (:data:`SOURCES`).

    Raises:
        ValueError: for an unknown source.
    """
    if source not in SOURCES:
        raise ValueError(f"observer source {source!r} is unknown; valid: {', '.join(SOURCES)}")
    alpha = [-ieee.expm1(-model.control_period / tau) for tau in gains.time_constants]
    return MODEL.pack(
        mass=model.mass, gravity=model.gravity, ixx=model.inertia_xx,
        iyy=model.inertia_yy, izz=model.inertia_zz, dt=model.control_period,
        jtp=model.rotor_inertia, b=model.thrust_coefficient, d=model.drag_coefficient,
        arm=model.arm_length, alpha=alpha,
        out=[-k / action_scale[c] for c, k in enumerate(gains.shares)],
        floor=gains.thrust_floor * model.weight, scale_z=action_scale[2],
        source=SOURCES[source].code,
        bound=gains.estimate_bound * model.weight if gains.estimate_bound > 0 else math.inf,
        noise_ref=gains.noise_reference if gains.noise_reference > 0 else math.inf,
        noise_alpha=-ieee.expm1(-model.control_period / NOISE_WINDOW))


class ObserverState:
    """``n`` rows of the observer: each row's memory, estimate and sample count.

    Args:
        n: rows.
        model: what the observer knows of the vehicle.
        gains: its bandwidths, shares and thrust floor.
        action_scale: the slot's physical scale ``(4,)`` [N, N, N, N·m].
        source: the force sample's source, ``"velocity"`` or ``"accelerometer"``
            (:data:`SOURCES`).
    """

    def __init__(self, n: int, model: NominalModel, gains: DOBGains,
                 action_scale: np.ndarray, source: str = "velocity") -> None:
        self.packed = pack_model(model, gains, np.asarray(action_scale, dtype=np.float64),
                                 source)
        self.source = source
        self.width = SOURCES[source].width
        """Observation entries each row reads (28 or 31)."""
        self.memory = np.zeros((n, MEMORY.size))
        self.estimate = np.zeros((n, ACTION_DIM))
        """d̂ ``(n, 4)``: force (x, y, z) [N, world, z up], yaw moment [N·m]."""
        self.count = np.zeros(n, dtype=np.int64)

    def reset(self, rows=None) -> None:
        """Start new episodes on ``rows`` (all by default): estimate and memory cleared."""
        sl = slice(None) if rows is None else rows
        self.memory[sl] = 0.0
        self.estimate[sl] = 0.0
        self.count[sl] = 0

    def update(self, obs: np.ndarray, out: np.ndarray, rows: np.ndarray | None = None) -> int:
        """One control step of ``rows`` (all by default) from ``obs (n, ≥ width)`` float64.

        Their actions go into ``out (n, 4)`` (the other rows' are left as they are). Returns
        the first of the rows holding NaN/inf (nothing is updated then), else −1.
        """
        n = self.count.shape[0]
        for name, arr, ok in (("obs", obs, lambda a: a.ndim == 2 and a.shape[1] >= self.width),
                              ("out", out, lambda a: a.ndim == 2 and a.shape[1] == 4)):
            if not (isinstance(arr, np.ndarray) and arr.dtype == np.float64 and ok(arr)
                    and arr.shape[0] == n):
                want = f"(n, ≥ {self.width})" if name == "obs" else "(n, 4)"
                raise ValueError(f"ObserverState.update: {name} must be a float64 array {want} "
                                 f"with n = {n} rows; got {getattr(arr, 'shape', type(arr))}")
        if rows is None:
            rows = np.arange(n, dtype=np.int64)
        return _observe(obs, rows, self.memory, self.estimate, self.count, self.packed, out)
