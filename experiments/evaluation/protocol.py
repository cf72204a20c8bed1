"""The head-to-head's protocols: how many episodes each family flies, and where they go.

``full`` (the published one) flies more episodes where the power of the two-part verdict asks
for them (``python -m experiments.evaluation.power``, docs/evaluation.md): at 256 episodes
tracking's smallest detectable difference is at most 3.0 mm on every family, but success's is
5.4–5.9 points on ``air-turbulent``, where the learned pairs disagree on 9–11 % of the
episodes (818–988 episodes for 3 points), and 2.7–3.3 points on ``air-breeze`` (205–307
episodes). ``flat`` flies the same count on every family. ``quick``, ``quadfibs compare``'s
default, flies 64 episodes a family and no robustness map, into ``results/compare-quick``: the
same files in about two minutes, with intervals about twice as wide — a look, not the
published numbers, which ``quadfibs compare --protocol full`` makes (``results/compare``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType


@dataclass(frozen=True)
class Protocol:
    """One head-to-head protocol: its episodes, where they go, and what else it runs."""

    episodes: int
    """``--episodes``'s default: the episodes of every randomised family."""
    out: str
    """``--out``'s default."""
    robustness_map: bool
    """Whether the wind × mass robustness map runs."""
    multiples: Mapping[str, int] = field(default_factory=lambda: MappingProxyType({}))
    """The families that fly a multiple of ``--episodes`` (the rest fly it once)."""


PROTOCOLS: Mapping[str, Protocol] = MappingProxyType({
    "full": Protocol(256, "results/compare", True,
                     MappingProxyType({"air-breeze": 2, "air-turbulent": 4})),
    "flat": Protocol(256, "results/compare", True),
    "quick": Protocol(64, "results/compare-quick", False),
})
"""The protocols by name, each declared once."""
DEFAULT_PROTOCOL = "full"
"""The Python API's default (``CompareConfig``): the published protocol."""
CLI_PROTOCOL = "quick"
"""``quadfibs compare``'s default: the quick look."""


def check_protocol(name: str) -> str:
    if name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; valid: {', '.join(PROTOCOLS)}")
    return name


def episodes_for(protocol: str, scenario: str, episodes: int) -> int:
    """Episodes ``scenario`` flies under ``protocol`` with ``episodes`` as the base count."""
    return episodes * PROTOCOLS[check_protocol(protocol)].multiples.get(scenario, 1)
