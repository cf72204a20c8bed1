"""The compensation-slot contract shared by every compensator (docs/model.md, Compensation slot).

A compensator maps observations to actions in ``[-1, 1]^4``. The environment multiplies the
action by its ``action_scale`` (ΔFx, ΔFy, ΔFz in N, world frame, z up; ΔMψ in N·m) and adds the
result to the IBS outputs before the force inversion.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

ACTION_DIM = 4
"""Action size: (ΔFx, ΔFy, ΔFz, ΔMψ)."""
ERROR_OBS_DIM = 8
"""The fixed first observation entries: e = (x, y, z, ψ) − ref [m, m, m, rad], then ė."""


@runtime_checkable
class Compensator(Protocol):
    """Anything that fills the compensation slot.

    ``__call__`` takes observations shaped ``(n, obs_dim)`` (or ``(obs_dim,)``) and returns
    float32 actions shaped ``(n, 4)`` (or ``(4,)``) in ``[-1, 1]``.
    """

    def reset(self) -> None:
        """Forget any internal state (called at each episode start)."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions for a batch of observations."""


def resolve_action_scale(env_or_scale: Any) -> np.ndarray:
    """Return the physical action scale ``(4,)`` from an env, a vector env or an array.

    Accepts anything with an ``action_scale`` attribute (directly or on ``.unwrapped``) or an
    array-like of four positive finite numbers.

    Raises:
        ValueError: if no scale can be found or it is not four positive finite numbers.
    """
    source = env_or_scale
    for attr in ("action_scale",):
        if hasattr(source, attr):
            source = getattr(source, attr)
            break
        unwrapped = getattr(source, "unwrapped", None)
        if unwrapped is not None and hasattr(unwrapped, attr):
            source = getattr(unwrapped, attr)
            break
    try:
        scale = np.asarray(source, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            "action scale must be an env with `action_scale` or four positive numbers "
            f"(ΔFx, ΔFy, ΔFz in N, ΔMψ in N·m); got {env_or_scale!r}"
        ) from exc
    if scale.shape != (ACTION_DIM,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise ValueError(
            "action scale must be four positive finite numbers (ΔFx, ΔFy, ΔFz in N, ΔMψ in N·m); "
            f"got {scale.tolist()}"
        )
    return scale


def check_obs(obs: np.ndarray, min_dim: int = ERROR_OBS_DIM) -> tuple[np.ndarray, bool]:
    """Validate observations and return them as a 2-D float64 array plus a 'was 1-D' flag.

    Raises:
        ValueError: if the array is not 1-D/2-D, has fewer than ``min_dim`` columns, or holds
            NaN/inf.
    """
    arr = np.asarray(obs, dtype=np.float64)
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] < min_dim:
        raise ValueError(
            f"observations must be shaped (obs_dim,) or (n, obs_dim) with obs_dim >= {min_dim}; "
            f"got shape {np.shape(obs)}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("observations contain NaN or infinite values")
    return arr, single


def observation_rows(obs: Any, dim: int, owner: str, mode: str) -> tuple[np.ndarray, bool]:
    """``obs`` as contiguous float64 rows ``(n, dim)`` plus a 'was 1-D' flag.

    Raises:
        ValueError: for a non-numeric array or one not shaped ``(dim,)`` or ``(n, dim)``,
            naming ``owner`` and the observation ``mode`` it reads.
    """
    arr = np.asarray(obs)
    single = arr.ndim == 1
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"observations must be numeric; got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr.reshape(1, -1) if single else arr, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{owner} needs the {mode} observation: shaped ({dim},) or (n, {dim}) "
                         f"(observation={mode!r}); got shape {np.shape(obs)}")
    return arr, single
