"""The learned contender: PPO residual training, checkpoints and the checkpoint compensator."""

from agents.policy import CheckpointError, PPOCompensator
from agents.train import TrainConfig, list_checkpoints, train

__all__ = ["CheckpointError", "PPOCompensator", "TrainConfig", "list_checkpoints", "train"]
