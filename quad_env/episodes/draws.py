"""The compiled draws of an episode: every call to its generator, in the declared order.

An episode's generator is a ``np.random.Generator`` (the env's ``np_random``, one per sub-env,
or ``seeding.np_random(seed)`` in the evaluator). numba draws from it exactly as numpy does
(``uniform``, ``normal``, ``integers``: the same algorithms, the same state, tested), so the
draws run compiled, for every row of a batch in one call, and give the episodes the Python
draws gave. What a scenario's draws read is packed once per scenario (each kind's
``pack``); what they draw is one row of variates per episode and draw, which the draws'
``apply`` turn into the episode (vectorised numpy, :mod:`quad_env.episodes.scenarios`).

The order is the scenario's draws, :data:`quad_env.episodes.scenarios.DRAWS` (the
trajectory, the coefficient errors, the force wind, the gusts, the payload, the start offset,
the moving air and the sensing, the last two only in families that have them, then any kind a
derived ``Scenario`` adds). :func:`draw_all` runs each kind's compiled draw in that order, one
kernel call per kind (:func:`run_draw`, which numba compiles once per kind and process: it
takes the draw as an argument, and numba's on-disk cache of such a function breaks across
processes — the kinds' draws themselves are cached). Kind after kind over the rows is the
per-generator order of row after row, since each row draws from a generator of its own.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env.control.references import REF_SIZE, smooth_random_into
from quad_env.jit import inline
from quad_env.layout import Field, Layout

TRAJECTORIES = ("paper", "paper-steps", "hover", "circle", "helix", "figure8", "random")
"""Trajectory families a scenario can draw from, in code order (``TRAJECTORY_CODE``)."""
TRAJECTORY_CODE = {name: i for i, name in enumerate(TRAJECTORIES)}
STEP_TIMES = (5.0, 22.0)
"""Range of the ``paper-steps`` step times [s]."""
MAX_STEP_HEIGHT = 10.0
"""Largest reference altitude step of any trajectory family (the paper's 10 m) [m]."""

TRAJECTORY_PARAMS = Layout("TP", (
    Field("yaw", "rad", "yaw_offset range", 2),
    Field("two", "-", "the exponent 2.0, read at run time (see draw_trajectory)"),
    Field("count", "-", "how many families Scenario.trajectories lists"),
))
"""What the trajectory draw reads; the listed families' codes follow (:data:`TP_CODES`)."""
TP = TRAJECTORY_PARAMS.index
TP_CODES = TRAJECTORY_PARAMS.size
"""Where the codes (``TRAJECTORY_CODE``) of ``Scenario.trajectories`` start in its params."""
TRAJECTORY_VARIATES = Layout("TV", (
    Field("family", "-", "index into Scenario.trajectories"),
    Field("yaw", "rad", "yaw offset"),
    Field("params", "-", "the family's parameters (see Trajectory.apply)", 6),
    Field("random", "-", "a random curve's coefficients (family random)", 4 * REF_SIZE),
))
TV = TRAJECTORY_VARIATES.index
START_PARAMS = Layout("SP", (Field("offset", "m", "start_offset"),))
SP = START_PARAMS.index
START_VARIATES = Layout("SV", (Field("offset", "m", "start offset per axis", 3),))
SV = START_VARIATES.index

_PAPER_STEPS, _HOVER, _CIRCLE, _HELIX, _FIGURE8, _RANDOM = (
    TRAJECTORY_CODE[k] for k in ("paper-steps", "hover", "circle", "helix", "figure8", "random"))


@inline
def draw_trajectory(rng, n, p, v):
    """Each episode's family, yaw offset, then row by row its family's parameters."""
    family = rng.integers(0, int(p[TP.COUNT]), size=n)
    yaw = rng.uniform(p[TP.YAW], p[TP.YAW + 1], size=n)
    for i in range(n):
        v[i, TV.FAMILY] = float(family[i])
        v[i, TV.YAW] = yaw[i]
        for j in range(6):
            v[i, TV.PARAMS + j] = 0.0
    for i in range(n):
        code = int(p[TP_CODES + family[i]])
        q = TV.PARAMS
        if code == _PAPER_STEPS:
            v[i, q] = rng.uniform(0.0, 2 * math.pi)
            v[i, q + 1] = rng.uniform(STEP_TIMES[0], STEP_TIMES[1])
            v[i, q + 2] = rng.uniform(3.0, MAX_STEP_HEIGHT)
        elif code == _HOVER:
            v[i, q] = rng.uniform(-1.0, 1.0)
            v[i, q + 1] = rng.uniform(-1.0, 1.0)
            v[i, q + 2] = rng.uniform(2.0, 8.0)
        elif code == _CIRCLE or code == _HELIX:
            omega = rng.uniform(0.3, 0.8)
            # Python's float ** (the C library's pow), as the draw was first written: with a
            # literal 2 LLVM would square instead, which differs in 0.1 % of draws.
            v[i, q + 1] = min(rng.uniform(0.5, 2.0), 1.5 / omega ** p[TP.TWO])
            v[i, q] = omega
            v[i, q + 2] = rng.uniform(3.0, 8.0)
            v[i, q + 3] = rng.uniform(0.0, 2 * math.pi)
            v[i, q + 4] = rng.uniform(0.0, 0.5)
            v[i, q + 5] = rng.uniform(-0.15, 0.3) if code == _HELIX else 0.0
        elif code == _FIGURE8:
            v[i, q] = rng.uniform(0.8, 2.0)
            v[i, q + 1] = rng.uniform(0.3, 0.6)
            v[i, q + 2] = rng.uniform(3.0, 8.0)
            v[i, q + 3] = rng.uniform(0.0, 2 * math.pi)
        elif code == _RANDOM:
            height = rng.uniform(3.0, 8.0)
            curve = np.empty((1, 4, REF_SIZE))
            smooth_random_into(rng, 1, 1.0, 0.6, height, 0.3, curve)
            for a in range(4):
                for j in range(REF_SIZE):
                    v[i, TV.RANDOM + a * REF_SIZE + j] = curve[0, a, j]
        if code != _RANDOM:
            for j in range(4 * REF_SIZE):
                v[i, TV.RANDOM + j] = 0.0


@inline
def draw_start(rng, n, p, v):
    """Each episode's start offset from the reference's initial point, per axis."""
    u = rng.uniform(-p[SP.OFFSET], p[SP.OFFSET], size=(n, 3))
    for i in range(n):
        for a in range(3):
            v[i, SV.OFFSET + a] = u[i, a]


@nb.njit(error_model="numpy")
def run_draw(draw, gens, rows, m, p, v):
    """``draw(rng, m, p, out)`` for each generator ``gens[rows[k]]``, out ``v[k m:(k + 1) m]``.

    ``gens`` a numba typed list of ``np.random.Generator``; ``rows (R,)`` int64; ``p`` what the
    kind packed of the scenario; ``v (R m, variates)``.
    """
    for k in range(rows.shape[0]):
        draw(gens[rows[k]], m, p, v[k * m:(k + 1) * m])


_PACKED: dict = {}
"""What each scenario's draws read, packed once (scenarios are frozen: it never goes stale)."""


def draw_all(scenario, gens, rows: np.ndarray, m: int) -> list[np.ndarray]:
    """Each of ``scenario.DRAWS``' variates ``(rows.size m, kind.variates.size)``, in order.

    ``m`` episodes from each of the generators ``gens[rows]`` (a numba typed list), which must
    be distinct: kind after kind over the rows is then each generator's own order. A kind the
    scenario does not have (``active``) draws nothing and leaves zeros.
    """
    if scenario not in _PACKED:
        if len(_PACKED) > 64:
            _PACKED.clear()
        _PACKED[scenario] = tuple((bool(k.active(scenario)) and k.draw is not None,
                                   np.ascontiguousarray(k.pack(scenario), dtype=np.float64))
                                  for k in scenario.DRAWS)
    out = []
    for kind, (on, p) in zip(scenario.DRAWS, _PACKED[scenario], strict=True):
        v = np.zeros((rows.size * m, kind.variates.size))
        if on:
            run_draw(kind.draw, gens, rows, m, p, v)
        out.append(v)
    return out
