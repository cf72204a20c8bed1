"""``quadfibs bench``: throughput of every layer, measured in one run (docs/benchmarks.md).

Ratios inside one run are what to compare on a noisy 2-core machine; each figure is the best
of ``repeats`` timings.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import numpy as np


def best_of(fn: Callable[[], object], repeats: int) -> float:
    """The shortest of ``repeats`` wall-clock timings of ``fn()`` [s]."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def machine() -> dict[str, str]:
    import numba

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": str(os.cpu_count()), "python": platform.python_version(),
            "numba_threads": str(numba.get_num_threads())}


def run_bench(quick: bool = False, repeats: int = 3) -> list[dict]:
    """All benchmark rows: ``{"what", "n", "value", "unit", "target"}``."""
    import gymnasium as gym

    import quad_env  # noqa: F401  (registers the env)
    from baselines import FuzzyCompensator
    from quad_env.control.simulator import ClosedLoop
    from quad_env.envs.task import TrackingTask
    from quad_env.physics import dynamics
    from quad_env.physics.params import pack_plant

    scale = 0.05 if quick else 1.0
    rows = []
    p = pack_plant()
    for n, steps, target in ((1, 200_000, 200_000), (1024, 2_000, 2_000_000)):
        steps = max(int(steps * scale), 10)
        x = dynamics.hover_state(n, p, z=5.0)
        x[:, dynamics.S.OMEGA] += 1.0
        cmd = x[:, dynamics.OMEGA].copy()
        dynamics.rk4(x, cmd, p, 0.002, 2)
        t = best_of(lambda x=x, cmd=cmd, steps=steps: dynamics.rk4(x, cmd, p, 0.002, steps),
                    repeats)
        rows.append({"what": "full plant + RK4", "n": n, "value": n * steps / t,
                     "unit": "physics steps/s", "target": target})
    for n, periods in ((1, 20_000), (1024, 20)):
        periods = max(int(periods * scale), 2)
        task = TrackingTask(n, "train")
        task.reset_rows(np.arange(n), [task.sample(np.random.default_rng(i)) for i in range(n)])
        loop: ClosedLoop = task.loop
        comp = np.zeros((n, 4))

        def advance(loop=loop, comp=comp, periods=periods):
            for _ in range(periods):
                loop.advance(comp)

        advance()
        t = best_of(advance, repeats)
        rows.append({"what": "closed loop (plant + IBS + RK4)", "n": n,
                     "value": n * periods * loop.rates.substeps / t,
                     "unit": "physics steps/s", "target": None})
    env = gym.make("QuadFIBS-v0")
    fuzzy = FuzzyCompensator(env)
    obs, _ = env.reset(seed=0)
    n_steps = max(int(5_000 * scale), 50)

    def single(env=env, n_steps=n_steps):
        o, _ = env.reset(seed=0)
        for _ in range(n_steps):
            o, _, term, trunc, _ = env.step(fuzzy(o))
            if term or trunc:
                o, _ = env.reset()

    single()
    t = best_of(single, repeats)
    rows.append({"what": "gym.make env + fuzzy", "n": 1, "value": n_steps / t,
                 "unit": "env steps/s", "target": 10_000})
    n_vec = 1024
    venv = gym.make_vec("QuadFIBS-v0", num_envs=n_vec)
    vec_steps = max(int(50 * scale), 3)

    state = {"obs": venv.reset(seed=0)[0]}

    def vector(venv=venv, vec_steps=vec_steps, state=state):
        # Steps only (autoresets included): resetting 1024 episodes at once is not stepping.
        o = state["obs"]
        for _ in range(vec_steps):
            o, *_ = venv.step(fuzzy(o))
        state["obs"] = o

    vector()
    t = best_of(vector, repeats)
    rows.append({"what": "vector env + fuzzy", "n": n_vec,
                 "value": n_vec * vec_steps * venv.unwrapped.dt / t,
                 "unit": "simulated s / wall s", "target": 1_000})
    rows += _bench_resets(n_vec, repeats)
    rows += _bench_turbulence(quick, repeats)
    rows.append(_bench_training(quick))
    return rows


RESET_TARGET_S = 0.15
"""Issue 35's target [s] for a reset of 1024 rows (every episode sampled anew); the bench's
reset rows hold both families to it, as episodes per second (1024 / 0.15 s)."""


def _bench_resets(n: int, repeats: int) -> list[dict]:
    """Episodes sampled and started per second by a reset of all ``n`` rows of the vector env.

    Each timing is one ``reset(seed=…)`` (a new seed each time: every episode drawn anew).
    """
    import gymnasium as gym

    rows = []
    for scenario in ("train", "train-air"):
        venv = gym.make_vec("QuadFIBS-v0", num_envs=n, scenario=scenario)
        seeds = iter(range(1, 1 + repeats))
        venv.reset(seed=0)
        t = best_of(lambda venv=venv, seeds=seeds: venv.reset(seed=next(seeds)), repeats)
        rows.append({"what": f"vector env reset, {scenario}", "n": n, "value": n / t,
                     "unit": "episodes/s", "target": round(n / RESET_TARGET_S)})
        venv.close()
    return rows


def _bench_turbulence(quick: bool, repeats: int) -> list[dict]:
    """The vector env in airspeed wind with and without its Dryden turbulence, and the ratio.

    Same mean wind, zero action, timed alternately so that both see the same machine.
    """
    import dataclasses

    import gymnasium as gym

    from quad_env.episodes.scenarios import get_scenario

    rough = get_scenario("air-turbulent")
    calm = dataclasses.replace(rough, name="air-turbulent-calm", turbulence_wind6=(0.0, 0.0))
    n_vec, vec_steps = 1024, max(int(50 * (0.05 if quick else 1.0)), 3)
    envs = {s.name: gym.make_vec("QuadFIBS-v0", num_envs=n_vec, scenario=s) for s in (calm, rough)}
    zero = np.zeros((n_vec, 4), dtype=np.float32)
    best = dict.fromkeys(envs, float("inf"))
    for venv in envs.values():
        venv.reset(seed=0)
        venv.step(zero)
    for _ in range(repeats):
        for name, venv in envs.items():
            t0 = time.perf_counter()
            for _ in range(vec_steps):
                venv.step(zero)
            best[name] = min(best[name], time.perf_counter() - t0)
    dt = envs[rough.name].unwrapped.dt
    rows = [{"what": f"vector env, zero action, {label}", "n": n_vec,
             "value": n_vec * vec_steps * dt / best[name], "unit": "simulated s / wall s",
             "target": None}
            for name, label in ((calm.name, "airspeed wind"),
                                (rough.name, "airspeed wind + Dryden turbulence"))]
    rows.append({"what": "throughput with turbulence / without", "n": n_vec,
                 "value": best[calm.name] / best[rough.name], "unit": "ratio", "target": 0.85})
    return rows


def _bench_training(quick: bool) -> dict:
    import torch

    from agents.train import TrainConfig, make_env, make_model

    cfg = TrainConfig()
    torch.set_num_threads(cfg.torch_threads)
    env = make_env(cfg)
    model = make_model(cfg, env, None)
    per_update = cfg.n_steps * cfg.n_envs
    model.learn(per_update)
    updates = 1 if quick else 4
    t0 = time.perf_counter()
    model.learn(updates * per_update, reset_num_timesteps=False)
    t = time.perf_counter() - t0
    env.close()
    return {"what": "SB3 PPO training (default config)", "n": cfg.n_envs,
            "value": updates * per_update / t, "unit": "env steps/s", "target": 3_000}
