"""Where a physics step goes: the closed-loop kernel's parts timed alone.

``python -m experiments.bench.profile_kernel`` — 1024 ``train`` vehicles a few control steps in;
the reference and the IBS each evaluated block by block (LANES vehicles) on one thread, the
plant's RK4 step through its block kernel on one thread, then the whole kernel on one thread
and on all, without sensing and with the family's (noise, bias, latency: what the IBS flies
on in every sensed family).
Figures in docs/benchmarks.md ("Where the time goes"); as with ``quadfibs bench``, compare
ratios within one run.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from experiments.bench.throughput import best_of
from quad_env.control.ibs import W_SIZE, ibs_block
from quad_env.control.references import reference_block
from quad_env.jit import kernel as compiled
from quad_env.physics.dynamics import LANES, OMEGA, _rk4_batch_serial

N = 1024
REPS = 50
DT = 0.002


@compiled  # the kernels' flags: with numba's default error model the IBS would not vectorise
def _blocks(state, ref, integ, order):
    """The batch in structure-of-arrays blocks of LANES, rows in the kernel's ``order``."""
    nb_ = state.shape[0] // LANES
    s = np.empty((nb_, state.shape[1], LANES))
    r = np.empty((nb_, 4, ref.shape[2], LANES))
    ig = np.empty((nb_, integ.shape[1], LANES))
    for b in range(nb_):
        for v in range(LANES):
            row = order[b * LANES + v]
            s[b, :, v] = state[row]
            ig[b, :, v] = integ[row]
            for a in range(4):
                r[b, a, :, v] = ref[row, a]
    return s, r, ig


@compiled
def _references(r, reps):
    t = np.empty(LANES)
    out = np.empty((3, 4, LANES))
    total = 0.0
    for k in range(reps):
        t[:] = k * DT
        for b in range(r.shape[0]):
            reference_block(r[b], t, out, LANES)
            total += out[0, 0, 0]
    return total


@compiled
def _ibs(s, r, nominal, gains, ig, reps):
    t = np.empty(LANES)
    active = np.ones(LANES, dtype=np.bool_)
    comp = np.zeros((4, LANES))
    rb, w = np.empty((3, 4, LANES)), np.empty((W_SIZE, LANES))
    u_cmd, omega, u_app = np.empty((4, LANES)), np.empty((4, LANES)), np.empty((4, LANES))
    clipped = np.empty(LANES, dtype=np.bool_)
    total = 0.0
    for k in range(reps):
        t[:] = k * DT
        for b in range(s.shape[0]):
            ibs_block(s[b], t, r[b], (nominal, gains), ig[b], comp, DT, active,
                      (rb, w, u_cmd, omega, u_app, clipped), LANES)
            total += omega[0, 0]
    return total


def _best(fn: Callable[[], object], repeats: int = 3) -> float:
    """:func:`experiments.bench.throughput.best_of` after one untimed call (compilation, caches)."""
    fn()
    return best_of(fn, repeats)


def profile() -> dict[str, float]:
    """Nanoseconds per vehicle: per call of each part, and per physics step of the kernel."""
    from gymnasium.utils import seeding

    from quad_env.control.simulator import (
        ClosedLoop,
        EpisodeSpec,
        advance_parallel,
        advance_serial,
    )
    from quad_env.envs.task import TrackingTask

    task = TrackingTask(N, "train")
    task.reset_rows(np.arange(N), [task.sample(seeding.np_random(i)[0]) for i in range(N)])
    loop = task.loop
    for _ in range(5):
        loop.advance(np.zeros((N, 4)))
    order = loop.order  # the rows as the kernel groups them into blocks
    s, r, ig = _blocks(loop.state, loop.ref, loop.integ.copy(), order)
    out = {
        "reference (reference_block)": _best(lambda: _references(r, REPS)),
        "IBS (ibs_block, with its reference)": _best(lambda: _ibs(
            s, r, loop.nominal, loop._gains, ig, REPS)),
    }
    out = {k: v / (REPS * N) * 1e9 for k, v in out.items()}
    # The plant alone: RK4 steps (four derivative stages each) through the block kernel.
    state, cmd = loop.state.copy(), np.ascontiguousarray(loop.state[:, OMEGA])
    zeros, crashed = np.zeros((N, 3)), np.zeros(N, dtype=np.bool_)
    out["plant RK4 step (4 derivatives), one thread"] = _best(lambda: _rk4_batch_serial(
        state, cmd, loop.plant, zeros, zeros, DT, REPS, crashed)) / (REPS * N) * 1e9
    substeps = loop.rates.substeps
    # The same episodes without sensing (the true state measured), then as the family draws
    # them (the task's own loop: noise, bias, latency; `train` has sensing on every row).
    unsensed = ClosedLoop(N, loop.params, loop.gains, loop.rates)
    unsensed.reset(EpisodeSpec(loop.ref.copy(), loop.plant.copy(), loop.dist.copy(),
                               loop.state.copy()))
    for label, lp in (("", unsensed), (", with the family's sensing", loop)):
        for name, kernel in (("kernel, one thread", advance_serial),
                             ("kernel, all threads", advance_parallel)):
            def run(kernel=kernel, record=lp.record):
                kernel(record)

            out[f"{name}{label} (per physics step)"] = _best(run, 5) / (substeps * N) * 1e9
    return out


if __name__ == "__main__":  # pragma: no cover
    for what, ns in profile().items():
        print(f"{what:72s} {ns:8.1f} ns per vehicle")
