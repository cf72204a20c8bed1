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
from types import MappingProxyType

PROTOCOLS: Mapping[str, Mapping[str, int]] = MappingProxyType({
    "full": MappingProxyType({"air-breeze": 2, "air-turbulent": 4}),
    "flat": MappingProxyType({}),
    "quick": MappingProxyType({}),
})
"""Per protocol, the families that fly a multiple of ``--episodes`` (the rest fly it once)."""
EPISODES: Mapping[str, int] = MappingProxyType({"full": 256, "flat": 256, "quick": 64})
"""Per protocol, ``--episodes``'s default."""
OUT: Mapping[str, str] = MappingProxyType({"full": "results/compare", "flat": "results/compare",
                                          "quick": "results/compare-quick"})
"""Per protocol, ``--out``'s default."""
MAP: Mapping[str, bool] = MappingProxyType({"full": True, "flat": True, "quick": False})
"""Per protocol, whether the wind × mass robustness map runs."""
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
    return episodes * PROTOCOLS[check_protocol(protocol)].get(scenario, 1)
