"""Tuned gains of the hand-designed contenders: the JSON they are stored in, and loading them.

``quadfibs tune`` (:mod:`experiments.study.tune`) writes ``<name>_tuned.json`` — the gains
under ``"gains"`` and the study's settings — and the shipped results live in
``baselines/tuned/``. Reading them sits here, below every user (the contender registry and
the tuner both), so that loading a tuned contender needs nothing from the tuner.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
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


AXES = ("x", "y", "z", "psi")
"""The fuzzy gains' channels, in their tuples' order."""


@dataclass(frozen=True)
class Bound:
    """A searched gain's range."""

    low: float
    high: float
    log: bool = True
    """Searched log-uniformly (else uniformly)."""


@dataclass(frozen=True)
class Tunable:
    """How a hand-designed contender is tuned: its search space and its gains' JSON.

    A contender is tunable when its registry entry (:mod:`agents.contenders`) names one;
    ``quadfibs tune`` searches :attr:`bounds` and ``<name>-tuned`` loads the result.
    """

    name: str
    """Command-line name of the untuned contender; ``<name>-tuned`` loads the result."""
    bounds: dict[str, Bound]
    """Searched parameters in the study's (and the trials table's) order."""
    default: Callable[[], dict[str, float]]
    """The hand-designed gains as parameters: the study's first trial."""
    gains: Callable[[dict[str, float]], Any]
    """Parameters → the contender's gains object."""
    compensator: Callable[[Any], Any]
    """Gains → a compensator for the default action scale."""
    to_json: Callable[[Any], dict]
    """Gains object → the JSON stored under ``"gains"``."""
    from_json: Callable[[dict], Any]
    """That JSON → the gains object."""
    description: str

    @property
    def shipped(self) -> Path:
        """The shipped result ``baselines/tuned/<name>_tuned.json``."""
        return shipped_path(self.name)


def _fuzzy_tunable() -> Tunable:
    from baselines.fuzzy import RETUNED_FUZZY_GAINS, FuzzyCompensator
    from quad_env.envs.task import DEFAULT_ACTION_SCALE

    # G3 stops at the action scale (5 N, 0.1 N·m): a larger output is clipped anyway.
    ranges = {"g1": ((0.1, 100.0),) * 4, "g2": ((0.05, 20.0),) * 4,
              "g3": ((0.2, 5.0), (0.2, 5.0), (0.2, 5.0), (0.001, 0.1))}
    bounds = {f"{g}_{a}": Bound(*ranges[g][i]) for g in ranges for i, a in enumerate(AXES)}

    def default() -> dict[str, float]:
        return {f"{g}_{a}": getattr(RETUNED_FUZZY_GAINS, g)[i]
                for g in ranges for i, a in enumerate(AXES)}

    def gains(params: dict[str, float]) -> FuzzyGains:
        return FuzzyGains(**{g: tuple(params[f"{g}_{a}"] for a in AXES) for g in ranges})

    return Tunable(
        name="fuzzy", bounds=bounds, default=default, gains=gains,
        compensator=lambda g: FuzzyCompensator(action_scale=DEFAULT_ACTION_SCALE, gains=g),
        to_json=fuzzy_to_json, from_json=fuzzy_from_json,
        description="the fuzzy compensator's 12 gains G1, G2, G3 for (x, y, z, ψ)")


def _dob_tunable() -> Tunable:
    from dataclasses import replace

    from baselines.dob import DEFAULT_DOB_GAINS, default_observer

    # τ from two control periods to 2 s; k from off to 1.5× cancellation (it may lead a lag).
    bounds = {**{f"tau_{c}": Bound(0.04, 2.0) for c in ("xy", "z", "psi")},
              **{f"gain_{c}": Bound(0.0, 1.5, log=False) for c in ("xy", "z", "psi")}}

    def default() -> dict[str, float]:
        return {k: getattr(DEFAULT_DOB_GAINS, k) for k in bounds}

    return Tunable(
        name="dob", bounds=bounds, default=default,
        gains=lambda params: replace(DEFAULT_DOB_GAINS, **params),
        compensator=lambda g: default_observer(gains=g),
        to_json=DOBGains.to_dict, from_json=DOBGains.from_dict,
        description="the disturbance observer's τ and k for (xy, z, ψ)")


FUZZY_TUNABLE = _fuzzy_tunable()
"""The fuzzy compensator's tuning: its 12 gains."""
DOB_TUNABLE = _dob_tunable()
"""The disturbance observer's tuning: τ and k per channel group."""


def shipped_path(name: str) -> Path:
    """The shipped result of contender ``name``: ``baselines/tuned/<name>_tuned.json``."""
    return SHIPPED / f"{name}_tuned.json"


def load_tuned(tunable: Tunable, path: str | Path | None = None):
    """The tuned gains of ``tunable``'s contender from a result file (default: the shipped one).

    Raises:
        ValueError: for a missing file or one made for another contender.
    """
    name = tunable.name
    p = Path(path) if path is not None else shipped_path(name)
    if not p.exists():
        raise ValueError(f"{str(p)!r} not found: run `quadfibs tune --compensator {name}` first")
    result = json.loads(p.read_text())
    made_for = result.get("compensator", "fuzzy")  # files before `tune` were the fuzzy's
    if made_for != name:
        raise ValueError(f"{str(p)!r} holds {made_for!r} gains, not {name!r}")
    return tunable.from_json(result["gains"])
