"""The history student (issue 34): distil one per privileged teacher, choose, ship, report.

``python -m experiments.study.student results/sweep-teacher-imu/runs/air-teacher-imu --out
results/student-imu --ship`` takes each teacher run's selected checkpoint
(``seed-N/selected_policy.pt``, a residual on an observer — ``dob`` or ``dob-imu``, the
student flies on the same — that reads the privileged observation, trained by
``experiments/configs/sweep-teacher.toml``), distils a GRU student from it with
:func:`agents.student.distil` (DAgger on training-stream episodes of ``train-air``), and flies
teachers and students on 256 validation episodes beside bare IBS and both observers. It measures
how closely each student reproduces its teacher on the teacher's own episodes (the action RMSE
against the teacher's action RMS), picks a student by the one selection rule
(:func:`agents.selection.select`), ships it to ``agents/shipped/student/student.json`` and writes
``study.json``/``study.md`` with the crossed-bootstrap interval of the students against
each observer.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.policy import PPOCompensator
from agents.selection import RULE
from agents.student import SHIPPED, distil, fly_round
from experiments.arguments import positive_int
from experiments.compensators import make_compensator
from experiments.evaluation.stats import run_level_iqm_difference
from experiments.study.tune import guarded_best, settings_table
from quad_env.episodes.seeds import VALIDATION_SEED
from quad_env.io import atomic_write_json, atomic_write_text
from quad_env.runs.metrics import PAPER_T_SKIP
from quad_env.runs.rollout import rollout_many

OBSERVERS = ("dob", "dob-imu")
"""The hand-designed references the students and teachers are paired with."""


def reproduction(teacher, student, seeds) -> dict[str, float]:
    """The student's action error on episodes its teacher flies (RMSE and the teacher's RMS)."""
    data, _ = fly_round(teacher, None, "train-air", seeds, teacher_flies=True)
    student.reset()
    pred = np.stack([student(data.obs[:, k]) for k in range(data.obs.shape[1])], axis=1)
    v = data.valid
    return {"action_rmse": float(np.sqrt(((pred - data.actions) ** 2)[v].mean())),
            "teacher_action_rms": float(np.sqrt((data.actions ** 2)[v].mean()))}


def run(teachers: Path, out: Path, seeds=range(5), rounds: int = 4, episodes: int = 128,
        epochs: int = 3, validation: int = 256, ship: bool = False,
        log=print) -> dict[str, Any]:
    """Distil, fly, choose; write ``study.json`` and ``study.md`` under ``out``."""
    t0 = time.perf_counter()
    comps: dict[str, Any] = {name: make_compensator(name) for name in ("zero", *OBSERVERS)}
    students, fits = {}, []
    held = range(VALIDATION_SEED + 600_000, VALIDATION_SEED + 600_032)
    for seed in seeds:
        teacher = PPOCompensator.load(Path(teachers) / f"seed-{seed}" / "selected_policy.pt")
        student = distil(teacher, seed=seed, rounds=rounds, episodes=episodes, epochs=epochs,
                         log=log)
        student.name = f"student-{seed}"
        students[seed] = student
        fits.append({"seed": seed, **reproduction(teacher, student, held),
                     "history": student.meta["history"], "wall_s": student.meta["wall_s"]})
        log(f"seed {seed}: action RMSE {fits[-1]['action_rmse']:.4f} against the teacher's "
            f"RMS {fits[-1]['teacher_action_rms']:.4f}, {student.meta['wall_s']:.0f} s")
        comps[f"teacher-{seed}"] = teacher
        comps[f"student-{seed}"] = student
    val = range(VALIDATION_SEED, VALIDATION_SEED + validation)
    rolls = rollout_many(comps, "train-air", val)
    rows = {k: {"setting": k, "score_3d": v.mean_score(PAPER_T_SKIP),
                "success_rate": v.success_rate,
                "scores": v.score(PAPER_T_SKIP).tolist()} for k, v in rolls.items()}
    for k, r in rows.items():
        log(f"{k}: {r['score_3d']:.4f} m, success {100 * r['success_rate']:.1f} %")
    chosen = guarded_best([rows[f"student-{s}"] for s in seeds], rows["zero"]["success_rate"],
                          score="score_3d")
    seed = int(chosen["setting"].split("-")[1])

    def vs(prefix, other):
        return run_level_iqm_difference(np.array([rows[f"{prefix}-{s}"]["scores"]
                                                  for s in seeds]),
                                        np.array([rows[other]["scores"]]))

    result = {"scenario": "train-air", "validation_seeds": [val[0], val[-1]],
              "budget": {"rounds": rounds, "episodes_per_round": episodes, "epochs": epochs,
                         "seeds": list(seeds), "wall_s": [f["wall_s"] for f in fits]},
              "fits": fits,
              "rows": [{k: v for k, v in r.items() if k != "scores"} for r in rows.values()],
              "chosen": {"setting": chosen["setting"], "seed": seed},
              "base": _one_base(students.values()),
              **{f"{who}s_minus_{name}": vs(who, name) for name in OBSERVERS
                 for who in ("student", "teacher")},
              "rule": RULE,
              "wall_s": time.perf_counter() - t0}
    out = Path(out)
    atomic_write_json(out / "study.json", result)
    atomic_write_text(out / "study.md", markdown(result))
    if ship:
        student = students[seed]
        student.meta = {**student.meta, "chosen_by": "experiments.study.student",
                        "teacher": str(Path(teachers) / f"seed-{seed}" / "selected_policy.pt"),
                        "study": str(out / "study.json")}
        student.save(SHIPPED)
    return result


def _one_base(students) -> str:
    bases = {s.base for s in students}
    if len(bases) != 1:
        raise ValueError(f"the teachers are residuals on different bases {sorted(bases)}; "
                         "valid: one base per study")
    return bases.pop()


def markdown(result: dict[str, Any]) -> str:
    b = result["budget"]
    against = []
    for name in OBSERVERS:  # a study of before dob-imu was a reference holds dob's only
        if f"students_minus_{name}" in result:
            s, t = result[f"students_minus_{name}"], result[f"teachers_minus_{name}"]
            against += [f"Students minus `{name}` (IQM over seeds, crossed bootstrap): "
                        f"{s['estimate']:+.4f} m [{s['ci95'][0]:+.4f}, {s['ci95'][1]:+.4f}]; "
                        f"their teachers minus `{name}`: {t['estimate']:+.4f} m "
                        f"[{t['ci95'][0]:+.4f}, {t['ci95'][1]:+.4f}].", ""]
    base = f" Teachers and students are residuals on `{result['base']}`." \
        if "base" in result else ""
    lines = ["# History students of privileged teachers (`train-air` validation)", "",
             f"Seeds {result['validation_seeds'][0]}–{result['validation_seeds'][1]}; rule: "
             f"{result['rule']}. Distillation per seed: {b['rounds']} DAgger rounds of "
             f"{b['episodes_per_round']} training episodes, {b['epochs']} epochs per round "
             f"({min(b['wall_s']):.0f}–{max(b['wall_s']):.0f} s). Chosen: "
             f"**{result['chosen']['setting']}**.{base}", "",
             *against,
             "Reproduction on 32 held-out episodes each teacher flies (student action RMSE / "
             "the teacher's action RMS): "
             + ", ".join(f"seed {f['seed']} {f['action_rmse']:.4f} / "
                         f"{f['teacher_action_rms']:.4f}" for f in result["fits"]) + ".", "",
             *settings_table(result["rows"], result["chosen"]["setting"])]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.study.student",
                                description=__doc__.splitlines()[0])
    p.add_argument("teachers", type=Path, help="folder of seed-N teacher runs")
    p.add_argument("--out", type=Path, default=Path("results/student-imu"))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--rounds", type=positive_int, default=4)
    p.add_argument("--episodes", type=positive_int, default=128)
    p.add_argument("--epochs", type=positive_int, default=3)
    p.add_argument("--ship", action="store_true")
    args = p.parse_args(argv)
    missing = [s for s in args.seeds
               if not (args.teachers / f"seed-{s}" / "selected_policy.pt").exists()]
    if missing:
        p.error(f"no selected_policy.pt for seed(s) {missing} under {args.teachers}")
    run(args.teachers, args.out, args.seeds, args.rounds, args.episodes, args.epochs,
        ship=args.ship, log=lambda s: print(s, file=sys.stderr, flush=True))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
