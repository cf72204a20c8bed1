"""Contenders a user might write, for the bring-your-own tests (imported by path)."""

from __future__ import annotations

import numpy as np

from baselines import FuzzyCompensator


class HalfFuzzy:
    """The default fuzzy compensator at half strength, on the 8 error inputs."""

    observation = "errors"
    name = "half-fuzzy"

    def __init__(self, action_scale) -> None:
        self.fuzzy = FuzzyCompensator(action_scale=action_scale)

    def reset(self) -> None:
        self.fuzzy.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return (0.5 * self.fuzzy(obs)).astype(np.float32)


class NoReset:
    def __call__(self, obs):
        return np.zeros((len(obs), 4), dtype=np.float32)


class ThreeActions:
    def reset(self) -> None:
        pass

    def __call__(self, obs):
        return np.zeros((len(obs), 3), dtype=np.float32)


def make_still():
    """A factory: the zero action, built by a function."""

    class Still:
        def reset(self) -> None:
            pass

        def __call__(self, obs):
            return np.zeros((np.atleast_2d(obs).shape[0], 4), dtype=np.float32)

    return Still()
