"""Build compensators from names, import paths or installed packages' entry points.

A name is one of :data:`CHOICES`; an import path is ``module:attr`` (Gymnasium's convention);
an installed package lists its contenders under the entry-point group :data:`ENTRY_POINTS`.
Anything that satisfies :class:`baselines.compensator.Compensator` can contend: it is checked
once, before any simulation, on two zero observations of its mode.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

import agents
from agents.basis import shipped_basis
from agents.student import shipped_student
from baselines import PAPER_FUZZY_GAINS, FuzzyCompensator, ZeroCompensator
from baselines.compensator import ACTION_DIM, Compensator
from baselines.dob import default_observer
from baselines.tuned_gains import load_tuned
from quad_env.envs.task import DEFAULT_ACTION_SCALE, OBSERVATION_MODES

ENTRY_POINTS = "quadfibs.compensators"
"""Entry-point group under which an installed package lists its contenders by name."""


def shipped_policy(name: str = "ppo") -> Path:
    """A policy shipped with the package (weights-only), by name.

    ``ppo`` is the residual on bare IBS (``agents/shipped/policy.pt``), ``ppo-dob`` the residual
    on the disturbance observer (``agents/shipped/ppo-dob/policy.pt``), ``ppo-asym`` the
    asymmetric actor-critic's actor on the observer on the accelerometer
    (``agents/shipped/ppo-asym/policy.pt``).
    """
    root = Path(agents.__file__).resolve().parent / "shipped"
    if name not in SHIPPED_POLICIES:
        raise ValueError(f"no shipped policy {name!r}; valid: {', '.join(SHIPPED_POLICIES)}")
    return root / SHIPPED_POLICIES[name]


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
    """One built-in contender: how to build it and how the report and figures show it."""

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
    pairs: tuple[str, ...] = ()
    """Contenders the report's per-family conclusion sets it against (when both ran)."""
    description: str = ""


REGISTRY: dict[str, Contender] = {c.name: c for c in (
    Contender("zero", lambda s: ZeroCompensator(), "bare IBS", "C0", False,
              description="no compensation: the IBS alone"),
    Contender("fuzzy", lambda s: FuzzyCompensator(action_scale=s), "fuzzy", "C1", False,
              ("zero",), "the paper's Sugeno fuzzy compensator, retuned gains"),
    Contender("fuzzy-paper",
              lambda s: _named(FuzzyCompensator(action_scale=s, gains=PAPER_FUZZY_GAINS),
                               "fuzzy-paper"),
              "fuzzy-paper", "C7", False, ("zero",),
              "the fuzzy compensator with the paper's own gains"),
    Contender("fuzzy-tuned",
              lambda s: _named(FuzzyCompensator(action_scale=s, gains=load_tuned("fuzzy")),
                               "fuzzy-tuned"),
              "fuzzy-tuned", "C4", False, (),
              "the fuzzy compensator with gains tuned by `quadfibs tune`"),
    Contender("dob", lambda s: default_observer(s), "dob", "C3", False, ("zero", "fuzzy-tuned"),
              "a disturbance observer on the nominal model"),
    Contender("dob-tuned", lambda s: _named(default_observer(s, load_tuned("dob")), "dob-tuned"),
              "dob-tuned", "C5", False, (),
              "the disturbance observer with gains tuned by `quadfibs tune`"),
    Contender("ppo", lambda s: load_policy(shipped_policy()), "PPO", "C2", True,
              ("fuzzy", "zero", "dob"), "the shipped PPO residual (`--policy` replaces it)"),
    Contender("ppo-dob", lambda s: _named(load_policy(shipped_policy("ppo-dob")), "ppo-dob"),
              "PPO on dob", "C6", True, ("dob", "zero", "ppo"),
              "the shipped PPO residual on the disturbance observer (issue 33)"),
    Contender("dob-imu", lambda s: default_observer(s, source="accelerometer"), "dob-imu", "C8",
              False, ("dob", "zero"), "the observer's filter on the accelerometer "
              "(quad_env.envs.observer, source accelerometer; baselines.adaptive's constant "
              "basis)"),
    Contender("basis", shipped_basis, "learned basis", "C9", True,
              ("dob-imu", "dob", "zero"), "the shipped learned basis with online adaptation "
              "(agents.basis, issue 34)"),
    Contender("ppo-asym", lambda s: _named(load_policy(shipped_policy("ppo-asym")), "ppo-asym"),
              "PPO on dob-imu, asymmetric", "teal", True, ("dob-imu", "dob", "zero"),
              "the shipped actor of an asymmetric actor-critic (the critic read the privileged "
              "observation), a residual on the observer on the accelerometer (issue 34)"),
    Contender("student", shipped_student, "history student", "gold", True,
              ("dob-imu", "dob", "zero"), "the shipped GRU student of a privileged teacher, a "
              "residual on the observer on the accelerometer (agents.student, issue 34)"),
)}
"""The built-in contenders by name: a new one is one entry here."""
REPORT_ORDER = (("ppo-dob", "dob"), ("basis", "dob-imu"), ("ppo-asym", "dob-imu"),
                ("student", "dob-imu"), ("dob-imu", "dob"),
                ("ppo", "fuzzy"), ("ppo", "zero"), ("fuzzy", "zero"), ("dob", "zero"),
                ("dob", "fuzzy-tuned"), ("ppo", "dob"), ("ppo-dob", "zero"), ("ppo-dob", "ppo"))
"""The order in which the report's per-family conclusion sets pairs against each other
(pairs of the registry not listed follow in registry order)."""
CHOICES = (*REGISTRY, "ppo:PATH", "sb3:PATH", "MODULE:ATTR")
DEFAULT_CONTENDERS = ("zero", "fuzzy", "fuzzy-tuned", "dob", "dob-tuned", "ppo", "ppo-dob",
                      "dob-imu", "basis", "ppo-asym", "student")
"""``quadfibs compare``'s contenders, in order: each is paired with every one before it."""
_SPARE_COLOURS = [c for c in (*(f"C{k}" for k in range(10)), "navy", "teal", "salmon",
                              "orchid", "black")
                  if c not in {e.colour for e in REGISTRY.values()}]


def label(name: str) -> str:
    """How the report's sentences name contender ``name`` (its own name if not built in)."""
    entry = REGISTRY.get(name)
    return entry.label if entry else name


def colour(name: str, index: int) -> str:
    """Contender ``name``'s colour; others take the colours no built-in one uses, in order."""
    entry = REGISTRY.get(name)
    return entry.colour if entry else _SPARE_COLOURS[index % len(_SPARE_COLOURS)]


def is_learned(name: str) -> bool:
    """A contender trained from data: built in as such, or a policy file (ppo:, sb3:)."""
    entry = REGISTRY.get(name)
    return entry.learned if entry else name.startswith(("ppo", "sb3"))


def report_pairs() -> list[tuple[str, str]]:
    """Every (contender, against) pair the registry asks the report to state, in order."""
    listed = [(a, b) for a, c in REGISTRY.items() for b in c.pairs]
    return [p for p in REPORT_ORDER if p in listed] + [p for p in listed
                                                       if p not in REPORT_ORDER]


def make_compensator(spec: str, action_scale=DEFAULT_ACTION_SCALE):
    """The compensator named ``spec``; ``ppo`` alone is the shipped policy.

    Raises:
        ValueError: for an unknown name (listing the valid ones) or a bad checkpoint.
    """
    if spec in REGISTRY:
        return REGISTRY[spec].build(action_scale)
    if spec.startswith("ppo:"):
        raw = spec[4:]
        if not raw.strip():
            raise ValueError("ppo:PATH needs a path, e.g. ppo:runs/ppo/policy.pt")
        return load_policy(raw)
    if spec.startswith("sb3:"):
        if not spec[4:].strip():
            raise ValueError("sb3:PATH needs a path, e.g. sb3:runs/sac/model.zip")
        from agents.sb3_policy import load_sb3

        return checked(load_sb3(spec[4:]), spec)
    plugins = installed()
    if spec in plugins:
        return checked(_build(_load(plugins[spec], spec), spec, action_scale), spec)
    if ":" in spec:
        return checked(_build(_import(spec), spec, action_scale), spec)
    extra = f"; installed: {', '.join(sorted(plugins))}" if plugins else ""
    raise ValueError(f"unknown compensator {spec!r}; valid: {', '.join(CHOICES)}{extra}")


class ContenderError(TypeError, ValueError):
    """A contender that cannot be built or does not fit the Compensator contract."""


def installed() -> dict[str, metadata.EntryPoint]:
    """Contenders installed packages list under :data:`ENTRY_POINTS`, by name."""
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINTS)}


def _load(ep: metadata.EntryPoint, spec: str) -> Any:
    try:
        return ep.load()
    except Exception as exc:
        raise ContenderError(f"contender {spec!r} (entry point {ep.value}) cannot be loaded "
                             f"({type(exc).__name__}: {exc})") from None


def _import(spec: str) -> Any:
    """The object an import path ``module:attr`` (``attr`` may be dotted) names."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ContenderError(f"contender {spec!r}: an import path is MODULE:ATTR, e.g. "
                             "mypkg.controllers:MyCompensator")
    try:
        # As uvicorn and friends do: a module in the current directory imports too (a
        # console script's sys.path starts at its own bin/, not at the user's folder).
        with _cwd_on_path():
            obj = importlib.import_module(module_name)
    except Exception as exc:
        raise ContenderError(f"contender {spec!r}: cannot import module {module_name!r} "
                             f"({type(exc).__name__}: {exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ContenderError(f"contender {spec!r}: {module_name!r} has no attribute "
                                 f"{attr!r}")
        obj = getattr(obj, part)
    return obj


@contextlib.contextmanager
def _cwd_on_path():
    cwd = os.getcwd()
    added = cwd not in sys.path
    if added:
        sys.path.insert(0, cwd)
    try:
        yield
    finally:
        if added and cwd in sys.path:
            sys.path.remove(cwd)


def _build(obj: Any, spec: str, action_scale) -> Any:
    """``obj`` if it is a compensator, else what calling it (a class, a factory) returns.

    It gets ``action_scale`` (ΔFx, ΔFy, ΔFz in N, ΔMψ in N·m) if it takes one.
    """
    if not isinstance(obj, type) and isinstance(obj, Compensator):
        return obj
    if not callable(obj):
        return obj  # checked() names what it is
    try:
        takes_scale = "action_scale" in inspect.signature(obj).parameters
    except (TypeError, ValueError):
        takes_scale = False
    try:
        return obj(action_scale=np.asarray(action_scale)) if takes_scale else obj()
    except Exception as exc:
        raise ContenderError(f"contender {spec!r}: calling {getattr(obj, '__name__', obj)}() "
                             f"failed ({type(exc).__name__}: {exc})") from None


def checked(comp: Any, label: str) -> Any:
    """``comp`` if it fits the Compensator contract on two zero observations of its mode.

    Raises:
        ContenderError: naming what does not fit (before any simulation).
    """
    what = f"contender {label!r} ({type(comp).__name__})"
    if isinstance(comp, type) or not isinstance(comp, Compensator):
        raise ContenderError(f"{what} is not a Compensator: it needs reset() and "
                             "__call__(obs of shape (n, obs_dim)) -> actions of shape (n, 4) "
                             "in [-1, 1] (baselines.compensator.Compensator)")
    mode = getattr(comp, "observation", "full")
    if mode not in OBSERVATION_MODES:
        raise ContenderError(f"{what}: observation mode {mode!r}; valid: "
                             f"{', '.join(OBSERVATION_MODES)}")
    try:
        comp.reset()
        action = np.asarray(comp(np.zeros((2, OBSERVATION_MODES[mode]))), dtype=np.float64)
        comp.reset()
    except Exception as exc:
        raise ContenderError(f"{what}: on two zero observations of mode {mode!r} it raised "
                             f"{type(exc).__name__}: {exc}") from None
    if action.shape != (2, ACTION_DIM):
        raise ContenderError(f"{what}: for 2 observations it returned shape {action.shape}; "
                             "needs (2, 4)")
    if not np.all(np.isfinite(action)) or np.abs(action).max() > 1.0:
        raise ContenderError(f"{what}: its actions must be finite and in [-1, 1]; got "
                             f"{action.tolist()}")
    return comp


def contender(entry: Any, policy: str | None = None) -> tuple[str, Any]:
    """``(label, compensator)`` for a name, an import path or a compensator object.

    ``ppo`` is ``policy`` when given; an object is labelled by its ``name`` attribute, else
    by its class name.
    """
    if isinstance(entry, str):
        spec = f"ppo:{policy}" if entry == "ppo" and policy else entry
        return entry, make_compensator(spec)
    label = str(getattr(entry, "name", "") or type(entry).__name__)
    return label, checked(entry, label)
