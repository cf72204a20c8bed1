"""Build compensators from their command-line names (:data:`CHOICES`)."""

from __future__ import annotations

from pathlib import Path

from quad_env.task import DEFAULT_ACTION_SCALE

CHOICES = ("zero", "fuzzy", "fuzzy-paper", "fuzzy-tuned", "dob", "dob-tuned", "ppo", "ppo:PATH")
DEFAULT_CONTENDERS = ("zero", "fuzzy", "fuzzy-tuned", "dob", "dob-tuned", "ppo")
"""``quadfibs compare``'s contenders, in order: each is paired with every one before it."""


def shipped_policy() -> Path:
    """The PPO residual shipped with the package (weights-only), ``agents/shipped/policy.pt``."""
    import agents

    return Path(agents.__file__).resolve().parent / "shipped" / "policy.pt"


def make_dob(action_scale=DEFAULT_ACTION_SCALE, gains=None):
    """The disturbance observer on the IBS's nominal model and the default control period."""
    from baselines.dob import DisturbanceObserver, NominalModel
    from quad_env.params import DEFAULT_PARAMS
    from quad_env.simulator import Rates

    model = NominalModel.of(DEFAULT_PARAMS.vehicle, Rates().control_dt)
    return DisturbanceObserver(action_scale=action_scale, gains=gains, model=model)


def make_compensator(spec: str, action_scale=DEFAULT_ACTION_SCALE):
    """The compensator named ``spec``; ``ppo`` alone is the shipped policy.

    Raises:
        ValueError: for an unknown name (listing the valid ones) or a bad checkpoint.
    """
    from baselines import PAPER_FUZZY_GAINS, FuzzyCompensator, ZeroCompensator

    if spec == "zero":
        return ZeroCompensator()
    if spec == "fuzzy":
        return FuzzyCompensator(action_scale=action_scale)
    if spec == "fuzzy-paper":
        comp = FuzzyCompensator(action_scale=action_scale, gains=PAPER_FUZZY_GAINS)
        comp.name = "fuzzy-paper"
        return comp
    if spec == "fuzzy-tuned":
        from experiments.tune import load_tuned

        comp = FuzzyCompensator(action_scale=action_scale, gains=load_tuned("fuzzy"))
        comp.name = "fuzzy-tuned"
        return comp
    if spec == "dob":
        return make_dob(action_scale)
    if spec == "dob-tuned":
        from experiments.tune import load_tuned

        comp = make_dob(action_scale, load_tuned("dob"))
        comp.name = "dob-tuned"
        return comp
    if spec == "ppo" or spec.startswith("ppo:"):
        from agents.policy import PPOCompensator

        raw = spec[4:]
        if spec != "ppo" and not raw.strip():
            raise ValueError("ppo:PATH needs a path, e.g. ppo:runs/ppo/policy.pt")
        return PPOCompensator.load(shipped_policy() if spec == "ppo" else Path(raw))
    raise ValueError(f"unknown compensator {spec!r}; valid: {', '.join(CHOICES)}")
