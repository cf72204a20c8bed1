"""Side by side: QuadFIBS's vector env against crazyflow's, at 1024 envs and a 50 Hz step.

crazyflow (JAX) needs its own virtual environment::

    python3 -m venv /tmp/cfvenv && /tmp/cfvenv/bin/pip install crazyflow
    python -m experiments.bench.crazyflow --crazyflow-python /tmp/cfvenv/bin/python

Both run at zero action, timed the same way (``--repeats`` alternating runs of each, every run
one timing of ``--steps`` vector steps after a warm-up), so that host noise hits both. By
default the timing starts right after a reset and holds no episode end. ``--steady`` is the
state a training loop lives in: each run lasts longer than one full episode (1600 steps; the
default scenario, ``train``, lasts 30 s = 1500 steps), so every env's autoreset happens inside
the timing, and each run reports how many episodes ended in it. The figure is simulated
seconds per wall second (num_envs × steps × 0.02 s / wall time). On a noisy host the ratio of
each alternating pair says more than any single figure: the median of the pairs and best
against best are printed. ``--scenario`` picks the QuadFIBS family (default ``train``, which
senses: noise, bias and latency on every measured entry); ``--unsensed`` flies it with its
sensing ranges zeroed (the true state measured exactly, as crazyflow's env does).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

N_ENVS = 1024
CONTROL_DT = 0.02
STEADY_STEPS = 1600  # one 30 s `train` episode at 50 Hz (1500 steps) and a margin

_CRAZYFLOW = """
import json, sys, time, warnings
import numpy as np, gymnasium
import crazyflow  # noqa: F401  (registers the envs)
warnings.simplefilter("ignore")
n, steps = int(sys.argv[1]), int(sys.argv[2])
env = gymnasium.make_vec("DroneReachPos-v0", num_envs=n, freq=50, device="cpu")
env.reset(seed=0)
a = np.zeros(env.action_space.shape, dtype=np.float32)
for _ in range(5):
    env.step(a)
ends = 0
t0 = time.perf_counter()
for _ in range(steps):
    _, _, term, trunc, _ = env.step(a)
    ends += int(np.sum(np.asarray(term) | np.asarray(trunc)))
print(json.dumps({"seconds": time.perf_counter() - t0, "episodes": ends}))
"""


def bench_scenario(name: str, unsensed: bool):
    """The family ``name``, with its sensing ranges zeroed if ``unsensed``."""
    import dataclasses

    from quad_env.episodes.scenarios import get_scenario
    from quad_env.physics.sensing import SENSING

    scenario = get_scenario(name)
    if unsensed:
        scenario = dataclasses.replace(scenario, name=f"{name}-unsensed", **SENSING.off())
    return scenario


def quadfibs_seconds(n: int, steps: int, scenario="train") -> tuple[float, int]:
    """Wall time [s] of ``steps`` zero-action steps of ``gym.make_vec("QuadFIBS-v0", n)``.

    Also returns the number of episodes that ended (and were reset) inside the timing.
    """
    import gymnasium as gym
    import numpy as np

    import quad_env  # noqa: F401  (registers QuadFIBS-v0)

    venv = gym.make_vec("QuadFIBS-v0", num_envs=n, scenario=scenario)
    venv.reset(seed=0)
    a = np.zeros((n, 4), dtype=np.float32)
    for _ in range(5):
        venv.step(a)
    ends = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = venv.step(a)
        ends += int(np.sum(term | trunc))
    return time.perf_counter() - t0, ends


def crazyflow_seconds(python: str, n: int, steps: int) -> tuple[float, int]:
    """The same timing of crazyflow's ``DroneReachPos-v0`` in the interpreter ``python``."""
    out = subprocess.run([python, "-c", _CRAZYFLOW, str(n), str(steps)], capture_output=True,
                         text=True, check=False, timeout=900)
    if out.returncode != 0:
        raise RuntimeError(f"crazyflow run failed: {out.stderr.strip().splitlines()[-1:]}")
    run = json.loads(out.stdout.strip().splitlines()[-1])
    return run["seconds"], run["episodes"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--crazyflow-python", required=True, help="python of a venv with crazyflow")
    p.add_argument("--steps", type=int, default=30, help="timed vector steps per run")
    p.add_argument("--repeats", type=int, default=3, help="alternating runs of each")
    p.add_argument("--steady", action="store_true",
                   help=f"steady state: at least {STEADY_STEPS} steps (one 30 s episode) per "
                   "run, autoresets inside the timing")
    p.add_argument("--scenario", default="train", help="the QuadFIBS family (default train)")
    p.add_argument("--unsensed", action="store_true",
                   help="the family with its sensing ranges zeroed (true state measured)")
    args = p.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        p.error(f"--steps {args.steps} / --repeats {args.repeats}: valid: integers >= 1")
    steps = max(args.steps, STEADY_STEPS) if args.steady else args.steps
    try:
        scenario = bench_scenario(args.scenario, args.unsensed)
    except ValueError as exc:
        p.error(str(exc))
    ours, theirs = [], []
    ends_ours, ends_theirs = [], []
    for _ in range(args.repeats):
        seconds, ends = quadfibs_seconds(N_ENVS, steps, scenario)
        ours.append(N_ENVS * steps * CONTROL_DT / seconds)
        ends_ours.append(ends)
        seconds, ends = crazyflow_seconds(args.crazyflow_python, N_ENVS, steps)
        theirs.append(N_ENVS * steps * CONTROL_DT / seconds)
        ends_theirs.append(ends)
    print(f"{steps} vector steps per run; episodes ended inside the timing: QuadFIBS "
          f"{ends_ours}, crazyflow {ends_theirs}")
    pairs = [a / b for a, b in zip(ours, theirs, strict=True)]
    print(f"QuadFIBS-v0      n={N_ENVS}: " + ", ".join(f"{v:,.0f}" for v in ours) + " sim-s/s")
    print(f"DroneReachPos-v0 n={N_ENVS}: " + ", ".join(f"{v:,.0f}" for v in theirs) + " sim-s/s")
    print("ratio per alternating pair: " + ", ".join(f"{r:.2f}" for r in pairs))
    print(f"ratio, median of pairs: {statistics.median(pairs):.2f}; "
          f"best / best: {max(ours) / max(theirs):.2f}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
