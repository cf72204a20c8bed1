"""Figures with every default contender: one colour and one label each, all panels drawn."""

from __future__ import annotations

import numpy as np

from experiments import plots
from experiments.compensators import DEFAULT_CONTENDERS


def test_every_default_contender_has_its_own_colour_and_label():
    colours = [plots._colour(name, i) for i, name in enumerate(DEFAULT_CONTENDERS)]
    labels = [plots._label(name) for name in DEFAULT_CONTENDERS]
    assert len(set(colours)) == len(DEFAULT_CONTENDERS)
    assert len(set(labels)) == len(DEFAULT_CONTENDERS)
    # A contender without a named colour takes one no named contender uses.
    assert plots._colour("my-module:thing", 0) not in plots.COLOURS.values()


def test_the_robustness_map_wraps_six_contenders_onto_two_rows(tmp_path, monkeypatch):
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
    assert len({round(ax.get_position().y0, 3) for ax in panels}) == 2  # two rows of three
    plt.close("all")
