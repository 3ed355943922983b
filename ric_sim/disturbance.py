"""The simulator's disturbance: a force pushing one link of the arm at its URDF origin, at
every physics step of a time window (``disturbance_*`` of
:class:`ric_sim.world_config.WorldConfig`). No ROS here."""

from __future__ import annotations

import numpy as np

from .bullet import bind, pybullet
from .world_config import WorldConfig, check

# Read-only zeros: the default of a state's wrench parts, shared (no allocation per step).
ZERO3 = np.zeros(3)
ZERO3.flags.writeable = False


class Disturbance:
    """``disturbance_force`` (3,) [N], world frame, on the link ``disturbance_link`` at its
    URDF origin, for the physics steps k with ``first`` <= k < ``end`` (``first``: the
    step of ``disturbance_start``, ``end - first``: the steps of ``disturbance_duration``).

    Args:
        client: the pybullet client id.
        body: the arm's body.
        link_index: {link name: index} of the arm's movable links.
        cfg: the world's parameters; ValueError (field ``disturbance_link``) when the link
            is none of ``link_index``.
    """

    def __init__(self, client: int, body: int, link_index: dict, cfg: WorldConfig) -> None:
        check(
            cfg.disturbance_link in link_index,
            "disturbance_link",
            f"the URDF has no movable link {cfg.disturbance_link!r}; links: {sorted(link_index)}",
        )
        self.body = body
        self.link = link_index[cfg.disturbance_link]
        self.force = np.asarray(cfg.disturbance_force, float)
        self.first = round(cfg.disturbance_start / cfg.time_step)
        self.end = self.first + round(cfg.disturbance_duration / cfg.time_step)
        self._push, self._link_state = bind(
            client, pybullet.applyExternalForce, pybullet.getLinkState
        )

    def force_at(self, step: int) -> np.ndarray:
        """The force (3,) [N], world frame, physics step ``step`` applies (zero outside)."""
        return self.force if self.first <= step < self.end else ZERO3

    def apply(self, step: int) -> None:
        """Push the link for physics step ``step`` if it is in the window. At the link's
        URDF origin: pybullet's link frame is its centre of mass; pybullet clears external
        forces after every step."""
        if self.first <= step < self.end:
            origin = self._link_state(self.body, self.link, computeForwardKinematics=True)[4]
            self._push(self.body, self.link, self.force.tolist(), origin, pybullet.WORLD_FRAME)
