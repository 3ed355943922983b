"""Task coordinates of the end-effector: polar crank coordinates or plain Cartesian.

Polar coordinates (the paper's section 4): X = (φ, r) about the crank centre c in the
horizontal plane, with d = p_xy − c, φ = atan2(d_y, d_x), r = |d|.

Every task maps the world-frame point quantities of :class:`~ric_controller.model.ModelTerms`
to task quantities: x (l,), its rate (l,), J (l, m), J̇ dq (l,). The law and the force
filter call every task (polar, position, :class:`~ric_controller.pose_task.PoseTask`) the
same way: ``terms(model_terms, dq, x_d, x_previous, f_world)``, ``force_to_task(p, f)``,
``force_to_world(p, f_task)``, with ``dim``, ``labels`` and ``units``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ERR_CENTRE = "crank centre must be two finite numbers (x, y) in metres, got {value!r}"
ERR_AT_CENTRE = (
    "end-effector is {dist:.3g} m from the crank centre: polar coordinates are undefined there"
)
ERR_CART_DIM = "Cartesian task dimension must be 2 (x, y) or 3 (x, y, z), got {dim!r}"

TWO_PI = 2.0 * math.pi


def unwrap_angle(raw: float, reference: float) -> float:
    """The angle equal to ``raw`` modulo 2π that lies nearest to ``reference`` [rad].

    Used with the previous value as reference, it makes φ continuous across ±π; used with
    the desired angle as reference, it takes the deviation dφ on the right branch.
    ``raw`` plus a whole number of turns, exactly: the reference picks the branch and
    nothing else, so the same ``raw`` gives the same bits whatever reference on that
    branch (a re-answered state, or the same run twice, computes the same φ).
    """
    return raw + TWO_PI * round((reference - raw) / TWO_PI)


@dataclass(slots=True)
class TaskTerms:
    """Task quantities at one state (l task coordinates, m joints).

    Attributes:
        x: (l,) task coordinates X.
        xdot: (l,) their rate Ẋ = J dq.
        J: (l, m) task Jacobian.
        dJ_dq: (l,) drift J̇ dq, so that Ẍ = J ddq + dJ_dq.
        f: (l,) a world force in task coordinates (Jᵀ f = J_xyᵀ F), when one was given.
    """

    x: np.ndarray
    xdot: np.ndarray
    J: np.ndarray
    dJ_dq: np.ndarray
    f: np.ndarray | None = None


def _polar_force(dx: float, dy: float, r: float, f_world) -> np.ndarray:
    """(d × F, d·F / r): the torque about the centre and the radial force of F at d."""
    fx, fy = float(f_world[0]), float(f_world[1])
    return np.array((dx * fy - dy * fx, (dx * fx + dy * fy) / r))


class PolarTask:
    """Crank task X = (φ, r) about ``centre`` (x, y) in the world frame; l = 2.

    φ [rad] is the crank angle of the end-effector, r [m] its distance from the centre.
    """

    dim = 2
    labels = ("phi", "r")
    units = ("rad", "m")

    def __init__(self, centre) -> None:
        c = np.asarray(centre, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(ERR_CENTRE.format(value=centre))
        self.centre = c
        self._cx, self._cy = float(c[0]), float(c[1])

    def coordinates(self, p: np.ndarray, phi_reference: float = 0.0) -> np.ndarray:
        """X = (φ, r) of the world point ``p`` (≥2,), φ on the branch nearest ``phi_reference``."""
        dx, dy = p[0] - self.centre[0], p[1] - self.centre[1]
        return np.array([unwrap_angle(math.atan2(dy, dx), phi_reference), math.hypot(dx, dy)])

    def evaluate(
        self,
        p,
        J_p,
        dJ_dq_p,
        dq,
        reference: np.ndarray | None = None,
        f_world: np.ndarray | None = None,
    ) -> TaskTerms:
        """Task terms from the world point terms.

        Args:
            p: (3,) end-effector position; J_p: (3, m) its Jacobian; dJ_dq_p: (3,) its drift.
            dq: (m,) joint velocities.
            reference: (2,) a task value whose φ selects the branch of φ, the one within π
                of it: the previous measured X for a φ continuous in time (what a crank
                does), or the desired X_d for a single state; None → (−π, π].
            f_world: (≥2,) a world force at the end-effector [N] to express in task
                coordinates as well (see :meth:`force_to_task`).
        """
        # Plain floats for the scalar work (numpy scalars cost several times more per
        # operation); numpy only for the (2, m) Jacobian, with np.dot (cheaper than @ here).
        px, py = p[:2].tolist()
        dx, dy = px - self._cx, py - self._cy
        r2 = dx * dx + dy * dy
        r = math.sqrt(r2)
        if r < 1e-9:
            raise ValueError(ERR_AT_CENTRE.format(dist=r))
        phi_ref = 0.0 if reference is None else float(reference[0])
        phi = unwrap_angle(math.atan2(dy, dx), phi_ref)
        # T = ∂(φ, r)/∂(x, y): rows (−d_y, d_x)/r² and (d_x, d_y)/r.
        J_xy = J_p[:2]
        J = np.dot(np.array(((-dy / r2, dx / r2), (dx / r, dy / r))), J_xy)
        vx, vy = np.dot(J_xy, dq).tolist()
        phi_dot = (dx * vy - dy * vx) / r2
        r_dot = (dx * vx + dy * vy) / r
        # Differentiating φ̇ r² = d×v and ṙ r = d·v once more (with ddq = 0):
        #   φ̈ = (d × a)/r² − 2 ṙ φ̇ / r,   r̈ = (d·a + |v|² − ṙ²)/r.
        ax, ay = dJ_dq_p[:2].tolist()
        drift = np.array(
            (
                (dx * ay - dy * ax) / r2 - 2.0 * r_dot * phi_dot / r,
                (dx * ax + dy * ay + vx * vx + vy * vy - r_dot * r_dot) / r,
            )
        )
        f = None if f_world is None else _polar_force(dx, dy, r, f_world)
        return TaskTerms(
            x=np.array((phi, r)), xdot=np.array((phi_dot, r_dot)), J=J, dJ_dq=drift, f=f
        )

    def terms(
        self,
        model_terms,
        dq: np.ndarray,
        x_d: np.ndarray | None = None,
        x_previous: np.ndarray | None = None,
        f_world: np.ndarray | None = None,
    ) -> TaskTerms:
        """The task terms at the state of ``model_terms``
        (:class:`~ric_controller.model.ModelTerms`) with joint velocities ``dq`` (m,): φ on
        the branch within π of ``x_previous`` (the previous measured X: a crank turns
        continuously), else of ``x_d`` (a single state), else (−π, π]; ``f_world`` (≥2,)
        a world force to express in task coordinates as well (:meth:`evaluate`)."""
        reference = x_d if x_previous is None else x_previous
        return self.evaluate(
            model_terms.p,
            model_terms.J,
            model_terms.dJ_dq,
            dq,
            reference=reference,
            f_world=f_world,
        )

    def force_to_task(self, p: np.ndarray, f_world: np.ndarray) -> np.ndarray:
        """Task force (torque about the centre [Nm], radial force [N]) equivalent to the
        world force ``f_world`` (≥2,) [N] at ``p``: Jᵀ F_task = J_xyᵀ F_xy."""
        dx, dy = float(p[0]) - self._cx, float(p[1]) - self._cy
        return _polar_force(dx, dy, math.hypot(dx, dy), f_world)

    def force_to_world(self, p: np.ndarray, f_task: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`force_to_task`: the planar world force (2,) [N]."""
        # plain floats: the force filter calls this at every step in task coordinates
        dx, dy = float(p[0]) - self._cx, float(p[1]) - self._cy
        r2 = dx * dx + dy * dy
        r = math.sqrt(r2)
        t, f_r = float(f_task[0]), float(f_task[1])
        # F_xy = T^T F_task
        return np.array((-dy / r2 * t + dx / r * f_r, dx / r2 * t + dy / r * f_r))


class CartesianTask:
    """Cartesian task X = p_xy (dim 2) or p (dim 3, the ``position`` task) in the world
    frame [m]; a world force is its own task force."""

    def __init__(self, dim: int = 2) -> None:
        if dim not in (2, 3):
            raise ValueError(ERR_CART_DIM.format(dim=dim))
        self.dim = dim
        self.labels = ("x", "y", "z")[:dim]
        self.units = ("m",) * dim

    def coordinates(self, p: np.ndarray, phi_reference: float = 0.0) -> np.ndarray:
        return np.array(p[: self.dim], dtype=float)

    def evaluate(self, p, J_p, dJ_dq_p, dq, reference=None, f_world=None) -> TaskTerms:
        J = J_p[: self.dim].copy()
        return TaskTerms(
            x=np.array(p[: self.dim], dtype=float),
            xdot=J @ dq,
            J=J,
            dJ_dq=np.array(dJ_dq_p[: self.dim], dtype=float),
            f=None if f_world is None else np.array(f_world[: self.dim], dtype=float),
        )

    def terms(self, model_terms, dq, x_d=None, x_previous=None, f_world=None) -> TaskTerms:
        """As :meth:`PolarTask.terms` (no branch to choose: ``x_d``, ``x_previous`` unused)."""
        t = model_terms
        return self.evaluate(t.p, t.J, t.dJ_dq, dq, f_world=f_world)

    def force_to_task(self, p: np.ndarray, f_world: np.ndarray) -> np.ndarray:
        return np.array(f_world[: self.dim], dtype=float)

    def force_to_world(self, p: np.ndarray, f_task: np.ndarray) -> np.ndarray:
        return np.array(f_task[: self.dim], dtype=float)
