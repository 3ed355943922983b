"""The simulator's per-step work on plain values: a command in, the next state and its
wrench out. No ROS here.

:class:`SimCore` is what the ``ric_sim`` node does with each command it applies (the node
adds the topics, the validation of commands, the lockstep deadline and the realtime
schedule), and what ``ric run --transport inproc`` steps against the controller's core in
one process: both call the same methods, so both simulate the same arm, bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np

from .world import ArmWorld, WorldState


def clock_every(rate_hz: float, clock_rate_hz: float) -> int:
    """/clock goes out every this many steps (and whenever a state is re-sent)."""
    return max(1, int(round(rate_hz / clock_rate_hz)))


class SimCore:
    """The world, the index of its current step and what the steps applied.

    Args:
        world: the arm's world (initial posture, t = 0).
        rate_hz: control steps per simulated second; state k is stamped k * step_ns.
        substeps: physics steps per control step.
        delay_steps: an extra measurement delay d: the state published at step k
            (``state``) carries q, dq, effort and the wrench of step k − d (of step 0 while
            k < d); its disturbance is that of step k (what the world applies, not a
            measurement).
    """

    def __init__(
        self, world: ArmWorld, rate_hz: float, substeps: int, delay_steps: int = 0
    ) -> None:
        self.world = world
        self.substeps = substeps
        self.step_ns = int(round(1e9 / rate_hz))
        self.k = 0  # index of the current state; its stamp is k * step_ns
        self.clamped_commands = 0
        self.last_valid = np.zeros(world.m)  # the last command applied as an answer
        self.delay_steps = int(delay_steps)
        if self.delay_steps < 0:
            raise ValueError(f"delay_steps must be >= 0, got {delay_steps!r}")
        self.state = world.state()  # the state of step k as published (force: its wrench)
        self._delayed: deque[WorldState] | None = None
        if self.delay_steps:
            # the states of steps k - d .. k, oldest first
            self._delayed = deque(
                [self.state] * (self.delay_steps + 1), maxlen=self.delay_steps + 1
            )

    @property
    def stamp_ns(self) -> int:
        return self.k * self.step_ns

    def clamp(self, tau: np.ndarray) -> np.ndarray:
        """A command (m,) [Nm] within the effort limits (counted when it was not)."""
        clamped = self.world.clamp(tau)
        # np.count_nonzero, not .any() (ric_msgs_py.fastnp: cheaper on a few booleans)
        if np.count_nonzero(clamped != tau):
            self.clamped_commands += 1
        return clamped

    def advance(self, tau: np.ndarray) -> WorldState:
        """Apply ``tau`` (m,) [Nm] for one control step: the state of step k + 1."""
        self.state = self.world.step(tau, self.substeps)
        self.k += 1
        if self._delayed is not None:
            self.state = self._published(self.state)
        return self.state

    def _published(self, now: WorldState) -> WorldState:
        """With a delay: the state d steps before ``now``, with ``now``'s disturbance."""
        assert self._delayed is not None  # only called with a delay
        self._delayed.append(now)
        old = self._delayed[0]
        if old.disturbance is now.disturbance:
            return old
        return dataclasses.replace(old, disturbance=now.disturbance)

    def answer(self, tau: np.ndarray) -> WorldState:
        """Step with the command (clamped) that answered the current state."""
        self.last_valid = tau
        return self.advance(tau)

    def fallback(self, how: str) -> np.ndarray:
        """The torque of a step whose answer did not come: ``hold`` the last valid
        command, or ``zero``."""
        return self.last_valid if how == "hold" else np.zeros(self.world.m)

    def reset(self) -> WorldState:
        """Back to the initial posture at t = 0."""
        self.state = self.world.reset()
        self.k = 0
        if self._delayed is not None:
            self._delayed.extend([self.state] * (self.delay_steps + 1))
        self.last_valid = np.zeros(self.world.m)
        return self.state
