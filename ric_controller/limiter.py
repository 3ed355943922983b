"""The torque limiter: every command clamped to the torque limits, then moved at most
``max_torque_step`` from the last command, each counted when it acted. No ROS here.

The rate limit steps from the last command sent; a re-sent state (the same stamp as the
last one answered) is answered from the command before that one, as the first time, so it
gets the same bytes.
"""

from __future__ import annotations

import numpy as np


class TorqueLimiter:
    """The limits, the last command and the counts of what the limits changed.

    Args:
        limits: the torque limits (m,) [Nm]: a command is clamped to ±limits.
    """

    def __init__(self, limits: np.ndarray) -> None:
        self.limits = limits
        self.last_tau = np.zeros(limits.shape)  # the last command (m,) [Nm]
        self._tau_before = self.last_tau  # the command the last one was limited from
        self.clamped_torques = 0  # commands the clamp changed
        self.rate_limited_torques = 0  # commands the rate limit changed
        self.at_limit = False  # the last call changed the torque it was given (the guard)

    def limit(self, tau: np.ndarray, max_step: float, resent: bool) -> np.ndarray:
        """``tau`` (m,) [Nm] clamped to ±:attr:`limits`, then moved at most ``max_step``
        [Nm] (0: no rate limit) from :attr:`last_tau` (``resent``: the state was answered
        already, so from the command before it)."""
        # np.minimum/maximum: the same as np.clip here, without its wrapper's cost
        limits = self.limits
        limited = np.minimum(np.maximum(tau, -limits), limits)
        self.at_limit = bool(np.count_nonzero(limited != tau))
        if self.at_limit:
            self.clamped_torques += 1
        if max_step > 0:
            prev = self._tau_before if resent else self.last_tau
            self._tau_before = prev
            moved = prev + np.minimum(np.maximum(limited - prev, -max_step), max_step)
            if np.count_nonzero(moved != limited):
                self.rate_limited_torques += 1
                self.at_limit = True
            limited = moved
        return limited
