"""Figures with every default contender: one colour and one label each, all panels drawn."""

from __future__ import annotations

import numpy as np

from experiments.compensators import DEFAULT_CONTENDERS, REGISTRY
from experiments.evaluation import plots


def test_every_default_contender_has_its_own_colour_and_label():
    colours = [plots._colour(name, i) for i, name in enumerate(DEFAULT_CONTENDERS)]
    labels = [plots._label(name) for name in DEFAULT_CONTENDERS]
    assert len(set(colours)) == len(DEFAULT_CONTENDERS)
    assert len(set(labels)) == len(DEFAULT_CONTENDERS)
    # A contender without a named colour takes one no named contender uses.
    assert plots._colour("my-module:thing", 0) not in {c.colour for c in REGISTRY.values()}


def test_the_robustness_map_wraps_the_default_contenders_in_rows_of_three(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    winds, masses = np.array([0.0, 4.0]), np.array([1.0, 1.3])
    score = {c: np.full((2, 2), 0.1 * (i + 1)) for i, c in enumerate(DEFAULT_CONTENDERS)}
    success = {c: np.ones((2, 2)) for c in DEFAULT_CONTENDERS}
    made = []
    real_save = plots.save
    monkeypatch.setattr(plots, "save", lambda fig, path: made.append(fig) or real_save(fig, path))
    path = plots.robustness_map(winds, masses, score, success, tmp_path)
    assert path.exists()
    panels = [ax for ax in made[0].axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == [plots._label(c) for c in DEFAULT_CONTENDERS]
    rows = -(-len(DEFAULT_CONTENDERS) // 3)
    assert len({round(ax.get_position().y0, 3) for ax in panels}) == rows  # rows of three
    plt.close("all")


# --------------------------------------------------------------------------- helpers

DT = 0.1


def _rollout(name: str, scenario: str, n: int = 1, duration: float = 50.0, scale: float = 1.0,
             fail_at: float | None = None, seed: int = 1_000_000):
    """A synthetic recorded Rollout: sine tracking errors of amplitude ``scale`` × 0.1 m."""
    from quad_env.runs.rollout import Rollout

    steps = int(round(duration / DT))
    t = (np.arange(steps) + 1) * DT
    errors = np.zeros((n, steps, 4))
    errors[:, :, :3] = 0.1 * scale * np.sin(t)[None, :, None] * (1 + np.arange(n))[:, None, None]
    valid = np.ones((n, steps), dtype=bool)
    code = np.zeros(n, dtype=np.int64)
    if fail_at is not None:
        valid[:, t > fail_at] = False
        code[:] = 3  # tilt
        errors[:, valid[0].sum() - 1, 0] = 2.5  # a spike just before the end
    reference = np.stack([np.cos(t), np.sin(t), 5.0 + 0 * t], axis=-1)[None].repeat(n, 0)
    return Rollout(scenario=scenario, compensator=name, seeds=np.arange(seed, seed + n), dt=DT,
                   errors=errors, valid=valid, compensation=np.zeros((n, steps, 4)),
                   saturation=np.zeros((n, steps)), code=code, error_limit=10.0,
                   position=reference + errors[:, :, :3], reference=reference)


def _capture(monkeypatch) -> list:
    """Collect every figure plots.save writes (and still write it)."""
    made: list = []
    real_save = plots.save
    monkeypatch.setattr(plots, "save", lambda fig, path: made.append(fig) or real_save(fig, path))
    return made


def _overlaps(fig, artist) -> list:
    """The visible axes of ``fig`` whose area the drawn ``artist`` overlaps."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)  # plots.save closed the figure: a fresh canvas draws it
    canvas.draw()
    renderer = canvas.get_renderer()
    box = artist.get_window_extent(renderer)
    return [ax for ax in fig.axes if ax.get_visible()
            and box.overlaps(ax.get_window_extent(renderer))]


def _spans(ax) -> list[tuple[float, float]]:
    """x-ranges [s] of the axvspan rectangles of ``ax``."""
    from matplotlib.patches import Rectangle

    return [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches
            if isinstance(p, Rectangle) and p.get_transform() != ax.transData]


def _data_lines(ax) -> list:
    """Lines drawn in data coordinates (not axhline/axvline)."""
    return [ln for ln in ax.lines if ln.get_transform() == ax.transData]


# --------------------------------------------------------------------------- labels


def test_every_figure_labels_contenders_by_their_cli_names():
    for name in (*DEFAULT_CONTENDERS, "my-module:thing"):
        assert plots._label(name) == name


# --------------------------------------------------------------------------- profiles


def test_profiles_have_one_legend_below_the_panels_and_none_inside_any(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    made = _capture(monkeypatch)
    rolls = {}
    for scen, fail in (("eval-storm", None), ("beyond-authority", 5.0)):
        for i, c in enumerate(DEFAULT_CONTENDERS):
            rolls[(scen, c)] = _rollout(c, scen, n=4, duration=10.0, scale=1 + i, fail_at=fail)
    plots.performance_profiles(rolls, tmp_path)
    fig = made[0]
    assert all(ax.get_legend() is None for ax in fig.axes)
    assert len(fig.legends) == 1
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == [*DEFAULT_CONTENDERS, "pointwise 95 % Wilson band"]
    assert _overlaps(fig, fig.legends[0]) == []
    # The panel where nothing succeeded says so.
    beyond = next(ax for ax in fig.axes if ax.get_title().startswith("beyond-authority"))
    assert any("no contender completed" in t.get_text() for t in beyond.texts)
    plt.close("all")


# --------------------------------------------------------------------------- paper figures


def _paper_figs(tmp_path, monkeypatch, scenario: str, **kw) -> list:
    from quad_env.episodes.scenarios import get_scenario

    made = _capture(monkeypatch)
    duration = get_scenario(scenario).duration
    rolls = {c: _rollout(c, scenario, duration=duration, scale=1 + i, **kw)
             for i, c in enumerate(DEFAULT_CONTENDERS)}
    paths = plots.paper_figures(rolls, tmp_path, scenario)
    assert [p.name[:5] for p in paths] == [f"fig{k:02d}" for k in range(6, 12)]
    return made


def test_paper_figures_shade_the_wind_window_of_the_scenario(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from quad_env.episodes.scenarios import get_scenario

    s = get_scenario("paper-wind")
    window = (s.wind_on[0], s.wind_on[0] + s.wind_duration[0])
    assert window == (10.0, 40.0)  # the paper's: read from the scenario, not the figure code
    for fig in _paper_figs(tmp_path, monkeypatch, "paper-wind"):
        for ax in fig.axes:
            assert _spans(ax) == [window]
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert "wind force (10, 10, -10) N, 10–40 s" in labels
    plt.close("all")


def test_paper_figures_shade_the_payload_from_its_time_to_the_end(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from quad_env.episodes.scenarios import get_scenario

    s = get_scenario("paper-mass")
    for fig in _paper_figs(tmp_path, monkeypatch, "paper-mass"):
        for ax in fig.axes:
            assert _spans(ax) == [(s.mass_time[0], s.duration)]
    assert plots.disturbance_windows("paper-nominal") == []
    assert plots.disturbance_windows("train") == []  # randomised windows: nothing to shade
    plt.close("all")


def test_paper_legends_sit_outside_the_axes_and_positions_show_the_error(tmp_path,
                                                                          monkeypatch):
    import matplotlib.pyplot as plt

    figs = _paper_figs(tmp_path, monkeypatch, "paper-nominal")
    for fig, (_, axis, what) in zip(figs, plots.PAPER_FIGURES, strict=True):
        assert all(ax.get_legend() is None for ax in fig.axes)
        assert len(fig.legends) == 1 and _overlaps(fig, fig.legends[0]) == []
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert labels[:len(DEFAULT_CONTENDERS)] == list(DEFAULT_CONTENDERS)
        if what == "position":
            top, below = fig.axes
            assert "desired" in labels
            ref = next(ln for ln in top.lines if ln.get_label() == "desired")
            assert ref.get_zorder() > max(ln.get_zorder() for ln in top.lines if ln is not ref)
            assert below.get_ylabel().startswith(f"e_{plots.AXIS_NAMES[axis]}")
            # The error panel separates contenders whose positions overlap: 1×, 2×, … 0.1 m.
            peaks = [np.abs(ln.get_ydata()).max() for ln in _data_lines(below)]
            assert np.allclose(peaks, 0.1 * np.arange(1, len(DEFAULT_CONTENDERS) + 1), atol=1e-3)
    plt.close("all")


def test_an_error_panel_flattened_by_a_step_zooms_and_marks_the_clipped_peak():
    t = np.linspace(0.0, 50.0, 501)
    smooth = 0.05 * np.sin(t)
    assert plots.zoom_limits(smooth) is None
    step = smooth - 10.0 * np.exp(-(t - 25.0)) * (t >= 25.0)
    lo, hi = plots.zoom_limits(step)
    assert step.min() + 5.0 < lo < 0.0 and hi >= smooth.max()  # the 10 m dip is clipped
    bulk = np.abs(step) <= 4 * np.percentile(np.abs(step), 90)
    assert np.all((step[bulk] >= lo) & (step[bulk] <= hi))  # only the excursion is clipped


def test_paper_captions_say_what_is_plotted_with_units_and_who_tracks_best():
    from quad_env.episodes.scenarios import get_scenario

    s = get_scenario("paper-wind")
    rolls = {c: _rollout(c, "paper-wind", duration=s.duration, scale=1 + i)
             for i, c in enumerate(DEFAULT_CONTENDERS)}
    cap = plots.paper_caption(6, rolls, "paper-wind")
    for fragment in ("x position [m]", "e_x = x − x_d [m]", "time [s]", "10–40 s",
                     "after the wind starts at 10 s", "RMS e_x inside the shaded window [m]",
                     "lowest: zero", *DEFAULT_CONTENDERS):
        assert fragment in cap, fragment
    assert "the paper's Fig." not in cap
    nominal = plots.paper_caption(11, rolls, "paper-nominal")
    assert "No disturbance" in nominal and "steps 10 m up" in nominal


# --------------------------------------------------------------------------- bars


def test_bar_legend_swatches_are_plain_and_hatching_has_its_own_entry(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    made = _capture(monkeypatch)
    summary = [{"scenario": scen, "compensator": c, "score_3d_mean": 0.1 * (j + 1),
                "score_3d_mean_ci95": [0.05, 0.2 * (j + 1)], "unreliable": scen == "paper-wind"}
               for scen in ("paper-wind", "train", "beyond-authority")
               for j, c in enumerate(DEFAULT_CONTENDERS)]
    plots.bar_chart(summary, tmp_path)
    fig = made[0]
    assert all(ax.get_legend() is None for ax in fig.axes)
    legend = fig.legends[0]
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == [*DEFAULT_CONTENDERS, "hatched: n < 10 episodes"]
    hatches = [h.get_hatch() for h in legend.legend_handles]
    assert hatches == [None] * len(DEFAULT_CONTENDERS) + ["//"]
    assert _overlaps(fig, legend) == []
    # The bars themselves: hatched exactly where the record is unreliable.
    bars = [p for p in fig.axes[0].patches if p.get_hatch() == "//"]
    assert len(bars) == len(DEFAULT_CONTENDERS)
    plt.close("all")


# --------------------------------------------------------------------------- gusts


def test_gust_response_titles_the_seed_and_its_y_limits_hold_every_curve(tmp_path,
                                                                         monkeypatch):
    import matplotlib.pyplot as plt

    made = _capture(monkeypatch)
    rolls = {c: _rollout(c, "air-turbulent", n=2, duration=20.0,
                         fail_at=10.9 if c == "fuzzy" else None, seed=1_000_000)
             for c in DEFAULT_CONTENDERS}
    time = np.arange(200) * DT
    air = np.stack([np.sin(time), np.cos(time), 0.1 * time], axis=-1)
    plots.gust_response(time, air, rolls, 1, tmp_path, "air-turbulent")
    fig = made[0]
    assert "test seed 1000001" in fig.axes[0].get_title()
    assert "episode" not in fig.axes[0].get_title()
    assert fig.axes[0].get_ylabel().endswith("[m/s]") and fig.axes[-1].get_xlabel() == "time [s]"
    for ax in fig.axes[1:]:
        assert ax.get_ylabel().endswith("[m]")
        lo, hi = ax.get_ylim()
        for line in _data_lines(ax):
            y = np.asarray(line.get_ydata(), dtype=float)
            y = y[np.isfinite(y)]
            assert np.all((y > lo) & (y < hi)), (ax.get_ylabel(), line.get_label())
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    assert "fuzzy (tilt at 10.9 s)" in labels and "zero" in labels
    for ax in fig.axes:
        if ax.get_legend() is not None:
            assert _overlaps(fig, ax.get_legend()) == []
    plt.close("all")


def test_sweep_curves_draw_the_fixed_contenders_on_the_same_episodes(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    made = []
    real_save = plots.save
    monkeypatch.setattr(plots, "save", lambda fig, path: made.append(fig) or real_save(fig, path))
    runs = [{1: 0.9, 2: 0.7}, {1: 0.8, 2: 0.72}]
    assert plots.sweep_curves({"air-dob": runs}, tmp_path, {"dob": 0.687}).exists()
    ax = made[0].axes[0]
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert [line.get_ydata()[0] for line in dashed] == [0.687]
    assert dashed[0].get_color() == plots._colour("dob", 0)
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["dob (same episodes)", "PPO air-dob (median of 2 seeds)"]
    plt.close("all")
