"""An adaptive compensator: a basis φ(x) whose coefficients adapt online (Neural-Fly's form).

The horizontal and vertical disturbance force is modelled as d(x) = Aᵀφ(x), φ(x) ∈ R^h a basis
of the measured state and command with a constant entry (so that the plain observer is the
special case φ ≡ 1), A ∈ R^{h×3} coefficients that a Kalman filter adapts at every control
step from one measurement of the force,

    y = R(φ, θ, ψ)(m a_spec − U1 e_z)                    [N, world frame, z up]

— the accelerometer's specific force ``a_spec`` (body frame) times the nominal mass, less the
applied thrust, rotated by the measured attitude: everything the nominal model m p̈ =
U1 R e_z − m g e_z misses. The attitude error only rotates the residual, and the noise is the
accelerometer's, not a differenced velocity's (what the observer of :mod:`baselines.dob`
averages away with its τ).

The filter runs in units of the slot's action scale, with measurement variance 1 and a random
walk of variance q per step on every coefficient, where q = α²/(1 − α), α = 1 − e^{−Δt/τ}:
for φ ≡ 1 its gain is α at every step, i.e. it *is* the observer's first-order filter with
time constant τ (tested). The yaw moment is the observer's own channel. The compensation is
ΔF = −k d̂ with the observer's thrust floor. ``φ ≡ 1`` is a hand-designed contender
(``dob-imu``); a learned φ (:mod:`agents.basis`, trained by regression on the disturbances of
training-family episodes) is a learned one (``basis``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.compensator import ACTION_DIM, observation_rows, resolve_action_scale
from baselines.dense import forward
from quad_env.envs.observation import OBS_IMU, OBS_INDEX
from quad_env.envs.observer import (
    DEFAULT_DOB_GAINS,
    DOBGains,
    NominalModel,
    ObserverState,
    accelerometer_force,
)
from quad_env.io import atomic_write_json, atomic_write_npz, read_npz
from quad_env.physics import ieee, portable

FEATURES = ("ref_ddx", "ref_ddy", "ref_ddz")
"""The observation entries the shipped basis reads: the reference acceleration, which the
disturbance does not move. Not the measured state (:data:`STATE_FEATURES`): in closed loop
the tracking error and the tilt are the disturbance's *effects* (the vehicle tilts against a
force), so a basis of them predicts the force well offline and feeds the loop's own response
back in flight; not the command (:data:`COMMAND_FEATURES`: it holds the compensation itself);
never the accelerometer (the measurement). ``results/basis/study.md`` flies all three."""
STATE_FEATURES = ("de_x", "de_y", "de_z", "de_psi", "phi", "theta", "dphi", "dtheta", "dpsi")
COMMAND_FEATURES = (*STATE_FEATURES, "ibs_thrust_minus_weight", "rotor_force_x",
                    "rotor_force_y", "rotor_force_z")
_U1 = OBS_INDEX["ibs_thrust_minus_weight"]
_PREV_Z = OBS_INDEX["prev_action_z"]


BASIS_FORMAT = "quadfibs-basis-2"
"""2: the weights in an ``.npz`` beside the JSON (1 held them in the JSON)."""

@dataclass(frozen=True)
class Basis:
    """φ(x) ``(n, h)``: an MLP (tanh layers) of the standardised features, then a constant 1.

    Attributes:
        features: the observation entries it reads (names of ``OBS_INDEX``).
        mean, std: feature standardisation ``(len(features),)``.
        layers: ``(W (in, out), b (out,))`` pairs; empty: φ ≡ 1 (h = 1).
        prior: the coefficients' starting value ``(h, 3)`` in action-scale units (the mean of
            the per-window fits on the training data; zeros for φ ≡ 1).
        meta: how it was trained (budget, data, seed), recorded with it.
    """

    features: tuple[str, ...] = FEATURES
    mean: np.ndarray = field(default_factory=lambda: np.zeros(len(FEATURES)))
    std: np.ndarray = field(default_factory=lambda: np.ones(len(FEATURES)))
    layers: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    prior: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = [f for f in self.features if f not in OBS_INDEX or OBS_INDEX[f] >= OBS_IMU]
        if unknown or not self.features:
            raise ValueError(f"basis features {unknown or '()'} are not entries of the imu "
                             "observation (quad_env.envs.observation.OBS_INDEX)")
        width = len(self.features)
        if self.mean.shape != (width,) or self.std.shape != (width,):
            raise ValueError(f"basis mean and std must be shaped ({width},) for features "
                             f"{list(self.features)}")
        for k, (w, b) in enumerate(self.layers):
            if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
                raise ValueError(f"basis layer {k}: weights {w.shape}, bias {b.shape} do not "
                                 f"follow a layer of width {width}")
            width = w.shape[1]
        if self.prior.shape != (self.size, 3):
            raise ValueError(f"basis prior must be shaped ({self.size}, 3); got "
                             f"{self.prior.shape}")
        arrays = [self.mean, self.std, self.prior, *(a for layer in self.layers for a in layer)]
        if not all(np.all(np.isfinite(a)) for a in arrays) or np.any(self.std <= 0):
            raise ValueError("basis weights must be finite and the feature std > 0")
        # The layers as the dense kernel takes them: w (out, in), contiguous.
        object.__setattr__(self, "_dense", tuple((np.ascontiguousarray(w.T, dtype=np.float64),
                                                  np.ascontiguousarray(b, dtype=np.float64))
                                                 for w, b in self.layers))

    @property
    def size(self) -> int:
        """h: basis functions, the constant included."""
        return 1 + (self.layers[-1][0].shape[1] if self.layers else 0)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """φ of observations ``(n, ≥ 31)`` → ``(n, h)``, last column 1."""
        return self.of_features(obs[:, [OBS_INDEX[f] for f in self.features]])

    def of_features(self, features: np.ndarray) -> np.ndarray:
        """φ of the :attr:`features` entries ``(..., len(features))`` → ``(..., h)``.

        Through :func:`baselines.dense.forward` (no BLAS; a fixed summation order),
        tanh after every layer.
        """
        lead = features.shape[:-1]
        ones = np.ones(lead + (1,))
        if not self.layers:
            return ones
        x = ((features - self.mean) / self.std).reshape(-1, features.shape[-1])
        for layer in self._dense:
            x = portable.tanh(forward([layer], 0, x))
        return np.concatenate([x.reshape(lead + (-1,)), ones], axis=-1)

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (JSON: features, meta) and the weights beside it (``.npz``).

        The weights file is written first, so a basis config only ever exists with its weights.
        """
        path = Path(path)
        arrays = {"mean": self.mean, "std": self.std, "prior": self.prior}
        for k, (w, b) in enumerate(self.layers):
            arrays[f"layer{k}_w"], arrays[f"layer{k}_b"] = w, b
        atomic_write_npz(path.with_suffix(".npz"), arrays)
        return atomic_write_json(path, {"format": BASIS_FORMAT,
                                        "weights": path.with_suffix(".npz").name,
                                        "layers": len(self.layers),
                                        "features": list(self.features), "meta": self.meta})

    @classmethod
    def load(cls, path: str | Path) -> Basis:
        """Read a basis :meth:`save` wrote; its weights without pickle.

        Raises:
            ValueError: for another format, unknown features, or missing or malformed weights.
        """
        path = Path(path)
        data = json.loads(path.read_text())
        if data.get("format") != BASIS_FORMAT:
            raise ValueError(f"{path}: format {data.get('format')!r}; valid: {BASIS_FORMAT!r}")
        names = ["mean", "std", "prior"] + [f"layer{k}_{p}" for k in range(int(data["layers"]))
                                            for p in "wb"]
        a = read_npz(path.parent / data["weights"], names)
        return cls(features=tuple(data["features"]), mean=a["mean"], std=a["std"],
                   layers=tuple((a[f"layer{k}_w"], a[f"layer{k}_b"])
                                for k in range(int(data["layers"]))),
                   prior=a["prior"], meta=data.get("meta", {}))


CONSTANT = Basis()
"""φ ≡ 1: the adaptive filter is the observer's first-order filter on the accelerometer."""


def random_walk_variance(alpha):
    """The coefficients' random walk q = α²/(1 − α): its steady gain on φ ≡ 1 is α."""
    return alpha * alpha / (1.0 - alpha)


class AdaptiveCompensator:
    """The adaptive-basis compensator as a :class:`~baselines.compensator.Compensator`.

    Reads the ``imu`` observation (31 entries) and keeps, per row, coefficients ``(h, 3)``
    and their covariance ``(h, h)`` between calls: call :meth:`reset` at the start of every
    batch of episodes. The first call of an episode returns 0 (no applied command yet).

    Args:
        action_scale: the slot's scale (4,) [N, N, N, N·m] (or an env with it).
        model: the IBS's nominal model (mass; the yaw channel's observer).
        basis: φ (default :data:`CONSTANT`).
        gains: the observer's gains: the adaptation's time constants τ per channel (x, y, z;
            the gain on φ ≡ 1 is 1 − e^{−Δt/τ}), its yaw channel, the shares k and the thrust
            floor.
        name: the contender's name.

    Raises:
        ValueError: for a bad scale, model, basis or gains.
    """

    observation = "imu"

    def __init__(self, action_scale: Any, model: NominalModel, basis: Basis = CONSTANT,
                 gains: DOBGains = DEFAULT_DOB_GAINS, shape_rate: float = 1.0,
                 name: str = "adaptive") -> None:
        if not isinstance(model, NominalModel):
            raise ValueError("AdaptiveCompensator needs model=NominalModel.of(params.vehicle, "
                             "control_period)")
        if not isinstance(basis, Basis):
            raise ValueError(f"basis must be a Basis; got {type(basis).__name__}")
        if not isinstance(gains, DOBGains):
            raise ValueError(f"gains must be a DOBGains; got {type(gains).__name__}")
        self.action_scale = resolve_action_scale(action_scale)
        self.model, self.basis, self.gains, self.name = model, basis, gains, name
        self.alpha = np.array([-ieee.expm1(-model.control_period / tau)
                               for tau in gains.time_constants[:3]])
        """Steady gain on φ ≡ 1 per channel (x, y, z)."""
        self.q = random_walk_variance(self.alpha)
        if not (isinstance(shape_rate, int | float) and 0.0 <= shape_rate <= 1.0):
            raise ValueError(f"shape_rate = {shape_rate!r} is invalid; valid: [0, 1]")
        self.shape_rate = float(shape_rate)
        walk = np.full(basis.size, self.shape_rate)
        walk[-1] = 1.0
        self._walk = self.q[:, None, None] * np.diag(walk)
        """Per channel, the coefficients' random-walk covariance ``(3, h, h)``: q on the
        constant, ``shape_rate``·q on the learned functions."""
        self._coef: np.ndarray | None = None
        self._cov: np.ndarray | None = None
        self._count = 0
        self._yaw: ObserverState | None = None
        self._last: np.ndarray | None = None

    @property
    def estimate(self) -> np.ndarray | None:
        """d̂ ``(n, 3)`` [N, world frame] at the last call's state (None before one)."""
        return None if self._last is None else self._last.copy()

    def reset(self) -> None:
        """Start new episodes: coefficients at the prior, covariances at their steady value."""
        self._coef = self._cov = self._yaw = self._last = None
        self._count = 0

    def measurement(self, obs: np.ndarray) -> np.ndarray:
        """The measurement y ``(n, 3)`` [N, world]: R(m a_spec − U1 e_z) of ``imu`` rows.

        The observer's own accelerometer sample (:func:`~quad_env.envs.observer.
        accelerometer_force`).
        """
        return accelerometer_force(obs, self.model)

    def _start(self, n: int) -> None:
        h = self.basis.size
        self._coef = np.repeat(self.basis.prior[None], n, axis=0)
        # Per channel, the covariance after an update at the steady gain (α for φ ≡ 1): the
        # first step's gain is the steady one, as the observer's filter's.
        start = np.diag(np.r_[np.full(h - 1, self.shape_rate), 1.0])
        self._cov = np.repeat((self.alpha[:, None, None] * start)[None], n, axis=0)
        self._yaw = ObserverState(n, self.model, self.gains, self.action_scale)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(n, 4)`` (or ``(4,)``) for ``imu`` observations ``(n, 31)`` (or ``(31,)``).

        Raises:
            ValueError: for a wrong shape, NaN/inf, or a batch size changed without reset().
        """
        arr, single = observation_rows(obs, OBS_IMU, type(self).__name__, self.observation)
        if not np.all(np.isfinite(arr)):
            raise ValueError("observations contain NaN or infinite values")
        n = arr.shape[0]
        if self._coef is None:
            self._start(n)
        elif self._coef.shape[0] != n:
            raise ValueError(f"{type(self).__name__} got {n} observation row(s) after "
                             f"{self._coef.shape[0]}; call reset() before a new batch")
        out = np.zeros((n, ACTION_DIM))
        yaw_out = np.empty((n, ACTION_DIM))
        self._yaw.update(arr, yaw_out)
        phi = self.basis(arr)
        scale = self.action_scale[:3]
        if self._count > 0:
            y = self.measurement(arr) / scale
            # One Kalman step per channel c: covariance (n, 3, h, h), coefficients (n, h, 3).
            cov = self._cov + self._walk
            p_phi = np.einsum("ncij,nj->nci", cov, phi)
            gain = p_phi / (1.0 + np.einsum("ni,nci->nc", phi, p_phi))[:, :, None]
            innovation = y - np.einsum("ni,nic->nc", phi, self._coef)
            self._coef += np.swapaxes(gain, 1, 2) * innovation[:, None, :]
            self._cov = cov - gain[:, :, :, None] * p_phi[:, :, None, :]
            estimate = np.einsum("ni,nic->nc", phi, self._coef)
            self._last = estimate * scale
            shares = np.array(self.gains.shares[:3])
            out[:, :3] = np.clip(-shares * estimate, -1.0, 1.0)
            out[:, 3] = yaw_out[:, 3]
            # The observer's thrust floor: the IBS's own thrust plus this ΔFz keeps the floor.
            own = arr[:, _U1] + self.model.weight - arr[:, _PREV_Z] * self.action_scale[2]
            floor = self.gains.thrust_floor * self.model.weight
            out[:, 2] = np.maximum(out[:, 2], np.minimum(0.0, (floor - own) /
                                                         self.action_scale[2]))
        self._count += 1
        action = out.astype(np.float32)
        return action[0] if single else action


def adaptive_observer(action_scale: Sequence[float] | np.ndarray | None = None,
                      basis: Basis = CONSTANT, gains: DOBGains = DEFAULT_DOB_GAINS,
                      shape_rate: float = 1.0, name: str = "dob-imu") -> AdaptiveCompensator:
    """The adaptive compensator on the IBS's nominal model at the default control period."""
    from quad_env.control.simulator import Rates
    from quad_env.envs.task import DEFAULT_ACTION_SCALE
    from quad_env.physics.params import DEFAULT_PARAMS

    model = NominalModel.of(DEFAULT_PARAMS.vehicle, Rates().control_dt)
    scale = DEFAULT_ACTION_SCALE if action_scale is None else action_scale
    return AdaptiveCompensator(scale, model, basis, gains, shape_rate, name=name)
