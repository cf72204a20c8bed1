"""Any SB3 algorithm's model as a compensator: ``sb3:PATH`` in ``quadfibs compare``.

PPO, A2C, SAC and TD3 models load as :class:`agents.policy.PPOCompensator` (their
deterministic actor in the compiled forward pass the weights-only form uses, tested equal to
``model.predict(..., deterministic=True)``); sb3-contrib's RecurrentPPO (where installed) acts
through ``predict`` with its hidden state per row. Observations are normalised by the
VecNormalize statistics saved beside the zip
(``{stem}_vecnormalize.pkl``, or the checkpoint naming of ``quadfibs train``). A zip is a
pickle: load only files you trust (the weights-only ``.pt``, which ``save_weights`` writes for
all four, is the safe form).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from agents.checkpoints import vecnormalize_path
from agents.policy import (
    EXPORTABLE,
    CheckpointError,
    PPOCompensator,
    _base_of,
    _DummyVec,
    _read_run_meta,
    export_config,
    observation_mode,
    policy_layers,
    run_base,
    sb3_algorithm,
)
from baselines.compensator import check_obs
from quad_env.envs.task import DEFAULT_ACTION_SCALE, OBSERVATION_MODES

ALGORITHMS = ("ppo", "sac", "td3", "a2c", "recurrentppo")
"""What ``sb3:PATH`` loads."""


def _algorithm_class(name: str):
    if name == "recurrentppo":
        try:
            from sb3_contrib import RecurrentPPO
        except ImportError:
            raise CheckpointError("this zip is an sb3-contrib RecurrentPPO model: install "
                                  "sb3-contrib (pip install sb3-contrib) to load it") from None
        return RecurrentPPO
    import stable_baselines3

    return getattr(stable_baselines3, name.upper())


class SB3Compensator:
    """A deterministic SB3 policy (any algorithm) in the compensation slot.

    Attributes: ``observation`` (inferred from the input size, or the run's manifest),
    ``obs_dim``, ``algorithm``, and ``base``/``base_gains`` where the run's manifest names a
    base (a residual on the observer, flown in a task that runs it). A recurrent policy keeps
    its hidden state per row between calls: call :meth:`reset` at the start of every batch of
    episodes.
    """

    def __init__(self, model, norm, observation: str, algorithm: str,
                 action_scale=DEFAULT_ACTION_SCALE, base: dict | None = None) -> None:
        self.model, self.norm, self.algorithm = model, norm, algorithm
        self.observation = observation
        self.obs_dim = OBSERVATION_MODES[observation]
        self.name = algorithm
        self.action_scale = np.asarray(action_scale, dtype=np.float64)
        self._state: Any = None
        self._start: np.ndarray | None = None
        self.base, self.base_gains = _base_of(base)

    def reset(self) -> None:
        """Start new episodes: a recurrent policy's hidden state back at zero."""
        self._state, self._start = None, None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        arr, single = check_obs(obs, min_dim=1)
        if arr.shape[1] != self.obs_dim:
            raise CheckpointError(f"{self.algorithm} policy expects {self.obs_dim} observation "
                                  f"entries (observation={self.observation!r}); got "
                                  f"{arr.shape[1]}")
        x = arr.astype(np.float32)
        if self.norm is not None:
            x = self.norm.normalize_obs(x)
        if self.algorithm == "recurrentppo":
            if self._start is None:
                self._start = np.ones(arr.shape[0], dtype=bool)
            action, self._state = self.model.predict(x, state=self._state,
                                                     episode_start=self._start,
                                                     deterministic=True)
            self._start = np.zeros(arr.shape[0], dtype=bool)
        else:
            action, _ = self.model.predict(x, deterministic=True)
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        return action[0] if single else action


def _stats_path(zip_path: Path) -> Path:
    named = vecnormalize_path(zip_path)
    return named if named.exists() else zip_path.with_name(f"{zip_path.stem}_vecnormalize.pkl")


def load_sb3(path: str | Path):
    """The compensator an SB3 zip holds (see the module docstring).

    Raises:
        CheckpointError: for a missing or unreadable file, an algorithm it cannot load, or an
            input size that fits no observation mode.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    p = Path(path)
    if not p.is_file() or p.suffix != ".zip":
        raise CheckpointError(f"sb3:{path}: expected an SB3 model .zip; not found or not a zip")
    algorithm = sb3_algorithm(p)
    if algorithm not in ALGORITHMS:
        raise CheckpointError(f"sb3:{path}: not a model zip of a known SB3 algorithm "
                              f"({algorithm!r}); loads {', '.join(ALGORITHMS)}")
    if algorithm == "ppo":
        return PPOCompensator.load(p)
    try:
        model = _algorithm_class(algorithm).load(p, device="cpu")
    except CheckpointError:
        raise
    except Exception as exc:
        raise CheckpointError(f"sb3:{path}: {algorithm.upper()} model unreadable "
                              f"({type(exc).__name__}: {exc})") from None
    meta = _read_run_meta(p.parent)
    observation = observation_mode(int(model.observation_space.shape[0]), meta, 1, f"sb3:{path}:")
    if model.action_space.shape != (4,):
        raise CheckpointError(f"sb3:{path}: acts in {model.action_space}; the compensation "
                              "slot takes 4 actions in [-1, 1]")
    stats = _stats_path(p)
    norm = None
    if stats.exists():
        norm = VecNormalize.load(str(stats), _DummyVec(model))
        norm.training = False
    scale = meta.get("action_scale", DEFAULT_ACTION_SCALE)
    if algorithm in EXPORTABLE:  # the weights-only actor, in memory: one forward pass for all
        return PPOCompensator(policy_layers(model), export_config(model, norm, observation, scale,
                                                                  base=run_base(meta)))
    return SB3Compensator(model, norm, observation, algorithm, scale, base=run_base(meta))
