"""An asymmetric actor-critic for PPO (Pinto et al. 2018, "Asymmetric actor critic").

The critic reads the privileged observation, the actor only what every contender reads.

The training env gives the ``privileged`` observation (57 entries, quad_env.envs.observation);
the actor's features are its first ``actor_inputs`` entries (the ``base`` prefix, 39) with the
rest zeroed, so the actor's weights on them never get a gradient and the exported policy — the
actor alone, its first layer cut to those columns (:func:`agents.policy.export_config`) — reads
the ``base`` observation and flies as any contender. The critic, which is only used in
training, sees the true disturbance, the air velocity and the scales the episode drew.
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class PrefixFeatures(BaseFeaturesExtractor):
    """The observation with every entry from ``inputs`` on set to zero ``(n, dim)``."""

    def __init__(self, observation_space: spaces.Box, inputs: int) -> None:
        dim = int(observation_space.shape[0])
        super().__init__(observation_space, features_dim=dim)
        if not 0 < inputs <= dim:
            raise ValueError(f"actor inputs = {inputs!r}; valid: 1 … {dim}")
        self.inputs = int(inputs)
        mask = torch.zeros(dim)
        mask[:inputs] = 1.0
        self.register_buffer("mask", mask)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations.flatten(1) * self.mask


class AsymmetricPolicy(ActorCriticPolicy):
    """SB3's MLP actor-critic whose actor reads only the first ``actor_inputs`` entries.

    The critic's features are the whole observation (SB3's flatten); the networks, their
    initialisation and the optimiser are SB3's (the prefix features have no parameters).
    """

    def __init__(self, *args, actor_inputs: int, **kwargs) -> None:
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)
        self.actor_inputs = int(actor_inputs)
        self.pi_features_extractor = PrefixFeatures(self.observation_space, self.actor_inputs)
        self.features_extractor = self.pi_features_extractor
