"""The zero compensator: action 0, i.e. the bare IBS controller."""

from __future__ import annotations

import numpy as np

from baselines.compensator import ACTION_DIM, check_obs


class ZeroCompensator:
    """Always returns zero compensation; reproduces the bare IBS loop bit for bit."""

    name = "zero"

    def __init__(self, env: object | None = None) -> None:
        # The env is accepted for a uniform constructor; zero needs no scale.
        self.env = env

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        arr, single = check_obs(obs)
        action = np.zeros((arr.shape[0], ACTION_DIM), dtype=np.float32)
        return action[0] if single else action
