"""The observation: its layout, its modes and the compiled function that fills a row.

One declaration, :data:`OBS`, is every observation entry in order with its unit; a mode is a
prefix of it (``errors`` ⊂ ``full`` ⊂ ``extended``), so that contenders of different modes
read the first ``obs_dim`` entries of one batch. :data:`OBS_INDEX` maps each entry's name to
its index for readers outside the compiled core (the disturbance observer, the examples, the
README's table). The disturbance itself is never observed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_env.jit import inline
from quad_env.layout import Field, Layout
from quad_env.physics.dynamics import S, rotation_row, wrap_angle
from quad_env.physics.sensing import MS

AXES = ("x", "y", "z", "psi")
OBS = Layout("OB", (
    Field("e", "m, m, m, rad", "e = (x − x_d, y − y_d, z − z_d, ψ − ψ_d) (the paper's sign, "
          "ψ wrapped)", 4, tuple(f"e_{a}" for a in AXES)),
    Field("de", "m/s, m/s, m/s, rad/s", "ė = (ẋ − ẋ_d, ẏ − ẏ_d, ż − ż_d, ψ̇ − ψ̇_d)", 4,
          tuple(f"de_{a}" for a in AXES)),
    Field("phi", "rad", "roll φ"),
    Field("theta", "rad", "pitch θ"),
    Field("dphi", "rad/s", "roll rate φ̇"),
    Field("dtheta", "rad/s", "pitch rate θ̇"),
    Field("dpsi", "rad/s", "yaw rate ψ̇"),
    Field("ref_acc", "m/s²", "reference acceleration ẍ_d, ÿ_d, z̈_d", 3,
          ("ref_ddx", "ref_ddy", "ref_ddz")),
    Field("ibs", "N, N·m, N·m, N·m", "applied IBS command U1 − mg, U2, U3, U4", 4,
          ("ibs_thrust_minus_weight", "ibs_roll_torque", "ibs_pitch_torque",
           "ibs_yaw_torque")),
    Field("prev_action", "-", "previous action", 4,
          tuple(f"prev_action_{a}" for a in AXES)),
    Field("psi", "rad", "yaw ψ (extended)"),
    Field("rotor_force", "N", "world-frame rotor force U1·R(φ, θ, ψ)e_z of the applied command "
          "(extended)", 3, ("rotor_force_x", "rotor_force_y", "rotor_force_z")),
    Field("accel", "m/s²", "accelerometer: specific force in the body frame (imu)", 3,
          ("accel_x", "accel_y", "accel_z")),
    Field("base_estimate", "N, N, N, N·m", "the base observer's estimate d̂ (base)", 4,
          ("base_estimate_x", "base_estimate_y", "base_estimate_z", "base_estimate_psi")),
    Field("base_action", "-", "the base's action, which the residual is added to (base)", 4,
          tuple(f"base_action_{a}" for a in AXES)),
    Field("true_error", "m, m, m, rad, m/s, m/s, m/s, rad/s", "the true tracking error e, ė "
          "(privileged)", 8, tuple(f"true_{n}" for n in
                                   (*(f"e_{a}" for a in AXES), *(f"de_{a}" for a in AXES)))),
    Field("true_force", "N", "the wind and gust force over the coming period (privileged)", 3,
          ("true_force_x", "true_force_y", "true_force_z")),
    Field("true_air", "m/s", "the air velocity over the coming period: mean + turbulence "
          "(privileged)", 3, ("true_air_x", "true_air_y", "true_air_z")),
    Field("true_scales", "-", "the mass and inertia scales now, the thrust and torque "
          "coefficient scales (privileged)", 4,
          ("true_mass_scale", "true_inertia_scale", "true_thrust_scale", "true_torque_scale")),
    Field("true_disturbance", "N, N, N, N·m", "the force and yaw moment the plant applies "
          "beyond the IBS's nominal model now, in the slot's frame (oracle)", 4,
          tuple(f"true_disturbance_{a}" for a in AXES)),
))
"""Every observation entry, in order (the modes are prefixes)."""
OB = OBS.index
OBS_INDEX = OBS.slot_index()
"""Entry name → index (``OBS_INDEX["de_x"] == 4``): what readers outside the core use."""
OBS_NAMES = OBS.names
OBS_UNITS = OBS.units
OBS_ERRORS = OBS.slice("de").stop
OBS_FULL = OBS.slice("prev_action").stop
OBS_EXTENDED = OBS.slice("rotor_force").stop
OBS_IMU = OBS.slice("accel").stop
OBS_BASE = OBS.slice("base_action").stop
OBS_PRIVILEGED = OBS.slice("true_scales").stop
OBS_ORACLE = OBS.size
OBSERVATION_MODES = {"full": OBS_FULL, "errors": OBS_ERRORS, "extended": OBS_EXTENDED,
                     "imu": OBS_IMU, "base": OBS_BASE, "privileged": OBS_PRIVILEGED,
                     "oracle": OBS_ORACLE}
"""``full``: the entries up to the previous action (24); ``errors``: only e and ė (8) — the
fuzzy compensator's inputs; ``extended``: ``full`` plus ψ and the world-frame rotor force
(28) — what a disturbance observer needs, offered to every contender; ``imu``: ``extended``
plus the accelerometer's specific force (31), what an INDI-style observer reads; ``base``:
``imu`` plus the base observer's estimate and action (39), what a residual on the observer
reads (zeros where the task runs no base); ``privileged``: ``base`` plus what the episode drew
and the true state (57), a teacher's input (never a contender's in the slot's comparisons);
``oracle``: ``privileged`` plus the true disturbance the slot would cancel (61), the oracle's
input (quad_env.envs.privileged, baselines.oracle). Every entry up to ``base`` is measured
(quad_env.physics.sensing) where the episode has sensing."""


def modes_with(entries: int) -> list[str]:
    """The observation modes holding at least ``entries`` entries, narrowest first."""
    return sorted((m for m, size in OBSERVATION_MODES.items() if size >= entries),
                  key=OBSERVATION_MODES.get)


@dataclass(frozen=True)
class ObservationConfig:
    """What the observation holds: its mode (a prefix of :data:`OBS`)."""

    mode: str = "full"
    """``errors`` (8), ``full`` (24), ``extended`` (28), ``imu`` (31), ``base`` (39),
    ``privileged`` (57) or ``oracle`` (61)."""

    def __post_init__(self) -> None:
        if self.mode not in OBSERVATION_MODES:
            raise ValueError(f"unknown observation mode {self.mode!r}; valid: "
                             f"{', '.join(OBSERVATION_MODES)}")

    @property
    def size(self) -> int:
        return OBSERVATION_MODES[self.mode]


@inline
def tracking_error(x, ref_buf, e):
    """The tracking error e, ė ``(8,)`` of state ``x`` against ``ref_buf (3, 4)`` (ψ wrapped)."""
    e[0] = x[S.X] - ref_buf[0, 0]
    e[1] = x[S.Y] - ref_buf[0, 1]
    e[2] = x[S.Z] - ref_buf[0, 2]
    e[3] = wrap_angle(x[S.PSI] - ref_buf[0, 3])
    e[4] = x[S.DX] - ref_buf[1, 0]
    e[5] = x[S.DY] - ref_buf[1, 1]
    e[6] = x[S.DZ] - ref_buf[1, 2]
    e[7] = x[S.DPSI] - ref_buf[1, 3]


@inline
def observe_row(x, ref_buf, e, u_applied, prev_action, weight, accel, o):
    """Fill observation ``o`` (its length is the mode's) of one row.

    Args:
        x: the state as measured ``(20,)`` (the true state where there is no sensing).
        ref_buf: the reference at the row's time ``(3, 4)``.
        e: the measured tracking error ``(8,)`` (:func:`tracking_error` of ``x``).
        u_applied: the applied IBS command ``(4,)`` [N, N·m].
        prev_action: the last action ``(4,)``.
        weight: the nominal weight m g [N].
        accel: the accelerometer's specific force ``(3,)`` [m/s², body frame].
        o: output ``(obs_dim,)``.
    """
    for j in range(OBS_ERRORS):
        o[j] = e[j]
    if o.shape[0] > OBS_ERRORS:
        o[OB.PHI] = x[S.PHI]
        o[OB.THETA] = x[S.THETA]
        o[OB.DPHI] = x[S.DPHI]
        o[OB.DTHETA] = x[S.DTHETA]
        o[OB.DPSI] = x[S.DPSI]
        for j in range(3):
            o[OB.REF_ACC + j] = ref_buf[2, j]
        o[OB.IBS] = u_applied[0] - weight
        for j in range(1, 4):
            o[OB.IBS + j] = u_applied[j]
        for j in range(4):
            o[OB.PREV_ACTION + j] = prev_action[j]
    if o.shape[0] > OBS_FULL:
        rot = np.empty((3, 3))
        rotation_row(x[S.PHI], x[S.THETA], x[S.PSI], rot)
        o[OB.PSI] = x[S.PSI]
        # The body z axis (third column of R) carries the applied thrust U1.
        for j in range(3):
            o[OB.ROTOR_FORCE + j] = u_applied[0] * rot[j, 2]
    if o.shape[0] > OBS_EXTENDED:
        for j in range(3):
            o[OB.ACCEL + j] = accel[j]


@inline
def measured_state(x, meas, out):
    """``out (20,)``: the state ``x`` with its measured entries replaced by ``meas (15,)``."""
    for j in range(x.shape[0]):
        out[j] = x[j]
    out[S.X], out[S.Y], out[S.Z] = meas[MS.POSITION], meas[MS.POSITION + 1], \
        meas[MS.POSITION + 2]
    out[S.DX], out[S.DY], out[S.DZ] = meas[MS.VELOCITY], meas[MS.VELOCITY + 1], \
        meas[MS.VELOCITY + 2]
    out[S.PHI], out[S.THETA], out[S.PSI] = meas[MS.ATTITUDE], meas[MS.ATTITUDE + 1], \
        meas[MS.ATTITUDE + 2]
    out[S.DPHI], out[S.DTHETA], out[S.DPSI] = meas[MS.RATE], meas[MS.RATE + 1], \
        meas[MS.RATE + 2]
