"""``QuadFIBS-v0``: the Gymnasium environment around the tracking task."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quad_env.envs.task import DEFAULT_ACTION_SCALE, TrackingTask
from quad_env.physics.dynamics import S


class QuadFIBSEnv(gym.Env):
    """Quadrotor trajectory tracking with an IBS base controller and a compensation slot.

    ## Description
    The plant is the full nonlinear quadrotor of Shraim, Harkouss & Bazzi (2017) — blade-element
    rotor loads, ground effect, gyroscopic terms, motor lag and rotor-speed limits — flying a
    reference trajectory under the integral back-stepping (IBS) controller of the paper. The
    agent does not fly the vehicle: it fills the *compensation slot*, adding a force and a yaw
    moment to the IBS outputs before the force inversion, as the paper's fuzzy compensator does.
    Action 0 is the bare IBS. Disturbances (wind, gusts, payload changes, coefficient errors,
    motor-lag spread) are drawn from the chosen scenario. World frame, z up.

    ## Action Space
    ``Box(-1, 1, (4,), float32)``, multiplied by ``action_scale`` (default (5, 5, 5, 0.1)):

    | Num | Action | Unit at ±1 (default) |
    |-----|--------|----------------------|
    | 0 | ΔFx, world-frame force on the desired-force vector | 5 N |
    | 1 | ΔFy | 5 N |
    | 2 | ΔFz (positive pushes up) | 5 N |
    | 3 | ΔMψ, yaw moment added to U4 | 0.1 N·m |

    Finite values outside [-1, 1] are clipped; NaN/inf or a wrong shape raise ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (d,), float32)`` in physical units, ``d`` by ``observation``: ``errors``
    8, ``full`` 24 (the default), ``extended`` 28, ``imu`` 31, ``base`` 39 — each a prefix of
    the next (``quad_env.envs.observation.OBS``; ``OBS.describe()`` prints the table):

    | Num | Observation | Unit |
    |-----|-------------|------|
    | 0–3 | e = (x − x_d, y − y_d, z − z_d, ψ − ψ_d) (paper's sign, ψ wrapped) | m, m, m, rad |
    | 4–7 | ė = (ẋ − ẋ_d, ẏ − ẏ_d, ż − ż_d, ψ̇ − ψ̇_d) | m/s, m/s, m/s, rad/s |
    | 8–9 | roll φ, pitch θ | rad |
    | 10–12 | φ̇, θ̇, ψ̇ | rad/s |
    | 13–15 | reference acceleration ẍ_d, ÿ_d, z̈_d | m/s² |
    | 16 | IBS thrust U1 minus the nominal weight mg | N |
    | 17–19 | IBS torques U2, U3, U4 | N·m |
    | 20–23 | previous (applied) action | - |
    | 24 | ``extended``: yaw ψ | rad |
    | 25–27 | ``extended``: world-frame rotor force U1·R(φ, θ, ψ)e_z, applied U1 | N |
    | 28–30 | ``imu``: accelerometer specific force, body frame | m/s² |
    | 31–34 | ``base``: the base observer's estimate d̂ (x, y, z, ψ) | N, N, N, N·m |
    | 35–38 | ``base``: the base observer's action | - |

    The disturbance itself is never observed. Where the scenario has sensing
    (``quad_env.physics.sensing``) every entry is of the measured state — noise, bias,
    latency — as the IBS's own inputs are; reward and termination are of the true state.

    ## Residual on a base
    ``base="dob"`` runs the disturbance observer inside the loop (``base="dob-imu"``: its
    filter on the accelerometer): the action is a residual added to the observer's (applied:
    their sum, clipped to [-1, 1]), the reward's effort and rate terms are the residual's, and
    action 0 flies exactly as the observer in the slot (needs ``observation`` ``extended`` or
    wider, ``imu`` or wider for ``dob-imu``; ``base`` shows the observer to the agent).

    ## Rewards
    r = ½ exp(−‖e_xyz‖ / 3 m) + ½ exp(−‖e_xyz‖ / 0.1 m) − 0.1 |e_ψ| − 0.01 ‖a‖²: the tracking
    terms give 1 for perfect tracking, keep a slope out to the 10–15 m divergence limit and reward
    centimetre precision; a termination subtracts 10 (see ``RewardConfig``; its optional
    ``action_rate_weight`` also charges ‖a_k − a_{k−1}‖², off by default). ``info`` carries the
    terms as added — ``reward_tracking``, ``reward_yaw``, ``reward_effort``,
    ``reward_action_rate``, ``reward_termination`` — which sum to the reward; the function is
    ``quad_env.envs.reward.step_reward``.

    ## Starting State
    Randomised scenarios start on the reference: its position and velocity at t = 0, the
    attitude and rotor speeds that produce its acceleration (nominal model). The paper runs
    (``Scenario.start = "rest"``) start at rest, hovering at the reference's initial point.
    Every randomised draw lies inside the IBS's authority (``quad_env.episodes.authority``) except
    in
    ``beyond-authority``.

    ## Episode End
    Terminated on a crash (floor hit faster than 3 m/s), a non-finite state, tilt beyond 80°,
    or position error beyond the scenario's ``max_error`` (at least the largest reference step
    plus 5 m: 15 m in ``train`` and the paper runs, whose 10 m altitude step is itself an
    error; 10 m in ``eval-storm`` and ``beyond-authority``; 5 m, the default, elsewhere);
    ``info["termination_reason"]`` says which. Truncated after ``max_episode_steps`` control
    steps (default: scenario duration / control period, e.g. 1500 steps = 30 s for ``train``,
    2500 = 50 s for the paper scenarios). ``gym.make(..., max_episode_steps=N)`` adds
    Gymnasium's ``TimeLimit``, which can only shorten that; for longer episodes pass a
    scenario with a longer ``duration`` (``dataclasses.replace(get_scenario(...),
    duration=...)``); constructing the env directly takes ``max_episode_steps`` as well.

    ## Arguments
    ``gym.make("QuadFIBS-v0", scenario="train", observation="full", action_scale=(5, 5, 5, 0.1),
    params=DEFAULT_PARAMS, gains=PAPER_GAINS, rates=Rates(physics_dt=0.002, substeps=10),
    reward=RewardConfig(), max_episode_steps=None, render_mode=None, base=None,
    base_gains=None)``. ``scenario`` is a name
    from :data:`quad_env.episodes.scenarios.SCENARIOS` or a :class:`Scenario`. ``env.unwrapped.dt``
    is the
    control period in seconds (0.02 by default: 50 Hz slot, 500 Hz physics and IBS).

    ## Version History
    * v0: initial release. Scenario versions count the changes of each distribution since
      (``train`` v3: draws inside the IBS's authority, start on the reference, 15 m limit).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(
        self,
        scenario: Any = "train",
        observation: str = "full",
        action_scale=DEFAULT_ACTION_SCALE,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        **task_kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is invalid; valid: None, "
                f"{', '.join(self.metadata['render_modes'])}"
            )
        self.task = TrackingTask(1, scenario, observation, action_scale,
                                 max_episode_steps=max_episode_steps, **task_kwargs)
        self.render_mode = render_mode
        self.action_scale = self.task.action_scale
        self.dt = self.task.dt
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.task.obs_dim,), np.float32)
        self._rows = np.zeros(1, dtype=np.int64)
        self._started = False
        self._renderer = None
        self._trail: list[np.ndarray] = []

    @property
    def scenario(self):
        return self.task.scenario

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.task.reset_rows(self._rows, [self.task.sample(self.np_random)])
        self._started = True
        if self.render_mode is not None:
            # The trail is recorded from the simulation, whether or not render() is called.
            self._trail = [self.task.loop.state[0, [S.X, S.Y, S.Z]].copy()]
        if self._renderer is not None:
            self._renderer.reset(self.task, 0)
        return self._obs(), self.task.info_row(0)

    def step(self, action):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step(): no episode is running")
        task = self.task
        task.step(action, single=True)
        if self.render_mode is not None:
            self._trail.append(task.loop.state[0, [S.X, S.Y, S.Z]].copy())
        if self.render_mode == "human":
            self.render()
        terminated, truncated = task.ended(0)
        return self._obs(), float(task.reward[0]), terminated, truncated, task.info_row(0)

    def _obs(self) -> np.ndarray:
        return self.task.obs[0].astype(np.float32)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from quad_env.envs.render import Renderer

            self._renderer = Renderer(self.render_mode)
            self._renderer.reset(self.task, 0)
        return self._renderer.draw(self.task, 0, np.array(self._trail))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
