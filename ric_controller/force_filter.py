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

from .law import ControlState, compute_torque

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


def ideal_force(
    state, target, gains, model, task, crank_inertia: float, crank_friction: float = 0.0
) -> np.ndarray:
    """A delay-free ideal sensor, for comparisons only: the force F (3,) [N], world frame,
    that the end-effector exerts on the crank handle at this very instant under the torque
    the law computes from that same F (a real sensor reports it only afterwards, and
    low-passed). The closed chain and the law are solved together, all linear in the
    unknowns θ̈ (m,), F_xy (2,) and the crank's acceleration α:

        M θ̈ + h = τ(F) − J_xyᵀ F           arm (τ(F) = τ(0) + ∂τ/∂F F, the law)
        I_c α = d × F − b_c ω               crank (d = p − c, ω its rate)
        J_xy θ̈ + J̇θ̇_xy = α ẑ × d − ω² d     the end-effector moves with the handle

    Args:
        state: :class:`~ric_controller.law.ControlState` (its f_ext is not used).
        target, gains, model, task: as for :func:`~ric_controller.law.compute_torque`;
            ``task`` a :class:`~ric_controller.task.PolarTask` (its centre is the crank's).
        crank_inertia: I_c [kg m²]; crank_friction: b_c [Nms/rad] (the simulator's).
    """
    q, dq = state.q, state.dq

    def tau(f):
        return compute_torque(ControlState(q, dq, f), target, gains, model, task).tau

    terms = model.evaluate(q, dq)
    m = model.m
    tau_0 = tau(np.zeros(3))
    dtau_df = np.column_stack([tau(e) - tau_0 for e in np.eye(3)[:2]])  # (m, 2): linear
    J_xy = terms.J[:2]
    d = terms.p[:2] - task.centre
    v = J_xy @ dq
    omega = (d[0] * v[1] - d[1] * v[0]) / (d @ d)
    A = np.zeros((m + 3, m + 3))  # unknowns: θ̈, F_x, F_y, α
    b = np.zeros(m + 3)
    A[:m, :m] = terms.M
    A[:m, m : m + 2] = J_xy.T - dtau_df
    b[:m] = tau_0 - terms.h
    A[m, m : m + 2] = (d[1], -d[0])  # −(d × F)
    A[m, m + 2] = crank_inertia
    b[m] = -crank_friction * omega
    A[m + 1 :, :m] = J_xy
    A[m + 1 :, m + 2] = (d[1], -d[0])  # −ẑ × d
    b[m + 1 :] = -omega * omega * d - terms.dJ_dq[:2]
    x = np.linalg.solve(A, b)
    return np.array([x[m], x[m + 1], 0.0])
