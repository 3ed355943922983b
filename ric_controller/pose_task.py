"""The 6-D pose task: end-effector position and orientation, l = 6.

Coordinates, all in the world (base) frame:

    X  = (p, x_rot)            dX = (p − p_d, e),    e = log(R R_dᵀ)
    Ẋ  = (v, ω) = J dq         J = (J_v; J_ω), the geometric Jacobian of the end-effector
    Ẍ  = J ddq + J̇ dq          J̇ dq = (classical linear acceleration, angular acceleration)
                               of the end-effector frame at ddq = 0

The orientation error e is the rotation vector of R R_dᵀ: the rotation, about an axis in
the world frame, that takes the desired orientation R_d onto the measured one R
(R = exp(e) R_d, |e| ≤ π). A target orientation is given to the law as the rotation vector
r_d = log(R_d) in the last three entries of X_d; the task then reports x_rot = r_d + e, so
that the law's X − X_d is exactly (p − p_d, e). The rotational rates are the angular
velocity ω and acceleration ω̇ (not derivatives of e): the target impedance the law imposes
is then

    M_e (Ẍ − Ẍ_d) + B_e (Ẋ − Ẋ_d) + K_e dX = −F_ext,

with Ẋ_d = (v_d, ω_d) and Ẍ_d = (a_d, ω̇_d); for small errors ė = ω − ω_d, and K_e's
rotational block is a torsional stiffness [Nm/rad] about the error axis.

Jacobian and drift: the exact rate of e is ė = J_l(e)⁻¹ (ω − exp(e) ω_d) (J_l the left
Jacobian of SO(3); = ω − ω_d + O(|e|)). The task uses the geometric rows instead: J_ω
(ω = J_ω dq) and J̇_ω dq (the angular acceleration at ddq = 0), so J and J̇ dq are
exactly the end-effector frame's Jacobian and classical acceleration in world axes
(Pinocchio's LOCAL_WORLD_ALIGNED) and Jᵀ F_ext is the joint torque of a wrench at the
end-effector point; the tests check them against finite differences of R(q).

F_ext is a wrench (F, τ) at the end-effector point in the world frame [N, Nm]: Jᵀ F_ext is
its joint torque. A three-entry force is a pure force (τ = 0).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .task import TaskTerms


def orientation_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """e = log(R R_dᵀ) (3,) [rad], world frame: R = exp(e) R_d."""
    return pin.log3(np.dot(R, R_d.T))


class PoseTask:
    """End-effector pose X = (p, x_rot) in the world frame; l = 6 (see module docstring)."""

    dim = 6
    labels = ("x", "y", "z", "rx", "ry", "rz")
    units = ("m", "m", "m", "rad", "rad", "rad")

    def terms(
        self,
        model_terms,
        dq: np.ndarray,
        x_d: np.ndarray | None = None,
        x_previous: np.ndarray | None = None,
        f_world: np.ndarray | None = None,
    ) -> TaskTerms:
        """Task terms from the model's terms at one state.

        Args:
            model_terms: :class:`~ric_controller.model.ModelTerms` (p, R, J6, dJ6_dq).
            dq: (m,) joint velocities.
            x_d: (6,) X_d: its last three entries r_d = log(R_d) give the target
                orientation; None: R_d = R (no orientation error).
            x_previous: unused (no branch to choose: e is taken from R_d directly).
            f_world: (3,) force or (6,) wrench at the end-effector, world frame.
        """
        t = model_terms
        J = t.J6  # (J; J_w), the model's one frame Jacobian (fresh at each evaluate)
        if x_d is None:
            r_d, e = pin.log3(t.R), np.zeros(3)
        else:
            r_d = np.asarray(x_d[3:6], dtype=float)
            e = orientation_error(t.R, pin.exp3(r_d))
        return TaskTerms(
            x=np.concatenate((t.p, r_d + e)),
            xdot=np.dot(J, dq),
            J=J,
            dJ_dq=t.dJ6_dq,
            f=None if f_world is None else self.force_to_task(t.p, f_world),
        )

    def force_to_task(self, p: np.ndarray, f_world: np.ndarray) -> np.ndarray:
        """The wrench (6,) of a world force (3,) or wrench (6,) at the end-effector."""
        f = np.zeros(6)
        f[: len(f_world)] = f_world
        return f

    def force_to_world(self, p: np.ndarray, f_task: np.ndarray) -> np.ndarray:
        """The world force (3,) of a task wrench (6,) (the force filter's output)."""
        return np.array(f_task[:3], dtype=float)
