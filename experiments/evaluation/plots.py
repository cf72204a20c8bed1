"""Figures: the paper's Figs 6–11, bar charts with intervals, robustness maps, learning curves.

Every figure is written atomically as PNG (matplotlib's Agg backend, no display needed).
Contenders are labelled by their CLI names (``zero``, ``fuzzy``, ``dob``, …), as in the tables.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from experiments.compensators import colour
from experiments.evaluation.records import MIN_RELIABLE
from experiments.evaluation.stats import performance_profile, wilson_interval
from quad_env.episodes.scenarios import (
    BEYOND_SCENARIOS,
    MAX_STEP_HEIGHT,
    PAPER_STEP_TIME,
    get_scenario,
)
from quad_env.io import atomic_path  # noqa: E402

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
WINDOW_COLOURS = {"wind": "#6baed6", "payload": "#fdae6b"}
"""Shading of the disturbance windows in the paper figures."""
ZOOM_RATIO = 20.0
"""An error panel whose peak |e| exceeds this many times its 90th percentile zooms in."""
ZOOM_BULK = 4.0
"""A zoomed error panel shows ± this many times the 90th percentile of |e|."""


@dataclass(frozen=True)
class Window:
    """A disturbance window of a scenario: ``start``–``end`` [s], ``kind`` wind or payload."""
    kind: str
    start: float
    end: float
    label: str


def save(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _label(name: str) -> str:
    """A contender's label in every figure: its CLI name, as in the tables."""
    return name


def _colour(name: str, i: int) -> str:
    """The contender's colour in the registry (:func:`experiments.compensators.colour`)."""
    return colour(name, i)


def _fixed(r: tuple[float, float]) -> float | None:
    """The value of a range that holds one value, else None."""
    return float(r[0]) if r[0] == r[1] else None


def _has_wind(s) -> bool:
    """The scenario blows some wind (force, gusts or moving air) in its wind window."""
    fixed = s.wind is not None and any(w != 0.0 for w in s.wind)
    box = s.wind_box is not None and any(r != (0.0, 0.0) for r in s.wind_box)
    return fixed or box or s.wind_magnitude[1] > 0 or s.gust_std[1] > 0 or s.airspeed


def disturbance_windows(scenario: str) -> list[Window]:
    """The fixed wind and payload windows [s] of the named scenario (none if randomised)."""
    try:
        s = get_scenario(scenario)
    except ValueError:
        return []
    out = []
    on, length = _fixed(s.wind_on), _fixed(s.wind_duration)
    if _has_wind(s) and on is not None and length is not None and on < s.duration:
        end = min(on + length, s.duration)
        force = (f" force ({', '.join(f'{w:g}' for w in s.wind)}) N"
                 if s.wind is not None else "")
        out.append(Window("wind", on, end, f"wind{force}, {on:g}–{end:g} s"))
    at = _fixed(s.mass_time)
    changed = s.mass_scale != (1.0, 1.0) or s.inertia_scale != (1.0, 1.0)
    if changed and at is not None and at < s.duration:
        scale = _fixed(s.mass_scale)
        what = f"mass ×{scale:g}" if scale is not None else "mass change"
        out.append(Window("payload", at, s.duration, f"payload ({what}) from {at:g} s"))
    return out


def _shade(ax, windows: Sequence[Window], label: bool) -> None:
    """Light spans over the disturbance windows; labelled (for the legend) if ``label``."""
    for w in windows:
        ax.axvspan(w.start, w.end, color=WINDOW_COLOURS[w.kind], alpha=0.18, lw=0, zorder=0,
                   label=w.label if label else None)


def _below_legend(fig, handles: Sequence, labels: Sequence[str], ncol: int = 4):
    """One legend for the whole figure, under its axes (never over data)."""
    return fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0),
                      ncol=min(ncol, max(len(labels), 1)), fontsize=8, frameon=False)


def _plot_series(ax, rollouts: Mapping[str, object], axis: int, what: str) -> None:
    """Each contender's position or error along ``axis`` [m] over time [s]."""
    for i, (name, roll) in enumerate(rollouts.items()):
        valid = roll.valid[0]
        y = roll.position[0, :, axis] if what == "position" else roll.errors[0, :, axis]
        ax.plot(roll.time[valid], y[valid], color=_colour(name, i), lw=1.1,
                label=_label(name))


def _errors(rollouts: Mapping[str, object], axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Every contender's valid samples of the error along ``axis``: times [s], errors [m]."""
    t = np.concatenate([r.time[r.valid[0]] for r in rollouts.values()])
    e = np.concatenate([r.errors[0, r.valid[0], axis] for r in rollouts.values()])
    return t, e


def zoom_limits(errors: np.ndarray) -> tuple[float, float] | None:
    """y-limits [m] onto the bulk of ``errors``, or None if no excursion flattens them.

    A short excursion (a reference step) whose peak |e| exceeds ZOOM_RATIO × the 90th
    percentile of |e| is clipped: the limits hold ± ZOOM_BULK × that percentile.
    """
    bulk = float(np.percentile(np.abs(errors), 90)) if errors.size else 0.0
    if not bulk > 0 or np.abs(errors).max() <= ZOOM_RATIO * bulk:
        return None
    lim = ZOOM_BULK * bulk
    return max(float(errors.min()), -lim) - 0.1 * lim, min(float(errors.max()), lim) + 0.1 * lim


def _mark_clipped(ax, t: np.ndarray, e: np.ndarray, limits: tuple[float, float]) -> None:
    """Zoom ``ax`` to ``limits`` and mark the clipped peak of ``e`` [m] at its time [s]."""
    ax.set_ylim(*limits)
    k = int(np.argmax(np.abs(e)))
    edge = limits[1] if e[k] > 0 else limits[0]
    ax.plot(t[k], edge, "v" if e[k] < 0 else "^", color="k", ms=7, clip_on=False, zorder=6)
    ax.annotate(f"clipped: peaks at {e[k]:+.2f} m ({t[k]:.1f} s)", (t[k], edge),
                xytext=(-8, 6 if e[k] < 0 else -6), textcoords="offset points", fontsize=8,
                ha="right", va="bottom" if e[k] < 0 else "top")


def _error_label(axis: int) -> str:
    n = AXIS_NAMES[axis]
    return f"e_{n} = {n} − {n}_d [m]"


def paper_figures(rollouts: Mapping[str, object], out: Path, scenario: str) -> list[Path]:
    """Figs 6–11 for one scenario from recorded rollouts (one episode each), by compensator.

    Position figures get the tracking error [m] in a panel below (the curves of several
    contenders lie on top of each other); the scenario's disturbance windows are shaded.
    """
    windows = disturbance_windows(scenario)
    any_roll = next(iter(rollouts.values()))
    paths = []
    for number, axis, what in PAPER_FIGURES:
        name = AXIS_NAMES[axis]
        if what == "position":
            fig, (ax, ax_e) = plt.subplots(2, 1, figsize=(7.5, 5.2), sharex=True,
                                           gridspec_kw={"height_ratios": [1.6, 1]})
            valid = any_roll.valid[0]
            # The reference last and on top: the contenders' curves would hide it.
            _plot_series(ax, rollouts, axis, "position")
            ax.plot(any_roll.time[valid], any_roll.reference[0, valid, axis], "k--", lw=1.3,
                    zorder=5, label="desired")
            ax.set_ylabel(f"{name} [m]")
            _plot_series(ax_e, rollouts, axis, "error")
            ax_e.axhline(0.0, color="0.6", lw=0.6)
            ax_e.set_ylabel(f"e_{name} [m]")
            t_e, e = _errors(rollouts, axis)
            limits = zoom_limits(e)
            if limits is not None:
                _mark_clipped(ax_e, t_e, e, limits)
            axes = (ax, ax_e)
            title = f"Fig. {number}: {name} displacement and its error — {scenario}"
        else:
            fig, ax = plt.subplots(figsize=(7.5, 3.4))
            _plot_series(ax, rollouts, axis, "error")
            ax.axhline(0.0, color="0.6", lw=0.6)
            ax.set_ylabel(_error_label(axis))
            axes = (ax,)
            title = f"Fig. {number}: {name} error — {scenario}"
        for a in axes:
            _shade(a, windows, label=a is ax)
            a.grid(alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        ax.set_title(title)
        fig.tight_layout()
        _below_legend(fig, *ax.get_legend_handles_labels())
        paths.append(save(fig, out / f"fig{number:02d}_{name}_{what}.png"))
    return paths


def _window_rms(roll, axis: int, windows: Sequence[Window]) -> float:
    """RMS error along ``axis`` [m] on the valid samples inside ``windows`` (all if none)."""
    t, valid = roll.time, roll.valid[0]
    inside = np.zeros_like(valid) if windows else np.ones_like(valid)
    for w in windows:
        inside |= (t >= w.start) & (t <= w.end)
    e = roll.errors[0, valid & inside, axis]
    return float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def _rms_sentence(rollouts: Mapping[str, object], axis: int, windows: Sequence[Window]) -> str:
    """Which contender tracks best: RMS error per contender [m], inside the windows."""
    n = AXIS_NAMES[axis]
    where = "inside the shaded window" if windows else "over the whole episode"
    parts, done = [], {}
    for name, roll in rollouts.items():
        rms = _window_rms(roll, axis, windows)
        end = "" if roll.valid[0].all() else f" (ended at {roll.time[roll.valid[0]].max():.1f} s)"
        parts.append(f"{_label(name)} {rms:.3g}{end}")
        if not end:
            done[name] = rms
    text = f"RMS e_{n} {where} [m]: {', '.join(parts)}"
    if done:
        text += f"; lowest: {_label(min(done, key=done.get))}"
    return text + "."


def _look_sentence(windows: Sequence[Window], duration: float) -> str:
    """What to look at: how fast each error returns toward 0 after each change [s]."""
    events = []
    for w in windows:
        verb = "starts" if w.kind == "wind" else "is added"
        events.append(f"the {w.kind} {verb} at {w.start:g} s")
        if w.kind == "wind" and w.end < duration:
            events.append(f"it stops at {w.end:g} s")
    return f" Look at how fast each error returns toward 0 after {' and after '.join(events)}."


def _what_sentence(number: int, rollouts: Mapping[str, object], scenario: str) -> str:
    """What the paper's Fig. ``number`` plots, with units."""
    axis, what = next((a, w) for k, a, w in PAPER_FIGURES if k == number)
    n = AXIS_NAMES[axis]
    error = f"the tracking error e_{n} = {n} − {n}_d [m]"
    if what == "error":
        return (f"{scenario}, one deterministic episode: {error} of every compensator against "
                "time [s].")
    text = (f"{scenario}, one deterministic episode: top, the {n} position [m] of every "
            f"compensator against time [s], the desired trajectory black dashed; below, {error}, "
            "which separates curves that lie on top of each other.")
    if zoom_limits(_errors(rollouts, axis)[1]) is not None:
        full = next(k for k, a, w in PAPER_FIGURES if a == axis and w == "error")
        text += (" The error panel is zoomed onto the bulk of the samples; its clipped peak is "
                 f"marked (Fig. {full} shows the full range).")
    return text


def paper_caption(number: int, rollouts: Mapping[str, object], scenario: str) -> str:
    """The caption of the paper's Fig. ``number`` for ``scenario``.

    What is plotted (with units), the shaded disturbance, what to look at, and each
    contender's RMS error [m] where it matters.
    """
    s = get_scenario(scenario)
    axis = next(a for k, a, _ in PAPER_FIGURES if k == number)
    text = _what_sentence(number, rollouts, scenario)
    windows = disturbance_windows(scenario)
    if windows:
        text += " Shaded: " + "; ".join(w.label for w in windows) + "."
        text += _look_sentence(windows, s.duration)
    else:
        text += " No disturbance: the compensators differ only in how they track."
    if axis == 2 and s.trajectories == ("paper",) and s.duration > PAPER_STEP_TIME:
        text += (f" At {PAPER_STEP_TIME:g} s the reference steps {MAX_STEP_HEIGHT:g} m up (the "
                 "paper's altitude step): every error jumps there.")
    return f"{text} {_rms_sentence(rollouts, axis, windows)}"


def _bar_legend(fig, comps: Sequence[str], hatched: bool) -> None:
    """Plain swatches per contender, one hatched swatch for n < MIN_RELIABLE, under the axes."""
    handles = [Patch(facecolor=_colour(c, j), label=_label(c)) for j, c in enumerate(comps)]
    if hatched:
        handles.append(Patch(facecolor="0.6", edgecolor="white", hatch="//",
                             label=f"hatched: n < {MIN_RELIABLE} episodes"))
    _below_legend(fig, handles, [h.get_label() for h in handles], ncol=len(handles))


def bar_chart(summary: Sequence[dict], out: Path) -> Path:
    """Mean failure-aware 3-D RMSE [m] with 95 % bootstrap intervals, grouped by scenario.

    The statistic of the tables beside it (``score_3d_mean``); bars on fewer than 10 episodes
    are hatched; beyond-authority families get their own panel (their scale is another).
    """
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
                       hatch="//" if rec["unreliable"] else None, edgecolor="white")
        ax.set_xticks(range(len(group)), group, rotation=20, ha="right")
        ax.grid(alpha=0.3, axis="y")
        if group[0] in BEYOND_SCENARIOS:
            ax.set_title("beyond authority\n(reported apart)", fontsize=9)
    axes[0, 0].set_ylabel("failure-aware 3-D RMSE,\nmean over all episodes [m]")
    fig.suptitle("Failure-aware score by scenario (a summary of both parts of the verdict; "
                 "lower is better; 95 % bootstrap CI)", fontsize=10)
    fig.tight_layout()
    _bar_legend(fig, comps, any(r["unreliable"] for r in summary))
    return save(fig, out / "bars_score_3d.png")


def _profile_panel(ax, group: Mapping[str, object], t_skip: float) -> None:
    """One scenario's profiles: P(success and 3-D RMSE ≤ τ) against τ [m], Wilson bands."""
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
    if not done:
        ax.text(0.5, 0.55, "no contender completed\nan episode: every curve is 0",
                transform=ax.transAxes, ha="center", va="center", fontsize=8, color="0.3")


def performance_profiles(rolls: Mapping[tuple[str, str], object], out: Path,
                         t_skip: float = 2.0) -> Path:
    """P(success and 3-D RMSE ≤ τ) against τ [m] per randomised scenario, Wilson bands.

    One legend for every panel, below the grid.
    """
    scenarios = [s for s in dict.fromkeys(s for s, _ in rolls)
                 if rolls[next(k for k in rolls if k[0] == s)].seeds.size > 1]
    cols = min(3, max(len(scenarios), 1))
    rows = -(-len(scenarios) // cols) if scenarios else 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.3 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.flat[len(scenarios):]:
        ax.set_visible(False)
    for ax, scen in zip(axes.flat, scenarios, strict=False):
        group = {c: r for (s, c), r in rolls.items() if s == scen}
        _profile_panel(ax, group, t_skip)
        ax.set_title(f"{scen} (n = {next(iter(group.values())).seeds.size})", fontsize=9)
        ax.set_xlabel("τ: 3-D RMSE threshold [m]")
        ax.set_ylabel("P(success and RMSE ≤ τ)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if labels:
        handles.append(Patch(facecolor="0.5", alpha=0.3, label="pointwise 95 % Wilson band"))
        _below_legend(fig, handles, [*labels, handles[-1].get_label()], ncol=len(handles))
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


def sweep_curves(curves: Mapping[str, Sequence[Mapping[int, float]]], out: Path,
                 references: Mapping[str, float] | None = None) -> Path:
    """Validation score against steps per variant: median over seeds, min–max band.

    ``references``: fixed contenders' scores on the same validation episodes [m], each a
    dashed line in its colour.
    """
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    for k, (name, value) in enumerate((references or {}).items()):
        ax.axhline(value, color=_colour(name, k), ls="--", lw=1,
                   label=f"{_label(name)} (same episodes)")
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


def _limits(arrays: Sequence[np.ndarray], pad: float = 0.08) -> tuple[float, float]:
    """y-limits that contain every finite value of ``arrays`` and 0, padded by ``pad``."""
    finite = [a[np.isfinite(a)] for a in arrays]
    values = np.concatenate([np.zeros(1), *finite])
    lo, hi = float(values.min()), float(values.max())
    margin = pad * (hi - lo) if hi > lo else 1.0
    return lo - margin, hi + margin


def _end_label(name: str, roll, episode: int) -> tuple[str, float | None]:
    """Legend label of a contender and the time [s] its episode ended early (None: it ran)."""
    valid = roll.valid[episode]
    if valid.all():
        return _label(name), None
    t_end = float(roll.time[valid].max(initial=0.0))
    return f"{_label(name)} ({roll.reasons[episode]} at {t_end:.1f} s)", t_end


def gust_response(time: np.ndarray, air: np.ndarray, rollouts: Mapping[str, object],
                  episode: int, out: Path, scenario: str) -> Path:
    """One episode's Dryden gust record and each compensator's position error under it.

    ``air`` is the air velocity ``(T, 3)`` [m/s, world frame] the episode's vehicle meets at
    ``time`` [s]; ``rollouts`` maps compensator names to rollouts of the same episodes. An
    episode that ended early ends in × with a dotted line; every y-range holds every curve.
    """
    seed = int(next(iter(rollouts.values())).seeds[episode])
    fig, axes = plt.subplots(4, 1, figsize=(8.5, 8.5), sharex=True,
                             gridspec_kw={"height_ratios": [1.3, 1, 1, 1]})
    for a, name in enumerate(("x (east)", "y (north)", "z (up)")):
        axes[0].plot(time, air[:, a], lw=0.9, label=name)
    axes[0].set_ylabel("air velocity [m/s]")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                   title="air velocity", title_fontsize=8)
    axes[0].set_title(f"{scenario}, test seed {seed}: the gust record and the responses")
    plotted: list[list[np.ndarray]] = [[], [], []]
    for i, (name, roll) in enumerate(rollouts.items()):
        label, t_end = _end_label(name, roll, episode)
        valid = roll.valid[episode]
        for a in range(3):
            e = np.where(valid, roll.errors[episode, :, a], np.nan)
            axes[1 + a].plot(roll.time, e, lw=1.0, color=_colour(name, i), label=label)
            plotted[a].append(e)
            if t_end is not None:
                axes[1 + a].plot(t_end, e[valid][-1], "x", ms=6, mew=1.5,
                                 color=_colour(name, i))
                axes[1 + a].axvline(t_end, color=_colour(name, i), ls=":", lw=1.0)
    for a, ax in enumerate(axes[1:]):
        n = AXIS_NAMES[a]
        ax.set_ylabel(f"e_{n} = {n} − {n}_d [m]")
        ax.axhline(0.0, color="0.7", lw=0.6)
        ax.set_ylim(*_limits(plotted[a]))
        ax.grid(alpha=0.3)
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                   title="position error (× : ended early)", title_fontsize=8)
    axes[-1].set_xlabel("time [s]")
    return save(fig, Path(out) / f"gust_response_{scenario}.png")
