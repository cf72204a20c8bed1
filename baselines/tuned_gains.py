"""Tuned gains of the hand-designed contenders: the JSON they are stored in, and loading them.

``quadfibs tune`` (:mod:`experiments.study.tune`) writes ``<name>_tuned.json`` — the gains
under ``"gains"`` and the study's settings — and the shipped results live in
``baselines/tuned/``. Reading them sits here, below every user (the contender registry and
the tuner both), so that loading a tuned contender needs nothing from the tuner.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from baselines.dob import DOBGains
from baselines.fuzzy import FuzzyGains

SHIPPED = Path(__file__).resolve().parent / "tuned"
"""Where the shipped results live (``baselines/tuned/<name>_tuned.json``)."""


def fuzzy_to_json(gains: FuzzyGains) -> dict:
    return {"g1": list(gains.g1), "g2": list(gains.g2), "g3": list(gains.g3)}


def fuzzy_from_json(data: dict) -> FuzzyGains:
    return FuzzyGains(g1=tuple(data["g1"]), g2=tuple(data["g2"]), g3=tuple(data["g3"]))


CODECS: dict[str, tuple[Callable[[Any], dict], Callable[[dict], Any]]] = {
    "fuzzy": (fuzzy_to_json, fuzzy_from_json),
    "dob": (DOBGains.to_dict, DOBGains.from_dict),
}
"""Per tunable contender: its gains → JSON, and back."""


def shipped_path(name: str) -> Path:
    """The shipped result of contender ``name``: ``baselines/tuned/<name>_tuned.json``."""
    return SHIPPED / f"{name}_tuned.json"


def load_tuned(name: str = "fuzzy", path: str | Path | None = None):
    """The tuned gains of contender ``name`` from a result file (default: the shipped one).

    Raises:
        ValueError: for an unknown contender, a missing file or one made for another contender.
    """
    if name not in CODECS:
        raise ValueError(f"no tuned gains for {name!r}; valid: {', '.join(CODECS)}")
    p = Path(path) if path is not None else shipped_path(name)
    if not p.exists():
        raise ValueError(f"{str(p)!r} not found: run `quadfibs tune --compensator {name}` first")
    result = json.loads(p.read_text())
    made_for = result.get("compensator", "fuzzy")  # files before `tune` were the fuzzy's
    if made_for != name:
        raise ValueError(f"{str(p)!r} holds {made_for!r} gains, not {name!r}")
    return CODECS[name][1](result["gains"])
