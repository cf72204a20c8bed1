"""The built-in contenders: one entry each, and every list of them derived from the entries.

A contender is one :class:`Contender` in :data:`REGISTRY`: how to build it, how the report and
the figures show it, whether it is learned, which pairs the report states (and in what
order), whether ``quadfibs compare`` flies it by default, whether it is a reference line of
the learning curves, and, for a hand-designed one that can be tuned, its
:class:`~baselines.tuned_gains.Tunable`. :data:`DEFAULT_CONTENDERS`, :data:`REPORT_ORDER`,
:data:`REFERENCES`, :data:`HAND_DESIGNED_DEFAULTS` and ``quadfibs tune``'s contenders are
read off the entries. The registry sits on the agents floor so that training's validation
can take its reference lines from it; :mod:`experiments.compensators` builds contenders from
names, import paths and entry points on top of it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.basis import shipped_basis
from agents.student import shipped_student
from baselines import PAPER_FUZZY_GAINS, FuzzyCompensator, ZeroCompensator
from baselines.dob import default_observer
from baselines.l1 import default_l1
from baselines.oracle import OracleCompensator
from baselines.tuned_gains import DOB_TUNABLE, FUZZY_TUNABLE, Tunable, load_tuned

SHIPPED = Path(__file__).resolve().parent / "shipped"


def shipped_policy(name: str = "ppo") -> Path:
    """A policy shipped with the package (weights-only), by contender name.

    ``ppo`` is the residual on bare IBS (``agents/shipped/policy.pt``), ``ppo-dob`` the residual
    on the disturbance observer (``agents/shipped/ppo-dob/policy.pt``), ``ppo-asym`` the
    asymmetric actor-critic's actor on the observer on the accelerometer
    (``agents/shipped/ppo-asym/policy.pt``).
    """
    if name not in SHIPPED_POLICIES:
        raise ValueError(f"no shipped policy {name!r}; valid: {', '.join(SHIPPED_POLICIES)}")
    return SHIPPED / SHIPPED_POLICIES[name]


SHIPPED_POLICIES = {"ppo": "policy.pt", "ppo-dob": "ppo-dob/policy.pt",
                    "ppo-asym": "ppo-asym/policy.pt"}
"""Shipped policies by contender name, relative to ``agents/shipped/``."""


def load_policy(path: str | Path):
    """A weights-only (or SB3 zip) PPO policy file as a compensator (torch loads here)."""
    from agents.policy import PPOCompensator

    return PPOCompensator.load(Path(path))


def _named(comp, name: str):
    comp.name = name
    return comp


@dataclass(frozen=True)
class Contender:
    """One built-in contender: how to build it, how reports show it, where it takes part."""

    name: str
    """Command-line name (``--compensators NAME``)."""
    build: Callable[[Any], Any]
    """Action scale (4,) [N, N, N, N·m] → a fresh compensator."""
    label: str
    """Name in the report's sentences."""
    colour: str
    """Matplotlib colour in every figure."""
    learned: bool
    """Trained from data (the report sets it against the best hand-designed contender)."""
    pairs: tuple[str | tuple[str, int], ...] = ()
    """Contenders the report's per-family conclusion sets it against (when both ran); a
    ``(name, rank)`` pair is stated at that place of :data:`REPORT_ORDER`, the others after
    every ranked pair, in registry order."""
    description: str = ""
    default: bool = False
    """``quadfibs compare`` flies it by default (in registry order)."""
    reference: bool = False
    """A reference line of every training run's validation curve (``eval.csv``)."""
    tunable: Tunable | None = None
    """How ``quadfibs tune --compensator NAME`` tunes it (hand-designed contenders only)."""
    privileged: bool = False
    """It reads what no contender may (the true disturbance): a bound the report states beside
    the others, never the best of a family, never one side of a learned/hand-designed claim."""


REGISTRY: dict[str, Contender] = {c.name: c for c in (
    Contender("zero", lambda s: ZeroCompensator(), "bare IBS", "C0", False,
              description="no compensation: the IBS alone", default=True, reference=True),
    Contender("fuzzy", lambda s: FuzzyCompensator(action_scale=s), "fuzzy", "C1", False,
              (("zero", 7),), "the paper's Sugeno fuzzy compensator, retuned gains",
              default=True, reference=True, tunable=FUZZY_TUNABLE),
    Contender("fuzzy-paper",
              lambda s: _named(FuzzyCompensator(action_scale=s, gains=PAPER_FUZZY_GAINS),
                               "fuzzy-paper"),
              "fuzzy-paper", "C7", False, ("zero",),
              "the fuzzy compensator with the paper's own gains"),
    Contender("fuzzy-tuned",
              lambda s: _named(FuzzyCompensator(action_scale=s,
                                                gains=load_tuned(FUZZY_TUNABLE)),
                               "fuzzy-tuned"),
              "fuzzy-tuned", "C4", False, (),
              "the fuzzy compensator with gains tuned by `quadfibs tune`", default=True),
    Contender("dob", lambda s: default_observer(s), "dob", "C3", False,
              (("zero", 8), ("fuzzy-tuned", 9)), "a disturbance observer on the nominal model",
              default=True, reference=True, tunable=DOB_TUNABLE),
    Contender("dob-tuned",
              lambda s: _named(default_observer(s, load_tuned(DOB_TUNABLE)), "dob-tuned"),
              "dob-tuned", "C5", False, (),
              "the disturbance observer with gains tuned by `quadfibs tune`", default=True),
    Contender("ppo", lambda s: load_policy(shipped_policy()), "PPO", "C2", True,
              (("fuzzy", 5), ("zero", 6), ("dob", 10)),
              "the shipped PPO residual (`--policy` replaces it)", default=True),
    Contender("ppo-dob", lambda s: _named(load_policy(shipped_policy("ppo-dob")), "ppo-dob"),
              "PPO on dob", "C6", True, (("dob", 0), ("zero", 11), ("ppo", 12)),
              "the shipped PPO residual on the disturbance observer (issue 33)", default=True),
    Contender("dob-imu", lambda s: default_observer(s, source="accelerometer"), "dob-imu", "C8",
              False, (("dob", 4), "zero"), "the observer's filter on the accelerometer "
              "(quad_env.envs.observer, source accelerometer; baselines.adaptive's constant "
              "basis)", default=True, reference=True),
    Contender("l1", lambda s: default_l1(s), "L1", "salmon", False, ("dob", "zero"),
              "the L1 adaptive augmentation of the translational dynamics (baselines.l1): the "
              "observer with τ = 1/ω_c and share e^{−aT}, no thrust floor, yaw off; untuned"),
    Contender("oracle", lambda s: OracleCompensator(s), "oracle (privileged)", "black", False,
              ("zero",), "the true disturbance at each control period's start, cancelled "
              "within the slot's bounds (baselines.oracle): the limit of compensation, "
              "privileged", privileged=True),
    Contender("basis", shipped_basis, "learned basis", "C9", True,
              (("dob-imu", 1), "dob", "zero"), "the shipped learned basis with online "
              "adaptation (agents.basis, issue 34)", default=True),
    Contender("ppo-asym", lambda s: _named(load_policy(shipped_policy("ppo-asym")), "ppo-asym"),
              "PPO on dob-imu, asymmetric", "teal", True, (("dob-imu", 2), "dob", "zero"),
              "the shipped actor of an asymmetric actor-critic (the critic read the privileged "
              "observation), a residual on the observer on the accelerometer (issue 34)",
              default=True),
    Contender("student", shipped_student, "history student", "gold", True,
              (("dob-imu", 3), "dob", "zero"), "the shipped GRU student of a privileged "
              "teacher, a residual on the observer on the accelerometer (agents.student, "
              "issue 34)", default=True),
)}
"""The built-in contenders by name: a new one is one entry here."""


@dataclass(frozen=True)
class Lists:
    """Every list of contenders, read off a registry's entries (:func:`lists`)."""

    default: tuple[str, ...]
    """``quadfibs compare``'s contenders, in order: each is paired with every one before it."""
    report_order: tuple[tuple[str, str], ...]
    """Every (contender, against) pair the report states, in the order it states them."""
    references: tuple[str, ...]
    """The reference lines of a training run's validation curve."""
    hand_designed_defaults: tuple[str, ...]
    """The default contenders that are not learned (a sweep's references on the test stream)."""
    tunables: tuple[str, ...]
    """The contenders ``quadfibs tune`` knows."""
    privileged: tuple[str, ...]
    """The privileged ones (bounds, never candidates)."""


def lists(registry: dict[str, Contender] | None = None) -> Lists:
    """The lists of ``registry`` (default: :data:`REGISTRY` as it is now)."""
    registry = REGISTRY if registry is None else registry
    pairs = []
    for name, c in registry.items():
        for p in c.pairs:
            against, rank = (p, None) if isinstance(p, str) else p
            pairs.append(((name, against), rank))
    ranked = sorted((x for x in pairs if x[1] is not None), key=lambda x: x[1])
    default = tuple(n for n, c in registry.items() if c.default)
    return Lists(
        default=default,
        report_order=tuple(pair for pair, _ in ranked) + tuple(pair for pair, rank in pairs
                                                              if rank is None),
        references=tuple(n for n, c in registry.items() if c.reference),
        hand_designed_defaults=tuple(n for n in default if not registry[n].learned
                                     and not registry[n].privileged),
        tunables=tuple(c.tunable.name for c in registry.values() if c.tunable is not None),
        privileged=tuple(n for n, c in registry.items() if c.privileged))


_LISTS = lists()
REPORT_ORDER = _LISTS.report_order
DEFAULT_CONTENDERS = _LISTS.default
HAND_DESIGNED_DEFAULTS = _LISTS.hand_designed_defaults
REFERENCES = _LISTS.references


def label(name: str) -> str:
    """How the report's sentences name contender ``name`` (its own name if not built in)."""
    entry = REGISTRY.get(name)
    return entry.label if entry else name


def is_privileged(name: str) -> bool:
    """A bound that reads what no contender may (built in as such): never a family's best."""
    entry = REGISTRY.get(name)
    return bool(entry and entry.privileged)


def is_learned(name: str) -> bool:
    """A contender trained from data: built in as such, or a policy file (ppo:, sb3:)."""
    entry = REGISTRY.get(name)
    return entry.learned if entry else name.startswith(("ppo", "sb3"))
