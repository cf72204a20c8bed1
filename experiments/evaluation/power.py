"""Power of the two-part verdict per family, from a compare run's ``episodes.csv``.

``python -m experiments.evaluation.power [RESULTS ...] [--out FILE.md]`` reads each folder's
per-episode file and prints, per family, the smallest tracking and success differences the
verdict could detect at the episodes run, for the README's learned pairs
(:data:`experiments.evaluation.claims.LEARNED_PAIRS`), and the episodes each family would
need for :data:`TRACKING_TARGET` and :data:`SUCCESS_TARGET`.

The smallest detectable difference is the usual one, at 80 % power and two-sided α = 0.05:
(z_{1−α/2} + z_{0.8}) · se, with se the standard error of the pair's difference:

* tracking: sd(d) / √n_both, d the per-episode RMSE differences over the pairs both completed;
* success: √(q / n), q the share of discordant pairs (the variance of the McNemar difference
  under no difference); a family where no pair disagrees has no success difference to detect.

Each row takes the worst (largest) of the learned pairs. The column at the Holm bound uses
α / m instead, m the claims family's size: the strictest step of Holm's procedure, which a
comparison meets only where it is the family's smallest p. Episodes scale as 1 / n.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from statistics import NormalDist
from typing import Any

import numpy as np

from quad_env.io import atomic_write_text

ALPHA = 0.05
POWER = 0.8
TRACKING_TARGET = 0.005
"""The smallest tracking difference [m] the full protocol must detect on every family."""
SUCCESS_TARGET = 0.03
"""The smallest success difference (3 points) the full protocol must detect where the claims'
pairs disagree on success."""
_Z = NormalDist().inv_cdf


def _factor(alpha: float = ALPHA, power: float = POWER) -> float:
    return _Z(1 - alpha / 2) + _Z(power)


def detectable(se: float, alpha: float = ALPHA, power: float = POWER) -> float:
    """The smallest true difference detected with ``power`` at two-sided ``alpha``."""
    return _factor(alpha, power) * se


def _read(folder: Path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    path = Path(folder) / "episodes.csv"
    if not path.exists():
        raise ValueError(f"{path} not found: give a `quadfibs compare` result folder")
    rows: dict[tuple[str, str], dict[str, list]] = defaultdict(lambda: defaultdict(list))
    with path.open() as f:
        for r in csv.DictReader(f):
            cell = rows[(r["scenario"], r["compensator"])]
            cell["seed"].append(int(r["seed"]))
            cell["rmse"].append(float(r["rmse_3d"]))
            cell["ok"].append(r["success"] == "1")
    return {k: {"seed": np.array(v["seed"]), "rmse": np.array(v["rmse"]),
                "ok": np.array(v["ok"], dtype=bool)} for k, v in rows.items()}


def power_table(folder: Path, pairs: Sequence[tuple[str, str]], families: Sequence[str],
                holm_m: int) -> list[dict[str, Any]]:
    """Per family: the worst pair's detectable differences and the episodes needed."""
    data = _read(folder)
    out = []
    for fam in families:
        worst = {"tracking_sd": 0.0, "discordant": 0.0}
        n = None
        for a, b in pairs:
            if (fam, a) not in data or (fam, b) not in data:
                continue
            da, db = data[(fam, a)], data[(fam, b)]
            if not np.array_equal(da["seed"], db["seed"]):
                raise ValueError(f"{folder}: {a} and {b} did not fly the same {fam} episodes")
            n = da["seed"].size
            both = da["ok"] & db["ok"]
            if both.sum() > 1:
                d = (da["rmse"] - db["rmse"])[both]
                worst["tracking_sd"] = max(worst["tracking_sd"], float(d.std(ddof=1)))
            worst["discordant"] = max(worst["discordant"], float((da["ok"] != db["ok"]).mean()))
        if n is None:
            continue
        sd, q = worst["tracking_sd"], worst["discordant"]
        z = _factor()
        out.append({
            "family": fam, "episodes": n, "tracking_sd": sd, "discordant": q,
            "tracking_detectable": detectable(sd / math.sqrt(n)),
            "tracking_detectable_holm": detectable(sd / math.sqrt(n), ALPHA / holm_m),
            "success_detectable": detectable(math.sqrt(q / n)) if q > 0 else None,
            "success_detectable_holm": (detectable(math.sqrt(q / n), ALPHA / holm_m)
                                        if q > 0 else None),
            "episodes_for_tracking": math.ceil((z * sd / TRACKING_TARGET) ** 2),
            "episodes_for_success": (math.ceil(z * z * q / SUCCESS_TARGET**2)
                                     if q > 0 else None)})
    return out


def markdown(rows: Sequence[dict[str, Any]], folder: Path) -> str:
    lines = [f"Power of the two-part verdict on `{folder}` (worst of the README's learned "
             "pairs per family; 80 % power, two-sided α = 0.05, and at the Holm bound "
             "α / m):", "",
             "| family | episodes | sd of Δ RMSE [mm] | discordant | tracking [mm] | at Holm "
             "bound | success [pp] | at Holm bound | episodes for 5 mm | for 3 pp |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def pp(x):
        return "–" if x is None else f"{100 * x:.1f}"

    for r in rows:
        lines.append(
            f"| `{r['family']}` | {r['episodes']} | {1000 * r['tracking_sd']:.1f} | "
            f"{100 * r['discordant']:.1f} % | {1000 * r['tracking_detectable']:.1f} | "
            f"{1000 * r['tracking_detectable_holm']:.1f} | {pp(r['success_detectable'])} | "
            f"{pp(r['success_detectable_holm'])} | {r['episodes_for_tracking']:,} | "
            + ("–" if r["episodes_for_success"] is None else f"{r['episodes_for_success']:,}")
            + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from experiments.compensators import DEFAULT_CONTENDERS, is_learned
    from experiments.evaluation.claims import FAMILIES, LEARNED_PAIRS

    p = argparse.ArgumentParser(prog="python -m experiments.evaluation.power",
                                description=__doc__.splitlines()[0])
    p.add_argument("results", type=Path, nargs="*", default=[Path("results/compare")])
    p.add_argument("--out", type=Path, default=None, help="also write the tables here")
    args = p.parse_args(argv)
    learned = [c for c in DEFAULT_CONTENDERS if is_learned(c)]
    holm_m = len(learned) * (len(DEFAULT_CONTENDERS) - len(learned)) * len(FAMILIES)
    try:
        text = "\n".join(markdown(power_table(f, LEARNED_PAIRS, FAMILIES, holm_m), f)
                         for f in args.results)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(text, end="")
    if args.out is not None:
        atomic_write_text(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
