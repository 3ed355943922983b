"""Independent computations the tests compare the product against, kept out of the
product (nothing in it calls them): an ideal force sensor for the crank, an angle wrapped
into [−π, π), a rotation matrix's rotation vector, and the world-frame wrench parser as
the controller's default frames take it."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ric_controller.law import ControlState, compute_torque
from ric_msgs_py import contract


def wrap_to_pi(angle: float) -> float:
    """Angle [rad] wrapped into [−π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """r = log(R) (3,) [rad], |r| ≤ π: the form of a target orientation in X_d."""
    R = np.asarray(R, dtype=float)
    assert R.shape == (3, 3) and np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) > 0
    return pin.log3(R)


def parse_wrench_cdr(data: bytes) -> tuple[int, np.ndarray]:
    """(stamp_ns, force (3,)) of a serialized WrenchStamped in the world frame, checked as
    the controller checks a wrench (``contract.parse_wrench_in_frame_cdr``)."""
    stamp, _, force = contract.parse_wrench_in_frame_cdr(data, contract.WORLD_ONLY)
    return stamp, force


def ideal_force(
    state, target, gains, model, task, crank_inertia: float, crank_friction: float = 0.0
) -> np.ndarray:
    """A delay-free ideal sensor: the force F (3,) [N], world frame, that the end-effector
    exerts on the crank handle at this very instant under the torque the law computes from
    that same F (a real sensor reports it only afterwards, and low-passed). The closed
    chain and the law are solved together, all linear in the unknowns θ̈ (m,), F_xy (2,)
    and the crank's acceleration α:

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
