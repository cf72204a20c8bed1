"""Do no harm: does a compensator make the base controller worse where it was already good?

On ``paper-nominal`` (calm air, the paper's circle with its 10 m altitude step at 25 s) the
bare IBS tracks x and y well; a residual should not spoil that. Per compensator:

* ``rmse_x``, ``rmse_y`` [m] after :data:`~quad_env.metrics.PAPER_T_SKIP`;
* ``step_excursion_xy`` [m]: the largest horizontal error ‖(e_x, e_y)‖ in the 5 s after the
  altitude step (cross-axis coupling);
* action smoothness (:func:`quad_env.metrics.action_smoothness`) on ``paper-nominal`` and over
  a set of ``train`` episodes: mean |Δa| per control step and the share of power above 2 Hz.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from quad_env.metrics import PAPER_T_SKIP, action_smoothness
from quad_env.rollout import Rollout, rollout

STEP_WINDOW = (25.0, 30.0)
"""Window after paper-nominal's 10 m altitude step in which cross-axis excursion is taken [s]."""


def _smoothness(roll: Rollout, action_scale) -> dict[str, float]:
    s = action_smoothness(roll.compensation, action_scale, roll.dt, roll.valid)
    return {k: float(np.nanmean(v)) for k, v in s.items()}


def harm_record(compensator, name: str, train_seeds: Sequence[int], action_scale,
                train_scenario: str = "train") -> dict[str, Any]:
    """The do-no-harm figures of one compensator (see the module docstring)."""
    nominal = rollout(compensator, "paper-nominal", [0], name=name)
    m = nominal.metrics(PAPER_T_SKIP)
    t = nominal.time
    window = (t > STEP_WINDOW[0]) & (t <= STEP_WINDOW[1]) & nominal.valid[0]
    excursion = float(np.hypot(nominal.errors[0, window, 0], nominal.errors[0, window, 1]).max())
    smooth_nominal = _smoothness(nominal, action_scale)
    train = rollout(compensator, train_scenario, train_seeds, name=name)
    smooth_train = _smoothness(train, action_scale)
    return {
        "compensator": name,
        "paper_nominal_completed": bool(nominal.completed[0]),
        "rmse_x": float(m["rmse_x"][0]),
        "rmse_y": float(m["rmse_y"][0]),
        "step_excursion_xy": excursion,
        "nominal_mean_abs_action_change": smooth_nominal["mean_abs_action_change"],
        "nominal_high_frequency_share": smooth_nominal["high_frequency_share"],
        f"{train_scenario}_mean_abs_action_change": smooth_train["mean_abs_action_change"],
        f"{train_scenario}_high_frequency_share": smooth_train["high_frequency_share"],
        f"{train_scenario}_episodes": len(train_seeds),
    }


def harm_verdict(records: list[dict[str, Any]], candidate: str, base: str = "zero",
                 smooth_reference: str = "fuzzy") -> dict[str, bool]:
    """The issue's do-no-harm checks of ``candidate`` against bare IBS and the fuzzy's smoothness.

    x and y RMSE and the step excursion no larger than ``base``'s; mean |Δa| and the high-
    frequency share no larger than ``smooth_reference``'s (on paper-nominal and train).
    """
    by = {r["compensator"]: r for r in records}
    c, b, s = by[candidate], by[base], by[smooth_reference]
    smooth_keys = [k for k in c if k.endswith(("mean_abs_action_change", "high_frequency_share"))]
    return {
        "rmse_x_not_above_bare_ibs": c["rmse_x"] <= b["rmse_x"],
        "rmse_y_not_above_bare_ibs": c["rmse_y"] <= b["rmse_y"],
        "step_excursion_not_above_bare_ibs": c["step_excursion_xy"] <= b["step_excursion_xy"],
        "smoothness_not_above_fuzzy": all(c[k] <= s[k] for k in smooth_keys),
    }
