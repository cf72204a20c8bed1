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

from quad_env.io import atomic_path  # noqa: E402

COLOURS = {"zero": "C0", "fuzzy": "C1", "ppo": "C2"}
LABELS = {"zero": "IBS", "fuzzy": "FIBS (fuzzy)", "ppo": "IBS + PPO residual"}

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
    return COLOURS.get(name, f"C{i + 3}")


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


def bar_chart(summary: Sequence[dict], out: Path, metric: str = "rmse_3d") -> Path:
    """IQM of ``metric`` with 95% bootstrap intervals, compensators grouped by scenario."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in summary))
    comps = list(dict.fromkeys(r["compensator"] for r in summary))
    width = 0.8 / max(len(comps), 1)
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(scenarios)), 3.8))
    for j, comp in enumerate(comps):
        xs, ys, lo, hi = [], [], [], []
        for i, scen in enumerate(scenarios):
            rec = next((r for r in summary if r["scenario"] == scen and r["compensator"] == comp),
                       None)
            if rec is None:
                continue
            xs.append(i + (j - (len(comps) - 1) / 2) * width)
            ys.append(rec[f"{metric}_iqm"])
            lo.append(rec[f"{metric}_iqm"] - rec[f"{metric}_iqm_ci95"][0])
            hi.append(rec[f"{metric}_iqm_ci95"][1] - rec[f"{metric}_iqm"])
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, color=_colour(comp, j),
               label=_label(comp))
    ax.set_xticks(range(len(scenarios)), scenarios, rotation=20, ha="right")
    ax.set_ylabel(f"{metric} IQM [m] (95% bootstrap CI)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title("3-D position RMSE by scenario")
    return save(fig, out / f"bars_{metric}.png")


def robustness_map(winds: np.ndarray, masses: np.ndarray, values: Mapping[str, np.ndarray],
                   out: Path) -> Path:
    """Heat maps of mean RMSE [m] over wind magnitude × mass scale, one panel a compensator."""
    names = list(values)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False)
    vmax = max(float(np.nanmax(v)) for v in values.values())
    vmin = max(min(float(np.nanmin(v)) for v in values.values()), 1e-3)
    norm = matplotlib.colors.LogNorm(vmin=vmin, vmax=vmax)
    for ax, name in zip(axes[0], names, strict=True):
        dm = (masses[-1] - masses[0]) / max(len(masses) - 1, 1)
        dw = (winds[-1] - winds[0]) / max(len(winds) - 1, 1)
        # Cells centred on the grid values.
        im = ax.imshow(values[name], origin="lower", aspect="auto", norm=norm, cmap="viridis",
                       extent=(masses[0] - dm / 2, masses[-1] + dm / 2,
                               winds[0] - dw / 2, winds[-1] + dw / 2))
        ax.set_xticks(masses)
        ax.set_yticks(winds)
        ax.set_title(_label(name))
        ax.set_xlabel("mass scale after payload [-]")
        ax.set_ylabel("wind force magnitude [N]")
        for i, w in enumerate(winds):
            for j, m in enumerate(masses):
                ax.text(m, w, f"{values[name][i, j]:.2f}", ha="center", va="center", fontsize=6,
                        color="w")
    fig.colorbar(im, ax=axes[0].tolist(), label="3-D RMSE [m]")
    return save(fig, out / "robustness_map.png")


def learning_curve(runs: Mapping[str, np.ndarray], steps: np.ndarray,
                   references: Mapping[str, float], out: Path, name: str = "learning_curve.png",
                   ylabel: str = "3-D RMSE [m]") -> Path:
    """RMSE against training steps, one line per run, mean ± range, zero/fuzzy lines."""
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    curves = np.array(list(runs.values()))
    for i, (label, curve) in enumerate(runs.items()):
        ax.plot(steps, curve, color="C2", alpha=0.35 if len(runs) > 1 else 1.0, lw=1,
                label=None if len(runs) > 1 else f"PPO {label}")
        del i
    if len(runs) > 1:
        ax.plot(steps, curves.mean(axis=0), color="C2", lw=2, label=f"PPO (mean of {len(runs)})")
        ax.fill_between(steps, curves.min(axis=0), curves.max(axis=0), color="C2", alpha=0.15)
    for comp, value in references.items():
        ax.axhline(value, color=_colour(comp, 0), ls="--", lw=1.2, label=_label(comp))
    ax.set_xlabel("training steps")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, out / name)
