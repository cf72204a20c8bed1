"""The oracle's headroom: how much of bare IBS's error compensation can remove, and who does.

``python -m experiments.study.headroom --out results/headroom`` flies bare IBS, the oracle
(privileged: the true disturbance cancelled within the slot's bounds, baselines.oracle) and the
hand-designed contenders on the first ``--episodes`` *validation* episodes of each family in
``--scenarios`` (default the two training families): as drawn, then with one disturbance kind
alone (every other kind at its defaults: the kinds are the scenario's own,
``Scenario.DRAWS``), with none (the references and the start alone), and one trajectory type
at a time. Per family and variant it reports each contender's mean failure-aware score [m],
its success, and its share of the ``zero`` → ``oracle`` gap closed,
(zero − contender) / (zero − oracle). What the oracle leaves is what no compensator in the
slot removes at the control rate. Writes ``headroom.json`` and ``headroom.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from experiments.arguments import positive_int
from experiments.compensators import make_compensator
from quad_env.episodes.scenarios import ScenarioBase, get_scenario
from quad_env.episodes.seeds import VALIDATION_SEED
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.runs.rollout import rollout_many

SCENARIOS = ("train", "train-air")
CONTENDERS = ("zero", "oracle", "fuzzy-tuned", "dob", "dob-tuned", "dob-imu", "l1")
"""Bare IBS, the bound, and the hand-designed side (the best of it is what a training family
must leave room above)."""
KEPT = ("trajectory", "start_offset")
"""Kinds every variant keeps as drawn (the task itself, not a disturbance)."""
WINDOW = ("wind_on", "wind_duration")
"""The force wind's window, which the gusts and the moving air share: kept as drawn, so that a
kind alone acts when it did in the family."""


def _off(kinds) -> dict[str, Any]:
    """``kinds`` switched off (:meth:`~quad_env.physics.disturbance.Kind.off`), the window kept."""
    return {name: v for k in kinds for name, v in k.off().items() if name not in WINDOW}


def variants(scenario: ScenarioBase) -> dict[str, ScenarioBase]:
    """The family as drawn, each disturbance kind it has alone, none, each trajectory alone."""
    out = {"as drawn": scenario}
    kinds = [k for k in scenario.DRAWS if k.name not in KEPT and k.active(scenario)]
    for k in kinds:
        out[f"{k.name} only"] = dataclasses.replace(
            scenario, **_off([o for o in kinds if o is not k]))
    out["no disturbance"] = dataclasses.replace(scenario, **_off(kinds))
    for kind in dict.fromkeys(scenario.trajectories):
        out[f"{kind} trajectories"] = dataclasses.replace(scenario, trajectories=(kind,))
    return out


def headroom(scenarios=SCENARIOS, contenders=CONTENDERS, episodes: int = 256,
             variant_episodes: int = 128, seed: int = VALIDATION_SEED) -> list[dict[str, Any]]:
    """One record per family × variant × contender, every contender on the same episodes."""
    if "zero" not in contenders or "oracle" not in contenders:
        raise ValueError(f"contenders {list(contenders)} must include zero and oracle (the "
                         "gap's ends)")
    records = []
    for fam in scenarios:
        for label, scen in variants(get_scenario(fam)).items():
            n = episodes if label == "as drawn" else variant_episodes
            seeds = list(range(seed, seed + n))
            rolls = rollout_many({c: make_compensator(c) for c in contenders}, scen, seeds)
            zero, oracle = rolls["zero"].mean_score(2.0), rolls["oracle"].mean_score(2.0)
            gap = zero - oracle
            for name, roll in rolls.items():
                score = roll.mean_score(2.0)
                records.append({"scenario": fam, "variant": label, "compensator": name,
                                "episodes": n, "score_3d_mean": score,
                                "success_rate": roll.success_rate,
                                "gap_closed": (zero - score) / gap if gap > 0 else None})
            print(f"{fam:10s} {label:28s} zero {zero:.3f} m, oracle {oracle:.3f} m", flush=True)
    return records


def markdown(records: list[dict[str, Any]]) -> str:
    """One table per family: variant × contender, score [m] and share of the gap closed."""
    names = list(dict.fromkeys(r["compensator"] for r in records))
    by = {(r["scenario"], r["variant"], r["compensator"]): r for r in records}
    out = []
    for fam in dict.fromkeys(r["scenario"] for r in records):
        out += [f"## `{fam}`", "",
                "| variant | " + " | ".join(f"`{n}`" for n in names) + " |",
                "|---|" + "---|" * len(names)]
        for label in dict.fromkeys(r["variant"] for r in records if r["scenario"] == fam):
            cells = []
            for n in names:
                r = by[fam, label, n]
                share = "" if r["gap_closed"] is None or n in ("zero", "oracle") else \
                    f", {100 * r['gap_closed']:.0f} %"
                cells.append(f"{r['score_3d_mean']:.3f}{share}")
            lines = f"| {label} ({by[fam, label, 'zero']['episodes']}) | " + " | ".join(cells)
            out.append(lines + " |")
        out.append("")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.study.headroom",
                                description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--compensators", nargs="+", default=list(CONTENDERS))
    p.add_argument("--episodes", type=positive_int, default=256,
                   help="validation episodes of each family as drawn")
    p.add_argument("--variant-episodes", type=positive_int, default=128,
                   help="validation episodes of each variant")
    p.add_argument("--out", type=Path, default=Path("results/headroom"))
    args = p.parse_args(argv)
    try:
        records = headroom(args.scenarios, args.compensators, args.episodes,
                           args.variant_episodes)
    except ValueError as exc:
        p.error(str(exc))
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out / "headroom.json", records)
    atomic_write_text(args.out / "headroom.md", "# The oracle's headroom\n\n"
                      f"`python -m experiments.study.headroom --out {args.out}`: the first "
                      f"{args.episodes} validation episodes of each family as drawn, "
                      f"{args.variant_episodes} of each variant. Each cell: mean failure-aware "
                      "score [m] (2 s skipped) and the share of the `zero` → `oracle` gap "
                      "closed. `oracle` is privileged (the true disturbance): a bound, not a "
                      "contender.\n\n" + markdown(records))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
