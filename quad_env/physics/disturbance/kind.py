"""What a disturbance kind is: its scenario fields, its draws, its channels, its margin.

Every kind of disturbance is one module of this package holding all of it:

* the :class:`~quad_env.episodes.scenarios.Scenario` fields it reads, each a
  :class:`Setting` (annotation, default, unit and meaning, valid domain, whether the
  ``quadfibs scenarios`` listing shows it): ``Scenario`` is built from them
  (:func:`quad_env.episodes.scenarios.scenario_class`), with the kind's own checks
  (:meth:`Kind.check`) and its say on whether a family is random (:meth:`Kind.random`);
* its draw (:attr:`Kind.draw`: every call to the episode's generator, in order, compiled) and
  how it fills an episode (:meth:`Kind.apply`: its slots of the disturbance row or the plant
  vector);
* its plant channel: the compiled function the closed loop reads it through (a force, an air
  velocity, a mass scale, a plant coefficient);
* its share of the authority balance (:meth:`Kind.authority`): what it asks of the rotors.

The order in which the scenario draws the kinds is :data:`quad_env.episodes.scenarios.DRAWS`
(tested): a kind added at the end, drawing only in the families that have it, leaves every
other family's episodes as they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_env.jit import inline
from quad_env.layout import Layout


@dataclass(frozen=True)
class Domain:
    """The values a scenario field may take: every value ``> low`` (strict) or ``>= low``."""

    low: float = 0.0
    strict: bool = False
    inf_ok: bool = False
    """Infinity is allowed (a time that never comes)."""

    def check(self, name: str, value: Any) -> None:
        """Raise a one-line ValueError naming ``Scenario.name`` unless ``value`` is valid."""
        if value is None:
            return
        for v in np.atleast_1d(np.asarray(value, dtype=np.float64)).ravel():
            ok = ((v > self.low if self.strict else v >= self.low)
                  and (math.isfinite(v) or (self.inf_ok and v > 0)))
            if not ok:
                bound = f"> {self.low}" if self.strict else f">= {self.low}"
                raise ValueError(f"Scenario.{name} = {value!r} is invalid; valid: values {bound}"
                                 + (" (inf allowed)" if self.inf_ok else ", finite"))


@dataclass
class Balance:
    """What ``n`` episodes' kinds add to the quasi-steady force balance (authority).

    To follow the reference the rotors must produce ``m(t)·(a_d + g e_z) − F(t)``: the
    compiled balance (:func:`quad_env.episodes.authority.requirement`) evaluates the payload's
    mass and the force wind's force on the time grid through their own channels; the kinds
    whose demand is not a channel of the plant set it here.

    Attributes:
        t: the grid ``(T,)`` [s].
        thrust_max: the rotors' maximum thrust ``(n,)`` [N] (the coefficient errors').
        air_force: moving air's equivalent force ``(n, 3)`` [N, world], in the wind window.
        air_trim: the measured trim table (speeds [m/s], tilts [rad]) moving air is read by.
    """

    t: np.ndarray
    thrust_max: np.ndarray
    air_force: np.ndarray | None = None
    air_trim: tuple[np.ndarray, np.ndarray] | None = None


RANGES = ("Range", "Range | None")
"""Annotations of a (low, high) setting, drawn uniformly."""


@dataclass(frozen=True)
class Setting:
    """One :class:`~quad_env.episodes.scenarios.Scenario` field, declared by the kind reading it.

    Attributes:
        default: its value in a plain scenario (a kind at its default draws nothing that acts).
        doc: what it is, with its unit.
        annotation: its type, as the field checks read it (``Range``, ``Range | None``,
            ``float``, ``tuple[float, float, float] | None`` …; quad_env.episodes.field_checks).
        domain: the numbers it may hold (None: no numbers, e.g. names).
        listed: shown by ``quadfibs scenarios`` where a family differs from the default.
        choices: the names a field of names may take.
    """

    default: Any = (0.0, 0.0)
    doc: str = ""
    annotation: str = "Range"
    domain: Domain | None = field(default_factory=Domain)
    listed: bool = False
    choices: tuple[str, ...] = ()


@dataclass(frozen=True)
class Kind:
    """One kind of disturbance (see the module docstring); subclasses override the methods.

    Its draws are compiled (numba, on the episode's own ``np.random.Generator``, whose
    methods numba implements bit for bit as numpy does): a kind declares the numbers it
    reads from the scenario (:attr:`params`, packed by :meth:`pack`) and those it draws
    (:attr:`variates`, one row per episode), and its module holds the compiled draw,
    ``draw(rng, n, params, out)``, which the scenario's sampler calls in the declared order.
    """

    name: str
    settings: dict[str, Setting] = field(default_factory=dict)
    """The scenario fields it reads, in the order ``Scenario`` lists them."""
    params: Layout | None = None
    """What its compiled draw reads of the scenario (:meth:`pack` fills it)."""
    variates: Layout | None = None
    """What its compiled draw writes, per episode."""
    draw: Any = None
    """Its compiled draw ``draw(rng, n, params, out)``: ``n`` episodes' variates into ``out
    (n, variates.size)``, from ``rng`` (None: it draws nothing)."""

    def active(self, scenario) -> bool:
        """Whether the family draws this kind at all (else it draws nothing, not even zeros)."""
        return True

    def off(self) -> dict[str, Any]:
        """Its settings at their defaults: ``dataclasses.replace(s, **kind.off())`` lacks it."""
        return {name: s.default for name, s in self.settings.items()}

    def check(self, scenario) -> None:
        """Raise a one-line ValueError for a value of its fields that the domains let pass."""

    def random(self, scenario) -> bool:
        """Whether its draws differ between seeds: by default, a range of its with low < high."""
        ranges = (getattr(scenario, name) for name, s in self.settings.items()
                  if s.annotation in RANGES)
        return any(r is not None and r[0] != r[1] for r in ranges)

    def pack(self, scenario) -> np.ndarray:
        """:attr:`params` of ``scenario``."""
        return np.zeros(0)

    def apply(self, scenario, v: np.ndarray, spec, start: np.ndarray) -> None:
        """Write draws ``v (n, variates.size)`` into the episodes ``spec`` (vectorised).

        ``start`` is each episode's reference at t = 0 ``(n, 3, 4)``.
        """

    def authority(self, spec, balance: Balance) -> None:
        """Add this kind's demand on the rotors to ``balance``."""


@inline
def uniform_or_never_into(rng, lo: float, hi: float, n: int, out: np.ndarray) -> None:
    """``n`` draws uniform in [lo, hi) into ``out``; (inf, inf) is never, yet draws as many.

    The draw count never depends on the values, so a family's later draws keep their place.
    """
    if math.isinf(lo) and lo == hi:
        rng.uniform(size=n)
        for i in range(n):
            out[i] = lo
    else:
        u = rng.uniform(lo, hi, size=n)
        for i in range(n):
            out[i] = u[i]
