"""Coverage of the verdict's intervals on synthetic paired sets (docs/evaluation.md's table).

``python -m experiments.evaluation.coverage [--reps N] [--n-boot B]`` draws synthetic sets of
256 paired episodes at several failure rates and prints, per rate, how often each interval
holds its true value at a nominal 95 %: safety (Newcombe, the success difference), tracking
(bootstrap, the RMSE difference over the episodes both completed), both at once (the joint
verdict's), and the failure-aware mean difference (the summary, phantom only where the pair
shows a failure). ``tests/experiments/evaluation/test_coverage.py`` runs fewer sets and
asserts the bounds.

The sets: B's completed scores lognormal with median 0.45 m, A's the same episodes' times
exp(0.02 + 0.04 z) (A about 2 % worse, sd of the differences about 0.02 m); each contender
fails with its own rate, independently of the other and of the episode; a failure scores
3 m of a 5 m limit. The truths follow in closed form.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from experiments.evaluation import stats

N = 256
LIMIT = 5.0
COST = 3.0
_MU, _SIGMA = math.log(0.45), 0.4
_SHIFT, _NOISE = 0.02, 0.04
RATES = ((0.0, 0.0), (0.002, 0.0), (0.005, 0.0), (0.02, 0.0), (0.10, 0.0), (0.10, 0.05))
"""(A's, B's) failure rates of the table's rows."""


@dataclass(frozen=True)
class Sets:
    """``reps`` synthetic paired sets of ``n`` episodes, shaped ``(reps, n)``, and the truths."""

    a: np.ndarray
    b: np.ndarray
    a_ok: np.ndarray
    b_ok: np.ndarray
    safety: float
    """True success difference A − B (a rate)."""
    tracking: float
    """True mean RMSE difference A − B [m] on episodes both complete."""
    summary: float
    """True mean failure-aware score difference A − B [m]."""


def synthetic_sets(rng: np.random.Generator, reps: int, p_a: float, p_b: float,
                   n: int = N, cost: float = COST) -> Sets:
    b_done = rng.lognormal(_MU, _SIGMA, (reps, n))
    a_done = b_done * np.exp(_SHIFT + _NOISE * rng.standard_normal((reps, n)))
    a_ok = rng.random((reps, n)) >= p_a
    b_ok = rng.random((reps, n)) >= p_b
    mean_b = math.exp(_MU + _SIGMA**2 / 2)
    mean_a = mean_b * math.exp(_SHIFT + _NOISE**2 / 2)
    return Sets(np.where(a_ok, a_done, cost), np.where(b_ok, b_done, cost), a_ok, b_ok,
                safety=p_b - p_a, tracking=mean_a - mean_b,
                summary=(1 - p_a) * mean_a + p_a * cost - (1 - p_b) * mean_b - p_b * cost)


def coverage(p_a: float, p_b: float, reps: int, n_boot: int = 400, seed: int = 0,
             n: int = N) -> dict[str, float]:
    """Coverage (share of sets) and mean width of each interval at nominal 95 %."""
    sets = synthetic_sets(np.random.default_rng(seed), reps, p_a, p_b, n)
    ci = {k: np.empty((reps, 2)) for k in ("safety", "tracking", "summary")}
    for k in range(reps):
        a, b, a_ok, b_ok = sets.a[k], sets.b[k], sets.a_ok[k], sets.b_ok[k]
        ci["safety"][k] = stats.paired_success_difference(a_ok, b_ok)["ci95"]
        ci["tracking"][k] = stats.paired_tracking_difference(a, b, a_ok, b_ok, n_boot=n_boot,
                                                             seed=k)["ci95"]
        ci["summary"][k] = stats.paired_score_difference(a, b, a_ok, b_ok, LIMIT,
                                                         n_boot=n_boot, seed=k)["ci95"]
    held = {k: (v[:, 0] <= getattr(sets, k)) & (getattr(sets, k) <= v[:, 1])
            for k, v in ci.items()}
    out = {f"{k}": float(h.mean()) for k, h in held.items()}
    out["joint"] = float((held["safety"] & held["tracking"]).mean())
    out.update({f"{k}_width": float(np.mean(v[:, 1] - v[:, 0])) for k, v in ci.items()})
    return out


def table(reps: int, n_boot: int) -> str:
    lines = ["| A fails | B fails | sets | safety | tracking | joint | summary mean | "
             "safety width [pp] | tracking width [mm] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for i, (p_a, p_b) in enumerate(RATES):
        c = coverage(p_a, p_b, reps, n_boot, seed=40 + i)
        lines.append(f"| {100 * p_a:g} % | {100 * p_b:g} % | {reps:,} | "
                     f"{100 * c['safety']:.1f} % | {100 * c['tracking']:.1f} % | "
                     f"{100 * c['joint']:.1f} % | {100 * c['summary']:.1f} % | "
                     f"{100 * c['safety_width']:.2f} | {1000 * c['tracking_width']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.evaluation.coverage",
                                description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=2000, help="synthetic sets per row")
    p.add_argument("--n-boot", type=int, default=400, help="resamples per bootstrap interval")
    args = p.parse_args(argv)
    if args.reps < 1 or args.n_boot < 1:
        print("error: --reps and --n-boot must be positive integers", file=sys.stderr)
        return 2
    print(table(args.reps, args.n_boot), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
