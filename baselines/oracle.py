"""The oracle: the limit of compensation, from the disturbance itself (privileged).

It reads the ``oracle`` observation (61 entries, quad_env.envs.observation), whose last four
are the true disturbance at the start of the control period: the force and yaw moment the
plant applies beyond the IBS's nominal model (quad_env.envs.privileged,
``fill_true_disturbance``). Its action cancels it, −d / action_scale, clipped to the slot's
bounds [−1, 1]. What it leaves is what no compensator in the slot can remove at this rate:
the disturbance's change within a control period (gusts, turbulence, the IBS's own command),
what lies beyond the slot's bounds or the IBS's authority, the error of flying on measured
state, and the reference's own demands (steps, saturated climbs). It is privileged: never a
contender to choose.

**Measured, it is not yet a bound** (``python -m experiments.study.headroom``,
``results/headroom/``): on ``train`` it beats every hand-designed contender (0.694 m against
``dob-imu``'s 0.707, 256 validation episodes), but on ``train-air`` as drawn ``dob-imu`` beats
it (0.687 against 0.832 m; the oracle completes 98.4 %), and on single trajectory types of both
families it fails 1.6–2.4 % of episodes (tilt) that ``dob-imu`` completes. The z channel is
the cause: the same oracle with its z and yaw actions zeroed completes every ``train`` hover
episode. The disturbance as defined holds the plant's own fast responses to the command (the
full model's rotor and inflow transients against the nominal model's instant thrust), and
cancelling them at each period start, held for the period, feeds them back. Neither variant
tried in scratch runs (128 validation episodes) does better on ``train-air``: the exogenous
part alone (the true plant's acceleration with against without wind, air, payload and
coefficient errors) fails 4–5 % of episodes, and either form low-pass filtered with the
observer's time constants scores 0.712–0.765 m against ``dob-imu``'s 0.681. A bound has to be
optimised over a stated class on validation episodes, not assumed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.compensator import ACTION_DIM, check_obs, resolve_action_scale
from quad_env.envs.observation import OB, OBS_ORACLE


class OracleCompensator:
    """−(true disturbance) / scale, clipped to [−1, 1]: see the module docstring."""

    name = "oracle"
    observation = "oracle"
    privileged = True

    def __init__(self, action_scale: Any) -> None:
        self.action_scale = resolve_action_scale(action_scale)

    def reset(self) -> None:
        """Nothing to reset: it reads the disturbance afresh at every step."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        arr, single = check_obs(obs, OBS_ORACLE)
        d = arr[:, OB.TRUE_DISTURBANCE:OB.TRUE_DISTURBANCE + ACTION_DIM]
        action = np.clip(-d / self.action_scale, -1.0, 1.0).astype(np.float32)
        return action[0] if single else action
