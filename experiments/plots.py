"""Figures: the paper's Figs 6–11, bar charts with intervals, robustness maps, learning curves.

Every figure is written atomically as PNG (matplotlib's Agg backend, no display needed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from agents.io import atomic_path  # noqa: E402

COLOURS = {"zero": "C0", "fuzzy": "C1", "ppo": "C2", "fuzzy-tuned": "C4", "dob": "C3",
           "dob-tuned": "C5"}
LABELS = {"zero": "IBS", "fuzzy": "FIBS (fuzzy)", "ppo": "IBS + PPO residual",
          "fuzzy-tuned": "FIBS, tuned gains", "dob": "IBS + DOB", "dob-tuned": "IBS + DOB, tuned"}

# (figure number, axis index, what): the paper's Figs 6–11.
PAPER_FIGURES = (
    (6, 0, "position"),
    (7, 1, "position"),
    (8, 0, "error"),
    (9, 1, "error"),
    (10, 2, "position"),
    (11, 2, "error"),
)
AXIS_NAMES = ("x", "y", "z")


def save(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _colour(name: str, i: int) -> str:
    # Other contenders take the colours no named one uses, in order.
    spare = [f"C{k}" for k in range(10) if f"C{k}" not in COLOURS.values()]
    return COLOURS.get(name, spare[i % len(spare)])


def paper_figures(rollouts: Mapping[str, object], out: Path, scenario: str) -> list[Path]:
    """Figs 6–11 for one scenario from recorded rollouts (one episode each), by compensator."""
    paths = []
    any_roll = next(iter(rollouts.values()))
    t = any_roll.time
    for number, axis, what in PAPER_FIGURES:
        fig, ax = plt.subplots(figsize=(7, 3.2))
        if what == "position":
            valid = any_roll.valid[0]
            ax.plot(t[valid], any_roll.reference[0, valid, axis], "k--", lw=1.2, label="desired")
        for i, (name, roll) in enumerate(rollouts.items()):
            valid = roll.valid[0]
            y = roll.position[0, :, axis] if what == "position" else roll.errors[0, :, axis]
            ax.plot(t[valid], y[valid], color=_colour(name, i), lw=1.1, label=_label(name))
        name = AXIS_NAMES[axis]
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]" if what == "position" else f"e_{name} = {name} − {name}_d [m]")
        kind = "displacement" if what == "position" else "error"
        ax.set_title(f"Fig. {number}: {name} {kind} — {scenario}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        paths.append(save(fig, out / f"fig{number:02d}_{name}_{what}.png"))
    return paths


def bar_chart(summary: Sequence[dict], out: Path) -> Path:
    """Mean failure-aware 3-D RMSE with 95 % bootstrap intervals, grouped by scenario.

    The statistic of the tables beside it (``score_3d_mean``); bars on fewer than 10 episodes
    are hatched; beyond-authority families get their own panel (their scale is another).
    """
    from quad_env.scenarios import BEYOND_SCENARIOS

    scenarios = list(dict.fromkeys(r["scenario"] for r in summary))
    groups = [g for g in ([s for s in scenarios if s not in BEYOND_SCENARIOS],
                          [s for s in scenarios if s in BEYOND_SCENARIOS]) if g]
    comps = list(dict.fromkeys(r["compensator"] for r in summary))
    width = 0.8 / max(len(comps), 1)
    fig, axes = plt.subplots(1, len(groups), squeeze=False,
                             figsize=(max(7, 1.3 * len(scenarios) + 1), 4.0),
                             gridspec_kw={"width_ratios": [len(g) for g in groups]})
    for ax, group in zip(axes[0], groups, strict=True):
        for j, comp in enumerate(comps):
            for i, scen in enumerate(group):
                rec = next((r for r in summary
                            if r["scenario"] == scen and r["compensator"] == comp), None)
                if rec is None:
                    continue
                x = i + (j - (len(comps) - 1) / 2) * width
                y = rec["score_3d_mean"]
                lo, hi = rec["score_3d_mean_ci95"]
                err = None if lo is None or not np.isfinite(lo) else [[y - lo], [hi - y]]
                ax.bar(x, y, width, yerr=err, capsize=3, color=_colour(comp, j),
                       hatch="//" if rec["unreliable"] else None, edgecolor="white",
                       label=_label(comp) if i == 0 else None)
        ax.set_xticks(range(len(group)), group, rotation=20, ha="right")
        ax.grid(alpha=0.3, axis="y")
        if group[0] in BEYOND_SCENARIOS:
            ax.set_title("beyond authority\n(reported apart)", fontsize=9)
    axes[0, 0].set_ylabel("failure-aware 3-D RMSE,\nmean over all episodes [m]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Tracking score by scenario (lower is better; 95 % bootstrap CI; "
                 "hatched: n < 10)", fontsize=10)
    fig.tight_layout()
    return save(fig, out / "bars_score_3d.png")


def performance_profiles(rolls: Mapping[tuple[str, str], object], out: Path,
                         t_skip: float = 2.0) -> Path:
    """P(success and 3-D RMSE ≤ τ) against τ per randomised scenario, Wilson bands."""
    from experiments.stats import performance_profile, wilson_interval

    scenarios = [s for s in dict.fromkeys(s for s, _ in rolls)
                 if rolls[next(k for k in rolls if k[0] == s)].seeds.size > 1]
    cols = min(3, max(len(scenarios), 1))
    rows = -(-len(scenarios) // cols) if scenarios else 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.3 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.flat[len(scenarios):]:
        ax.set_visible(False)
    for ax, scen in zip(axes.flat, scenarios, strict=False):
        group = {c: r for (s, c), r in rolls.items() if s == scen}
        # Up to the worst completed episode: failures never reach any τ anyway.
        done = [r.score(t_skip)[r.completed] for r in group.values() if r.completed.any()]
        top = 1.1 * max((float(d.max()) for d in done), default=1.0)
        taus = np.linspace(0.0, top, 200)
        for j, (name, roll) in enumerate(group.items()):
            n = roll.seeds.size
            prof = performance_profile(roll.score(t_skip), roll.completed, taus)
            band = np.array([wilson_interval(round(p * n), n) for p in prof])
            ax.plot(taus, prof, color=_colour(name, j), lw=1.4, label=_label(name))
            ax.fill_between(taus, band[:, 0], band[:, 1], color=_colour(name, j), alpha=0.15)
        ax.set_title(f"{scen} (n = {next(iter(group.values())).seeds.size})", fontsize=9)
        ax.set_xlabel("τ: 3-D RMSE threshold [m]")
        ax.set_ylabel("P(success and RMSE ≤ τ)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return save(fig, out / "performance_profiles.png")


def robustness_map(winds: np.ndarray, masses: np.ndarray, score: Mapping[str, np.ndarray],
                   success: Mapping[str, np.ndarray], out: Path) -> Path:
    """Heat maps of the mean failure-aware score [m] over wind × payload, success rate in text."""
    names = list(score)
    cols = min(len(names), 3)
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.0 * rows), squeeze=False,
                             gridspec_kw={"wspace": 0.35, "hspace": 0.4})
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    vmax = max(float(np.nanmax(v)) for v in score.values())
    vmin = max(min(float(np.nanmin(v)) for v in score.values()), 1e-3)
    norm = matplotlib.colors.LogNorm(vmin=vmin, vmax=vmax)
    cmap = plt.get_cmap("viridis")
    dm = (masses[-1] - masses[0]) / max(len(masses) - 1, 1)
    dw = (winds[-1] - winds[0]) / max(len(winds) - 1, 1)
    for ax, name in zip(axes.flat, names, strict=False):
        im = ax.imshow(score[name], origin="lower", aspect="auto", norm=norm, cmap=cmap,
                       extent=(masses[0] - dm / 2, masses[-1] + dm / 2,
                               winds[0] - dw / 2, winds[-1] + dw / 2))
        ax.set_xticks(masses)
        ax.set_yticks(winds)
        ax.set_title(_label(name))
        ax.set_xlabel("mass scale after the payload [-]")
        ax.set_ylabel("wind force magnitude [N]")
        for i, w in enumerate(winds):
            for j, m in enumerate(masses):
                r, g, b, _ = cmap(norm(score[name][i, j]))
                ink = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"
                ax.text(m, w, f"{score[name][i, j]:.2f} m\n{100 * success[name][i, j]:.0f} %",
                        ha="center", va="center", fontsize=7, color=ink)
    fig.colorbar(im, ax=axes.ravel().tolist(), label="failure-aware 3-D RMSE, mean [m]")
    return save(fig, out / "robustness_map.png")


def learning_curve(scores: Mapping[str, np.ndarray], success: Mapping[str, np.ndarray],
                   steps: np.ndarray, references: Mapping[str, tuple[float, float]], out: Path,
                   episodes: int, scenario: str, name: str = "learning_curve.png") -> Path:
    """Mean score and success rate against training steps: one line per run, zero/fuzzy lines."""
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(6.5, 5.4), sharex=True,
                                  gridspec_kw={"height_ratios": [2, 1]})
    for k, (label, curve) in enumerate(scores.items()):
        ax.plot(steps, curve, marker="o", ms=3, color=f"C{2 + k}", lw=1.2, label=f"PPO {label}")
        ax2.plot(steps, 100 * success[label], marker="o", ms=3, color=f"C{2 + k}", lw=1.2)
    for comp, (value, rate) in references.items():
        ax.axhline(value, color=_colour(comp, 0), ls="--", lw=1.2, label=_label(comp))
        ax2.axhline(100 * rate, color=_colour(comp, 0), ls="--", lw=1.2)
    ax.set_ylabel("failure-aware 3-D RMSE,\nmean [m]")
    ax.set_title(f"{scenario}, {episodes} test episodes per checkpoint", fontsize=10)
    ax2.set_ylabel("success [%]")
    ax2.set_xlabel("training steps")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save(fig, out / name)


def sweep_curves(curves: Mapping[str, Sequence[Mapping[int, float]]], out: Path) -> Path:
    """Validation score against steps per variant: median over seeds, min–max band."""
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    for k, (variant, runs) in enumerate(curves.items()):
        steps = sorted(set.intersection(*(set(r) for r in runs)))
        values = np.array([[r[s] for s in steps] for r in runs])
        colour = f"C{2 + k}"
        ax.plot(steps, np.median(values, axis=0), color=colour, marker="o", ms=3,
                label=f"PPO {variant} (median of {len(runs)} seeds)")
        ax.fill_between(steps, values.min(axis=0), values.max(axis=0), color=colour, alpha=0.2)
    ax.set_xlabel("training steps")
    ax.set_ylabel("validation failure-aware\n3-D RMSE, mean [m]")
    ax.set_title("learning curves across seeds (band: min–max)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, out / "learning_curves.png")


def gust_response(time: np.ndarray, air: np.ndarray, rollouts: Mapping[str, object],
                  episode: int, out: Path, scenario: str) -> Path:
    """One episode's Dryden gust record and each compensator's position error under it.

    ``air`` is the air velocity ``(T, 3)`` [m/s, world frame] the episode's vehicle meets;
    ``rollouts`` maps compensator names to rollouts of the same episodes.
    """
    fig, axes = plt.subplots(4, 1, figsize=(8.5, 8.5), sharex=True,
                             gridspec_kw={"height_ratios": [1.3, 1, 1, 1]})
    for a, name in enumerate(("x (east)", "y (north)", "z (up)")):
        axes[0].plot(time, air[:, a], lw=0.9, label=name)
    axes[0].set_ylabel("air velocity [m/s]")
    axes[0].legend(loc="upper right", ncol=3, fontsize=8)
    axes[0].set_title(f"{scenario}, episode {episode}: the gust record and the responses")
    for i, (name, roll) in enumerate(rollouts.items()):
        valid = roll.valid[episode]
        for a in range(3):
            e = np.where(valid, roll.errors[episode, :, a], np.nan)
            axes[1 + a].plot(roll.time, e, lw=1.0, color=_colour(name, i), label=_label(name))
        if not valid.all():
            t_end = roll.time[valid].max(initial=0.0)
            for ax in axes[1:]:
                ax.axvline(t_end, color=_colour(name, i), ls=":", lw=1.0)
            axes[1].text(0.01, 0.92 - 0.12 * i, f"{_label(name)}: {roll.reasons[episode]} "
                         f"at {t_end:.1f} s", transform=axes[1].transAxes, fontsize=8,
                         va="top", color=_colour(name, i))
    for a, ax in enumerate(axes[1:]):
        ax.set_ylabel(f"e_{AXIS_NAMES[a]} [m]")
        ax.axhline(0.0, color="0.7", lw=0.6)
    axes[1].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    return save(fig, Path(out) / f"gust_response_{scenario}.png")
