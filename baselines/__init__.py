"""Compensators that need no training: the zero compensator and the paper's fuzzy compensator."""

from baselines.compensator import Compensator, resolve_action_scale
from baselines.fuzzy import (
    PAPER_FUZZY_GAINS,
    RETUNED_FUZZY_GAINS,
    FuzzyCompensator,
    FuzzyGains,
)
from baselines.zero import ZeroCompensator

__all__ = [
    "Compensator",
    "FuzzyCompensator",
    "FuzzyGains",
    "PAPER_FUZZY_GAINS",
    "RETUNED_FUZZY_GAINS",
    "ZeroCompensator",
    "resolve_action_scale",
]
