"""Where a physics step goes: the closed-loop kernel's parts timed alone.

``python -m experiments.profile_kernel`` — 1024 ``train`` vehicles a few control steps in;
the reference and the IBS each called for every vehicle on one thread, the plant's RK4 step
through its block kernel on one thread, then the whole kernel on one thread and on all.
Figures in docs/benchmarks.md ("Where the time goes"); as with ``quadfibs bench``, compare
ratios within one run.
"""

from __future__ import annotations

from collections.abc import Callable

import numba as nb
import numpy as np

from experiments.bench import best_of
from quad_env.dynamics import _rk4_batch_serial
from quad_env.ibs import ibs_row
from quad_env.references import reference_row

N = 1024
REPS = 50
DT = 0.002


@nb.njit
def _references(ref, reps):
    buf = np.empty((3, 4))
    total = 0.0
    for k in range(reps):
        for r in range(ref.shape[0]):
            reference_row(ref[r], k * DT, buf)
            total += buf[0, 0]
    return total


@nb.njit
def _ibs(state, ref, nominal, gains, integ, comp, reps):
    buf = np.empty((3, 4))
    u_cmd, omega, u_app = np.empty(4), np.empty(4), np.empty(4)
    total = 0.0
    for k in range(reps):
        for r in range(state.shape[0]):
            ibs_row(state[r], k * DT, ref[r], nominal, gains, integ[r], comp[r], DT, buf,
                    u_cmd, omega, u_app)
            total += omega[0]
    return total


def _best(fn: Callable[[], object], repeats: int = 3) -> float:
    """:func:`experiments.bench.best_of` after one untimed call (compilation, caches)."""
    fn()
    return best_of(fn, repeats)


def profile() -> dict[str, float]:
    """Nanoseconds per vehicle: per call of each part, and per physics step of the kernel."""
    from gymnasium.utils import seeding

    from quad_env.simulator import advance_parallel, advance_serial
    from quad_env.task import TrackingTask

    task = TrackingTask(N, "train")
    task.reset_rows(np.arange(N), [task.sample(seeding.np_random(i)[0]) for i in range(N)])
    loop = task.loop
    for _ in range(5):
        loop.advance(np.zeros((N, 4)))
    comp = np.zeros((N, 4))
    integ = loop.integ.copy()
    out = {
        "reference_row": _best(lambda: _references(loop.ref, REPS)),
        "ibs_row (with its reference)": _best(lambda: _ibs(
            loop.state, loop.ref, loop.nominal, loop._gains, integ, comp, REPS)),
    }
    out = {k: v / (REPS * N) * 1e9 for k, v in out.items()}
    # The plant alone: RK4 steps (four derivative_block calls each) through the block kernel.
    state, cmd = loop.state.copy(), np.ascontiguousarray(loop.state[:, 12:16])
    zeros, crashed = np.zeros((N, 3)), np.zeros(N, dtype=np.bool_)
    out["plant RK4 step (4 derivatives), one thread"] = _best(lambda: _rk4_batch_serial(
        state, cmd, loop.plant, zeros, zeros, DT, REPS, crashed)) / (REPS * N) * 1e9
    substeps = loop.rates.substeps
    for name, kernel in (("kernel, one thread", advance_serial),
                         ("kernel, all threads", advance_parallel)):
        state, ig, steps = loop.state.copy(), loop.integ.copy(), loop.step_count.copy()
        status, u, sat = loop.status.copy(), np.zeros((N, 4)), np.zeros(N)
        coef, turb = loop.turb_coef.copy(), loop.turb.copy()

        def run(kernel=kernel, state=state, ig=ig, steps=steps, status=status, u=u, sat=sat,
                coef=coef, turb=turb):
            kernel(state, ig, steps, status, comp, loop.plant, loop.dist, loop.ref,
                   loop.nominal, loop._gains, loop.rates.physics_dt, substeps,
                   loop.rates.rk4_substeps, u, sat, coef, turb)

        out[f"{name} (per physics step)"] = _best(run, 5) / (substeps * N) * 1e9
    return out


if __name__ == "__main__":  # pragma: no cover
    for what, ns in profile().items():
        print(f"{what:48s} {ns:8.1f} ns per vehicle")
