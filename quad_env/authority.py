"""The IBS's control authority: can the base controller hold an episode at all?

A quasi-steady force balance over the episode's horizon (docs/model.md, "Authority"). To follow
the reference acceleration a_d(t) under the world-frame external force F_w(t) (wind and gusts,
the closed loop's own force model) the rotors must produce

    F(t) = m(t)·(a_d(t) + g e_z) − F_w(t)

with m(t) the true mass (payload changes included). The IBS can produce it only if its tilt
atan2(‖F_h‖, F_z) stays within the IBS tilt limit (the limit acts on the commanded force,
whose direction is the true one: a thrust-coefficient error scales its size only) and its norm
within the rotors' maximum thrust k_T·4bΩ_max² (k_T the true thrust scale).

Left out, and covered by the margins of :data:`TILT_MARGIN` and :data:`THRUST_MARGIN`: body
drag and rotor hub forces at the reference speeds (≤ 2 m/s), attitude-loop transients. A
reference step has no acceleration (the reference is a true step): steps are handled by the
termination rule instead (``Scenario.max_error``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_env import references
from quad_env.params import P_B, P_G, P_MASS, P_OMEGA_MAX, P_THRUST_SCALE
from quad_env.simulator import D_MASS_SCALE, D_MASS_TIME, EpisodeSpec, external_force

TILT_MARGIN = 0.8
"""Inside authority: required tilt ≤ 0.8 × the IBS tilt limit."""
THRUST_MARGIN = 0.8
"""Inside authority: required thrust ≤ 0.8 × the rotors' maximum thrust."""
MIN_ALTITUDE = 1.0
"""Inside authority: the reference never comes closer to the floor than this [m]."""
GRID_DT = 0.05
"""Time step of the horizon grid the balance is checked on [s]."""


@dataclass(frozen=True)
class Requirement:
    """What ``n`` episodes ask of the vehicle, worst case over their horizon; arrays ``(n,)``.

    Attributes:
        tilt: largest required tilt of the rotor force [rad] (> π/2 if it must point down).
        thrust: largest required rotor thrust [N].
        thrust_max: the rotors' maximum thrust [N] (true plant).
        min_altitude: lowest reference altitude [m].
    """

    tilt: np.ndarray
    thrust: np.ndarray
    thrust_max: np.ndarray
    min_altitude: np.ndarray

    def inside(self, max_tilt: float, tilt_margin: float = TILT_MARGIN,
               thrust_margin: float = THRUST_MARGIN,
               min_altitude: float = MIN_ALTITUDE) -> np.ndarray:
        """Episodes the IBS can hold with margin ``(n,)`` bool."""
        return ((self.tilt <= tilt_margin * max_tilt)
                & (self.thrust <= thrust_margin * self.thrust_max)
                & (self.min_altitude >= min_altitude))

    def beyond(self, max_tilt: float, min_altitude: float = MIN_ALTITUDE) -> np.ndarray:
        """Episodes that need more tilt or thrust than the IBS has (no margin) ``(n,)`` bool.

        The reference still keeps clear of the floor: only the disturbance is infeasible.
        """
        return (((self.tilt > max_tilt) | (self.thrust > self.thrust_max))
                & (self.min_altitude >= min_altitude))


def requirement(spec: EpisodeSpec, duration: float, grid_dt: float = GRID_DT) -> Requirement:
    """The force balance of every episode in ``spec`` over ``[0, duration]`` s."""
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r} is invalid; valid: finite > 0 s")
    t = np.arange(0.0, duration + 0.5 * grid_dt, grid_dt)
    n, steps = spec.n, t.size
    ref = references.evaluate(np.repeat(spec.ref, steps, axis=0), np.tile(t, n))
    ref = ref.reshape(n, steps, 3, 4)
    plant = spec.plant
    mass = plant[:, P_MASS, None] * np.where(t[None, :] >= spec.dist[:, D_MASS_TIME, None],
                                             spec.dist[:, D_MASS_SCALE, None], 1.0)
    force = mass[..., None] * ref[:, :, 2, :3]
    force[..., 2] += mass * plant[:, P_G, None]
    force -= external_force(spec.dist, t)
    horizontal = np.hypot(force[..., 0], force[..., 1])
    return Requirement(
        tilt=np.arctan2(horizontal, force[..., 2]).max(axis=1),
        thrust=np.linalg.norm(force, axis=-1).max(axis=1),
        thrust_max=4.0 * plant[:, P_B] * plant[:, P_THRUST_SCALE] * plant[:, P_OMEGA_MAX] ** 2,
        min_altitude=ref[:, :, 0, 2].min(axis=1),
    )
