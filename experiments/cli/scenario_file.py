"""Scenarios from TOML files (``--scenario-file``) and the ``quadfibs scenarios`` listing.

A file holds one scenario with the field names of :class:`quad_env.episodes.scenarios.Scenario`, at
the top level or under ``[scenario]``; ranges are two-element arrays ``[low, high]``, and a time
that never comes (``wind_duration``, ``mass_time``) is ``[inf, inf]``::

    name = "gusty-figure8"
    duration = 20.0
    trajectories = ["figure8"]
    gust_std = [1.0, 2.0]
    held_out = "gust_std"

The values are checked by ``Scenario`` itself, with its messages: a wrong type or shape, a
number out of its domain or beyond its bound (``duration`` <= 3600 s), an unknown field — one
line naming the field and what is valid, before any episode runs.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

from quad_env.episodes.field_checks import show
from quad_env.episodes.scenarios import SCENARIOS, Scenario, ScenarioBase

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    """A :class:`Scenario` from plain data (TOML arrays become tuples).

    Raises:
        ValueError: for a missing name, an unknown field (listing the valid ones), a name that
            is already a built-in family, or a value ``Scenario`` refuses.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{source}: holds {show(data)}; valid: a table of Scenario's fields")
    fields = {f.name for f in dataclasses.fields(Scenario)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ValueError(f"{source}: unknown field(s) {unknown}; valid: {sorted(fields)}")
    if not isinstance(data.get("name"), str) or not data["name"]:
        raise ValueError(f"{source}: needs a name (a string)")
    if data["name"] in SCENARIOS:
        raise ValueError(f"{source}: name {data['name']!r} is a built-in family; choose "
                         "another so that results cannot be mistaken for it")
    try:
        return Scenario(**{k: _tuples(v) for k, v in data.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {one_line(exc)}") from None


def load_scenario_file(path: str | Path) -> Scenario:
    """The scenario a TOML file defines (see the module docstring)."""
    p = Path(path)
    source = f"scenario file {str(p)!r}"
    if not p.is_file():
        raise ValueError(f"{source} is a folder, not a file" if p.is_dir()
                         else f"{source} not found")
    try:
        data = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{source} is not valid TOML: {one_line(exc)}") from None
    except OSError as exc:
        raise ValueError(f"{source} cannot be read ({exc.strerror or exc})") from None
    if "scenario" in data:
        others = sorted(set(data) - {"scenario"})
        if others:
            raise ValueError(f"{source}: {others} beside the [scenario] table; valid: every "
                             "field under [scenario], or every field at the top level")
        data = data["scenario"]
    return scenario_from_dict(data, source)


def one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split())


def _range(value: Any) -> str:
    if isinstance(value, tuple) and len(value) == 2 and all(
            isinstance(v, int | float) for v in value):
        lo, hi = value
        return f"{lo:g}" if lo == hi else f"{lo:g}–{hi:g}"
    return str(value)


def described(cls: type[ScenarioBase] = Scenario) -> tuple[str, ...]:
    """Fields the listing shows where a family differs from a plain scenario of ``cls``.

    The settings its kinds mark ``listed``, in draw order, then ``authority``.
    """
    return (*(name for k in cls.DRAWS for name, s in k.settings.items() if s.listed),
            "authority")


def draws(s: ScenarioBase) -> str:
    """What a family draws: each field that differs from the defaults, with its range."""
    plain = type(s)("plain")
    parts = []
    for name in described(type(s)):
        value = getattr(s, name)
        if value != getattr(plain, name):
            shown = "/".join(dict.fromkeys(value)) if name == "trajectories" else _range(value)
            parts.append(f"{name} {shown}")
    return "; ".join(parts)


def listing(scenarios: dict[str, Scenario] = SCENARIOS) -> list[list[str]]:
    """Rows of ``quadfibs scenarios``: name, version, duration, what it draws, held-out axis."""
    return [[s.name, str(s.version), f"{s.duration:g} s", draws(s), s.held_out or "–"]
            for s in scenarios.values()]
