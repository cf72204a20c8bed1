"""Build compensators from names, import paths or installed packages' entry points.

A name is one of :data:`CHOICES`; an import path is ``module:attr`` (Gymnasium's convention);
an installed package lists its contenders under the entry-point group :data:`ENTRY_POINTS`.
The built-in contenders and every list of them are one registry, :mod:`agents.contenders`.
Anything that satisfies :class:`baselines.compensator.Compensator` can contend: it is checked
once, before any simulation, on two zero observations of its mode.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import os
import sys
from importlib import metadata
from typing import Any

import numpy as np

from agents.contenders import (  # noqa: F401  (re-exported: the registry's public names)
    DEFAULT_CONTENDERS,
    REFERENCES,
    REGISTRY,
    REPORT_ORDER,
    SHIPPED_POLICIES,
    Contender,
    is_learned,
    is_privileged,
    label,
    lists,
    load_policy,
    shipped_policy,
)
from baselines.compensator import ACTION_DIM, Compensator
from quad_env.envs.task import DEFAULT_ACTION_SCALE, OBSERVATION_MODES

ENTRY_POINTS = "quadfibs.compensators"
"""Entry-point group under which an installed package lists its contenders by name."""


CHOICES = (*REGISTRY, "ppo:PATH", "sb3:PATH", "MODULE:ATTR")
_SPARE_COLOURS = [c for c in (*(f"C{k}" for k in range(10)), "navy", "teal", "salmon",
                              "orchid", "black")
                  if c not in {e.colour for e in REGISTRY.values()}]


def colour(name: str, index: int) -> str:
    """Contender ``name``'s colour; others take the colours no built-in one uses, in order."""
    entry = REGISTRY.get(name)
    return entry.colour if entry else _SPARE_COLOURS[index % len(_SPARE_COLOURS)]


def report_pairs() -> list[tuple[str, str]]:
    """Every (contender, against) pair the registry asks the report to state, in order."""
    return list(lists().report_order)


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


def checked(comp: Any, shown: str) -> Any:
    """``comp`` if it fits the Compensator contract on two zero observations of its mode.

    Raises:
        ContenderError: naming what does not fit (before any simulation).
    """
    what = f"contender {shown!r} ({type(comp).__name__})"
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
    shown = str(getattr(entry, "name", "") or type(entry).__name__)
    return shown, checked(entry, shown)
