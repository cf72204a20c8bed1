"""Reference outputs of the model, stored as arrays: what a change of the code must not move.

Each case is a function returning named arrays; ``tests/quad_env/pins/<case>.npz`` holds what
it returned when the references were last written. :func:`difference` compares a case field
by field and names the first field, row and size of a difference, so a failing test says what
moved, not only that something did.

Cases: the plant's derivative and RK4 step on 256 hand-made states (full and design models,
idle rotors, τ = 0 motors, no ground effect, floor contact and crashes, force and airspeed
wind, at batch sizes 1, 5 and 256); closed-loop runs of sampled episodes on the serial and
parallel kernels (force wind, payload changes, turbulence); the episodes themselves — every
named scenario's draw for eight seeds, as ``env.reset(seed=…)`` draws them, with their Dryden
filters and the authority model's trim table — and 400 steps of the fuzzy compensator with the
airspeed wind off.

Regenerate on purpose, after a change meant to move them, and say why in the commit::

    python -m tests.quad_env.pins --write            # every case
    python -m tests.quad_env.pins --write rk4-5      # some
    python -m tests.quad_env.pins --check            # compare, print the differences
    python -m tests.quad_env.pins --check --exact    # bit for bit whatever the platform

Bit for bit on Linux x86-64, whatever the CPU: the path from a seed to an episode uses no
CPU-dispatched numpy function (quad_env.physics.portable), the kernels do not fuse or reorder
floating-point operations, and no transcendental function of the C library is left on it
(quad_env.physics.ieee, quad_env.physics.trig), so glibc's per-CPU builds of exp, log, atan2 …
change nothing (the regression tier checks it with glibc's FMA builds masked, and with numpy
and numba held to baseline x86-64 code). Elsewhere (macOS, Windows, ARM) it is not verified:
there the comparison uses :data:`PORTABLE_RTOL`.
"""

from __future__ import annotations

import argparse
import platform
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent / "pins"
SEEDS = tuple(range(1_000_000, 1_000_008))
"""Episodes pinned per scenario: the first eight test seeds (the README's episodes)."""
PORTABLE_RTOL = 1e-6
"""Relative tolerance where the C library differs from the one the references were made with
(a closed loop amplifies last-bit differences of sin/cos/exp; a crash or a redrawn episode
would still show)."""


GLIBC_FMA_MASKED = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX2_Usable,-FMA_Usable"
"""``GLIBC_TUNABLES`` masking glibc's FMA builds of its transcendental functions, as on a CPU
without FMA (both spellings: glibc >= 2.33 and older)."""


def exact_platform() -> bool:
    """True where the references reproduce bit for bit, as verified: Linux on x86-64."""
    return sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")


def plant_cases(n=256, seed=2026):
    from quad_env.physics.params import DEFAULT_PARAMS, DESIGN_PARAMS, P, pack_plant

    rng = np.random.default_rng(seed)
    full, design = pack_plant(DEFAULT_PARAMS), pack_plant(DESIGN_PARAMS)
    x = np.zeros((n, 20))
    x[:, 0:6] = rng.normal(0.0, 0.5, (n, 6))
    x[:, 6] = rng.uniform(0.0, 3.0, n)
    x[:, 7:12] = rng.normal(0.0, 3.0, (n, 5))
    x[:, 12:16] = rng.uniform(120.0, 320.0, (n, 4))
    x[::9, 13] = 0.5                      # idle rotors
    x[:, 16:20] = rng.uniform(0.0, 6.0, (n, 4))
    x[::13, 6] = 0.001                     # near the floor
    x[::13, 7] = -4.0                      # falling: ground contact, some crash
    plant = np.tile(full, (n, 1))
    plant[::5] = design
    plant[::7, P.TAU + 1] = 0.0
    plant[::11, P.GROUND] = 0.0
    cmd = rng.uniform(0.0, 420.0, (n, 4))
    force = rng.normal(0.0, 1.0, (n, 3))
    air = rng.normal(0.0, 4.0, (n, 3))
    return x, cmd, plant, force, air


def _derivative() -> dict[str, np.ndarray]:
    from quad_env.physics import dynamics

    x, cmd, plant, force, air = plant_cases()
    return {"derivative": dynamics.derivative(x, cmd, plant, force, air)}


def _rk4(n: int) -> Callable[[], dict[str, np.ndarray]]:
    def case():
        from quad_env.physics import dynamics

        x, cmd, plant, force, air = plant_cases()
        s, crashed = dynamics.rk4(x[:n], cmd[:n], plant[:n], 0.002, 7, force[:n], air[:n])
        return {"state": s, "crashed": crashed}
    return case


def _closed_loop(scenario: str, n: int, periods: int, seed: int = 5):
    def case():
        from quad_env.control.simulator import ClosedLoop
        from quad_env.episodes.scenarios import get_scenario

        spec = get_scenario(scenario).sample(np.random.default_rng(seed), n)
        spec.state0[n // 2, 6] = 0.05
        spec.state0[n // 2, 7] = -5.0               # crashes in its first period
        comp = np.random.default_rng(seed + 1).uniform(-2.0, 2.0, (n, 4)) * [1, 1, 1, 0.01]
        loop = ClosedLoop(n, sensing=True)
        loop.reset(spec)
        for _ in range(periods):
            loop.advance(comp)
        return {"state": loop.state, "integ": loop.integ, "step_count": loop.step_count,
                "status": loop.status, "u_applied": loop.u_applied,
                "saturation": loop.saturation, "turb": loop.turb, "meas": loop.meas}
    return case


def _episodes() -> dict[str, np.ndarray]:
    """Every named scenario's episodes for :data:`SEEDS`, drawn as ``env.reset`` draws them."""
    from gymnasium.utils import seeding

    from quad_env.control.simulator import Rates
    from quad_env.episodes.authority import trim_table
    from quad_env.episodes.scenarios import SCENARIOS
    from quad_env.physics.disturbance import turbulence_coef

    out = {}
    dt = Rates().control_dt
    for name, scen in SCENARIOS.items():
        specs = [scen.sample(seeding.np_random(s)[0]) for s in SEEDS]
        for field in ("ref", "plant", "dist", "state0", "sense"):
            out[f"{name}/{field}"] = np.concatenate([getattr(s, field) for s in specs])
        out[f"{name}/turbulence"] = turbulence_coef(out[f"{name}/dist"], dt)
    speeds, tilts = trim_table()
    out["trim/speeds"], out["trim/tilts"] = speeds, tilts
    return out


def _airspeed_off() -> dict[str, np.ndarray]:
    """400 control steps (8 s) of the fuzzy compensator, airspeed wind off, force wind on.

    At fixed gains (the paper run's, the default until the training-family defaults): the pin
    is of the loop, not of a default.
    """
    from gymnasium.utils import seeding

    from baselines import PAPER_RUN_FUZZY_GAINS, FuzzyCompensator
    from quad_env.envs.task import TrackingTask

    out = {}
    for scenario, seed in (("paper-wind", 0), ("train", 1_000_003), ("eval-storm", 1_000_007)):
        task = TrackingTask(1, scenario)
        task.reset_rows(np.arange(1), [task.sample(seeding.np_random(seed)[0])])
        fuzzy = FuzzyCompensator(action_scale=task.action_scale, gains=PAPER_RUN_FUZZY_GAINS)
        for _ in range(400):
            task.step(fuzzy(task.obs.astype(np.float32)))
        out[f"{scenario}/state"] = task.loop.state.copy()
        out[f"{scenario}/obs"] = task.obs.copy()
    return out


CASES: dict[str, Callable[[], dict[str, np.ndarray]]] = {
    "derivative": _derivative,
    "rk4-1": _rk4(1),
    "rk4-5": _rk4(5),
    "rk4-256": _rk4(256),
    "closed-loop-eval-heavy": _closed_loop("eval-heavy", 40, 300),
    "closed-loop-air-turbulent": _closed_loop("air-turbulent", 19, 60),
    "closed-loop-paper-mass": _closed_loop("paper-mass", 3, 1100),
    "episodes": _episodes,
    "airspeed-off": _airspeed_off,
}


def path(case: str) -> Path:
    return HERE / f"{case}.npz"


def load(case: str) -> dict[str, np.ndarray]:
    with np.load(path(case)) as f:
        return {k: f[k] for k in f.files}


def write(case: str) -> Path:
    """Compute ``case`` and store it (atomically) as its reference."""
    HERE.mkdir(exist_ok=True)
    arrays = CASES[case]()
    tmp = path(case).with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path(case))
    return path(case)


def _first(mask: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def difference(expected: dict[str, np.ndarray], got: dict[str, np.ndarray],
               rtol: float = 0.0) -> str | None:
    """None if ``got`` equals ``expected`` (bit for bit if ``rtol`` is 0), else what differs.

    The message names the first field that differs, its first differing index (row first),
    both values, the largest difference and how many entries differ.
    """
    if set(expected) != set(got):
        return (f"fields differ: missing {sorted(set(expected) - set(got))}, "
                f"new {sorted(set(got) - set(expected))}")
    for name, want in expected.items():
        have = np.asarray(got[name])
        if have.shape != want.shape or have.dtype != want.dtype:
            return (f"{name}: shape/dtype {have.shape} {have.dtype}, "
                    f"expected {want.shape} {want.dtype}")
        if want.dtype.kind == "f":
            same_nan = np.isnan(want) & np.isnan(have)
            if rtol == 0.0:
                bad = ~same_nan & (want.view(np.uint8).reshape(want.shape + (-1,))
                                   != have.view(np.uint8).reshape(have.shape + (-1,))).any(-1)
            else:
                with np.errstate(invalid="ignore"):
                    close = np.isclose(have, want, rtol=rtol, atol=rtol * 1e-3)
                bad = ~(same_nan | close)
        else:
            bad = want != have
        if bad.any():
            idx = _first(bad)
            delta = ""
            if want.dtype.kind == "f":
                with np.errstate(invalid="ignore"):
                    d = np.abs(np.where(bad, have - want, 0.0))
                delta = f", largest |Δ| {np.nanmax(d):.3g}"
            return (f"{name}{list(idx)}: {have[idx]!r}, expected {want[idx]!r} "
                    f"({int(bad.sum())} of {bad.size} entries differ{delta}; "
                    f"first row {idx[0]} of {want.shape[0]})")
    return None


def check(case: str, exact: bool | None = None) -> str | None:
    """:func:`difference` of ``case`` against its reference, at this platform's tolerance
    (``exact``: bit for bit, or at :data:`PORTABLE_RTOL`, whatever the platform)."""
    exact = exact_platform() if exact is None else exact
    return difference(load(case), CASES[case](), 0.0 if exact else PORTABLE_RTOL)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true", help="(re)write the references")
    mode.add_argument("--check", action="store_true", help="compare against the references")
    parser.add_argument("--exact", action="store_true",
                        help="with --check: bit for bit, even where this platform is compared "
                        "at PORTABLE_RTOL (to see how far another platform lands)")
    parser.add_argument("cases", nargs="*", help=f"default: every case ({', '.join(CASES)})")
    args = parser.parse_args(argv)
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        parser.error(f"unknown case(s) {unknown}; valid: {', '.join(CASES)}")
    failed = 0
    for case in args.cases or list(CASES):
        if args.write:
            print(f"wrote {write(case)}")
            continue
        diff = check(case, exact=True if args.exact else None)
        failed += diff is not None
        print(f"{case}: {'same' if diff is None else diff}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
