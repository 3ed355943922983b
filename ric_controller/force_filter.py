"""The first-order low-pass on the measured force F_ext, in the world frame or in task
coordinates.

Why a choice of frame: the crank's constraint force turns with the crank. Filtered in the
world frame its direction lags by about ω τ_f, and once converted to task coordinates at
the current posture part of the large radial force reads as a tangential one. Filtered in
task coordinates (the force converted at each step's posture, then low-passed), the
radial and tangential parts keep apart. Either way the law gets a world-frame force.
"""

from __future__ import annotations

import math

import numpy as np

FRAMES = ("world", "task")


class ForceFilter:
    """Low-pass of time constant ``tau_f`` [s] on F_ext (3,) [N], world frame in and out.

    Args:
        task: the task (``PolarTask``, ``CartesianTask``) whose coordinates ``task`` mode
            filters in: ``force_to_task(p, f)`` and ``force_to_world(p, f_task)``.
    """

    def __init__(self, task) -> None:
        self.task = task
        self.world = np.zeros(3)  # the world-frame filter's state [N]
        self._task_f = None  # the task-coordinate filter's state (l,), None: not running

    def reset(self) -> None:
        self.world = np.zeros(3)
        self._task_f = None

    def update(
        self,
        force: np.ndarray,
        dt: float | None,
        tau_f: float,
        frame: str = "world",
        p: np.ndarray | None = None,
    ) -> np.ndarray:
        """Filter one sample and return the force (3,) the law takes, world frame.

        Args:
            force: (3,) measured force, world frame [N].
            dt: time since the previous sample [s]; None for the first sample after a
                start (the filter then keeps its state: it starts from zero).
            tau_f: time constant [s]; 0: no filter.
            frame: ``world`` or ``task``.
            p: (3,) end-effector position, world frame [m] (``task`` only): the posture
                at which the task coordinates of the force are taken.
        """
        a = 1.0 if tau_f <= 0 else (0.0 if dt is None else 1.0 - math.exp(-dt / tau_f))
        if tau_f <= 0:
            self.world = force.copy()
        elif dt is not None:
            self.world += (force - self.world) * a
        if frame == "world":
            self._task_f = None
            return self.world
        f_task = self.task.force_to_task(p, force)
        if self._task_f is None:  # started, or switched to from world: from where it is
            self._task_f = f_task.copy() if tau_f <= 0 else self.task.force_to_task(p, self.world)
        else:
            self._task_f += (f_task - self._task_f) * a
        out = self.world.copy()
        planar = self.task.force_to_world(p, self._task_f)
        out[: len(planar)] = planar
        return out
