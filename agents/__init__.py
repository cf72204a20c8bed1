"""The learned contender: PPO residual training, checkpoints and the checkpoint compensator.

``agents.train.train`` trains; importing this package loads neither SB3 nor torch (the CLI
starts without them), its training modules do.
"""

from agents.checkpoints import list_checkpoints
from agents.config import TrainConfig
from agents.policy import CheckpointError, PPOCompensator

__all__ = ["CheckpointError", "PPOCompensator", "TrainConfig", "list_checkpoints"]
