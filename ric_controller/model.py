"""Rigid-body model of a fixed-base arm, built from a URDF with Pinocchio.

The controller's model is independent of the simulator's engine (pybullet): both read the
same URDF, and the tests compare them.

Frames: every vector is in the world frame (the URDF root). The end-effector point is the
origin of the frame named ``ee_frame``.

The model takes the URDF as a path or as its text (what ``ric_msgs_py.robot.robot_text``
gives both nodes), and can be reduced to the controlled joints: every other movable joint
(a gripper's fingers) is locked where the simulator holds it (``locked_positions``, from
``ric_msgs_py.robot.held_positions``; else 0.0 clipped into its URDF limits).

Continuous joints: Pinocchio gives a continuous (unbounded revolute) joint two
configuration values (cos θ, sin θ) and one velocity. Every method here takes and gives
the joint angle θ (m,) as for a revolute joint; :meth:`RobotModel.configuration` turns
the angles into Pinocchio's configuration (nq,), and the limits of such a joint are
(−inf, inf).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

ERR_UNKNOWN_FRAME = "URDF {path!r} has no frame named {frame!r}; frames: {frames}"
ERR_FRICTION = "friction must be a finite, non-negative scalar or one value per joint ({m})"
ERR_UNKNOWN_JOINT = "URDF {path!r} has no movable joint {name!r}; movable: {movable}"
ERR_JOINT_ORDER = "the controlled joints must be named in the URDF's order {order}, got {given}"
ERR_NOT_REVOLUTE = (
    "URDF {path!r}: joint {name!r} is not a one-degree-of-freedom joint; "
    "the model supports revolute, continuous and prismatic joints only"
)


def configuration_of(model: pin.Model, angles: dict[str, float]) -> np.ndarray:
    """Pinocchio's configuration (nq,) of the full ``model`` with the joints named in
    ``angles`` {name: angle [rad] or position [m]} there, every other one-value joint at 0
    clipped into its limits and every continuous joint at its angle's (cos, sin)
    (angle 0 when not named)."""
    x = np.clip(np.zeros(model.nq), model.lowerPositionLimit, model.upperPositionLimit)
    for jid in range(1, model.njoints):
        j, name = model.joints[jid], model.names[jid]
        if j.nq == 1 and name in angles:
            x[j.idx_q] = angles[name]
        elif j.nq == 2 and j.nv == 1:
            th = angles.get(name, 0.0)
            x[j.idx_q : j.idx_q + 2] = np.cos(th), np.sin(th)
    return x


@dataclass(slots=True)
class ModelTerms:
    """Model quantities at one state (m joints).

    Attributes:
        M: (m, m) joint-space inertia matrix M(q), symmetric positive definite.
        Minv: (m, m) its inverse, from Pinocchio's O(m²) articulated-body algorithm.
        h: (m,) bias torque h(q, dq) = Coriolis/centrifugal + gravity + viscous friction.
        p: (3,) end-effector position, world frame [m].
        J: (3, m) linear Jacobian of the end-effector point, world frame: ṗ = J dq.
        dJ_dq: (3,) drift term J̇ dq, world frame: p̈ = J ddq + dJ_dq.
        R: (3, 3) end-effector orientation, world frame (columns: its axes).
        J_w: (3, m) angular Jacobian, world frame: ω = J_w dq.
        dJ_w_dq: (3,) angular drift, world frame: ω̇ = J_w ddq + dJ_w_dq.
        J6: (6, m) the frame Jacobian (J; J_w), of which J and J_w are views.
        dJ6_dq: (6,) the drift (dJ_dq; dJ_w_dq), of which those two are views.
    """

    M: np.ndarray
    Minv: np.ndarray
    h: np.ndarray
    p: np.ndarray
    J: np.ndarray
    dJ_dq: np.ndarray
    R: np.ndarray
    J_w: np.ndarray
    dJ_w_dq: np.ndarray
    J6: np.ndarray
    dJ6_dq: np.ndarray


class RobotModel:
    """Pinocchio model of a serial arm with viscous joint friction.

    Args:
        urdf_path: path of the URDF file, or the URDF's text (a string starting with ``<``).
        ee_frame: name of the end-effector frame (link or joint) in the URDF.
        friction: viscous friction coefficient [Nms/rad], a scalar for every joint or an
            (m,) array; it enters h as ``friction * dq``.
        gravity: (3,) gravity vector in the world frame [m/s²]; zero for drives that
            compensate gravity themselves (h then has no gravity term).
        controlled_joints: names of the joints the model keeps, in the URDF's order; None:
            every movable joint. The others are locked at ``locked_positions``
            ({name: position}), or where missing at 0.0 clipped into their limits.

    Attributes:
        urdf_path: the file's path, or "" when the text was given.
        urdf_text: the URDF's text.
        m: number of (controlled) joints; joint_names: their names (m,).
        effort_limits, lower_limits, upper_limits: (m,) from the URDF [Nm], [rad].
    """

    def __init__(
        self,
        urdf_path: str,
        ee_frame: str = "ee",
        friction: float | np.ndarray = 10.0,
        gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
        controlled_joints=None,
        locked_positions: dict | None = None,
    ) -> None:
        source = str(urdf_path)
        if source.lstrip().startswith("<"):
            self.urdf_path, self.urdf_text = "", source
            full = pin.buildModelFromXML(source)
        else:
            self.urdf_path = source
            with open(source) as f:
                self.urdf_text = f.read()
            full = pin.buildModelFromUrdf(source)
        self.model = self._reduced(full, controlled_joints, locked_positions or {})
        self.model.gravity.linear = np.asarray(gravity, dtype=float)
        self.data = self.model.createData()
        self._angles_of(self.model)
        if not self.model.existFrame(ee_frame):
            frames = [f.name for f in self.model.frames]
            raise ValueError(
                ERR_UNKNOWN_FRAME.format(path=self.urdf_path, frame=ee_frame, frames=frames)
            )
        self.ee_frame = ee_frame
        self._fid = self.model.getFrameId(ee_frame)
        self.m = self.model.nv
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self.effort_limits = np.array(self.model.effortLimit, dtype=float)
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        self.lower_limits = np.array(
            [lo[i] if c is None else -np.inf for i, c in zip(self._iq, self._cs)], dtype=float
        )
        self.upper_limits = np.array(
            [hi[i] if c is None else np.inf for i, c in zip(self._iq, self._cs)], dtype=float
        )
        # The URDF's links, by name: the frames a sensor may report a wrench in.
        self._link_ids = {
            f.name: i for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY
        }
        self.link_names = frozenset(self._link_ids)
        # the URDF's root link (the base): the frame of the world, as a URDF names it
        self.root_link = self.model.frames[1].name if self.model.nframes > 1 else "world"
        self.friction = self._check_friction(friction)
        self._has_friction = bool(np.count_nonzero(self.friction))
        self._zero = np.zeros(self.m)
        # Pinocchio >= 3 fills the whole of M and M⁻¹; older releases only the upper
        # triangle. Find out once instead of mirroring at every step.
        probe = self._raw_evaluate(np.linspace(0.1, 0.7, self.m), np.zeros(self.m))
        self._mirror = not (
            np.array_equal(probe.M, probe.M.T) and np.array_equal(probe.Minv, probe.Minv.T)
        )

    def _angles_of(self, model: pin.Model) -> None:
        """Where each joint's angle goes in Pinocchio's configuration: ``_iq`` (m,) its
        first index, ``_cs`` (m,) None for a one-value joint, True for a (cos, sin) one;
        ValueError naming a joint with more than one degree of freedom."""
        self._iq, self._cs = [], []
        for jid in range(1, model.njoints):
            j = model.joints[jid]
            if j.nv != 1 or j.nq not in (1, 2):
                raise ValueError(
                    ERR_NOT_REVOLUTE.format(path=self.urdf_path, name=model.names[jid])
                )
            self._iq.append(j.idx_q)
            self._cs.append(True if j.nq == 2 else None)
        self._plain = model.nq == model.nv
        cs = [k for k, c in enumerate(self._cs) if c]
        one = [k for k, c in enumerate(self._cs) if not c]
        self._cont = np.array(cs, dtype=int)
        self._cont_q = np.array([self._iq[k] for k in cs], dtype=int)
        self._one = np.array(one, dtype=int)
        self._one_q = np.array([self._iq[k] for k in one], dtype=int)
        self._nq = model.nq

    def configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration (nq,) of the joint angles ``q`` (m,) [rad]: ``q``
        itself without continuous joints, else each such joint's (cos θ, sin θ)."""
        if self._plain:
            return q
        x = np.empty(self._nq)
        x[self._one_q] = q[self._one]
        th = q[self._cont]
        x[self._cont_q] = np.cos(th)
        x[self._cont_q + 1] = np.sin(th)
        return x

    def _reduced(self, full: pin.Model, controlled_joints, locked_positions: dict) -> pin.Model:
        """``full`` with every movable joint not in ``controlled_joints`` locked at
        ``locked_positions`` or 0.0 clipped into its limits (None: ``full`` itself)."""
        if controlled_joints is None:
            return full
        names = list(full.names[1:])
        where = self.urdf_path or "(text)"
        for name in controlled_joints:
            if name not in names:
                raise ValueError(ERR_UNKNOWN_JOINT.format(path=where, name=name, movable=names))
        order = [n for n in names if n in controlled_joints]
        if order != list(controlled_joints):
            raise ValueError(ERR_JOINT_ORDER.format(order=order, given=list(controlled_joints)))
        locked = [full.getJointId(n) for n in names if n not in controlled_joints]
        if not locked:
            return full
        q_ref = pin.neutral(full)
        for jid in locked:
            i, nq = full.joints[jid].idx_q, full.joints[jid].nq
            name = full.names[jid]
            # where the simulator holds it; else 0 clipped into the limits
            if nq == 1:
                default = min(max(0.0, full.lowerPositionLimit[i]), full.upperPositionLimit[i])
                q_ref[i] = locked_positions.get(name, default)
            elif nq == 2:  # continuous: (cos, sin) of the angle
                th = locked_positions.get(name, 0.0)
                q_ref[i : i + 2] = np.cos(th), np.sin(th)
        return pin.buildReducedModel(full, locked, q_ref)

    def chain_length(self) -> float:
        """The length of the chain from the first joint's origin to the end-effector [m]:
        the sum of the distances between successive joint origins on the way, then to the
        end-effector frame. No point the end-effector reaches is farther from the first
        joint (the radius of the arm's reach sphere)."""
        model = self.model
        frame = model.frames[self._fid]
        length = float(np.linalg.norm(frame.placement.translation))
        jid = frame.parentJoint
        while jid > 1:
            length += float(np.linalg.norm(model.jointPlacements[jid].translation))
            jid = model.parents[jid]
        return length

    def base_point(self) -> np.ndarray:
        """The first joint's origin (3,), world frame [m] (fixed: its parent is the base)."""
        return np.array(self.model.jointPlacements[1].translation, dtype=float)

    def _check_friction(self, friction) -> np.ndarray:
        f = (
            np.broadcast_to(np.asarray(friction, dtype=float), (self.m,)).copy()
            if np.ndim(friction) == 0
            else np.asarray(friction, dtype=float)
        )
        if f.shape != (self.m,) or not np.all(np.isfinite(f)) or np.any(f < 0):
            raise ValueError(ERR_FRICTION.format(m=self.m))
        return f

    def evaluate(self, q: np.ndarray, dq: np.ndarray) -> ModelTerms:
        """Evaluate the model at joint positions ``q`` (m,) [rad] and velocities ``dq`` (m,).

        Returns fresh arrays (the caller may keep them).
        """
        t = self._raw_evaluate(q, dq)
        if self._mirror:
            t.M = np.triu(t.M) + np.triu(t.M, 1).T
            t.Minv = np.triu(t.Minv) + np.triu(t.Minv, 1).T
        return t

    def hold_terms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The joint-space inertia M(q) (m, m) [kg m²] and the gravity torque g(q) (m,)
        [Nm] (zero with the model's gravity left out) at ``q`` (m,): what the guard's
        hold needs, without the task's terms."""
        model, data = self.model, self.data
        M = pin.crba(model, data, q)
        if self._mirror:
            M = np.triu(M) + np.triu(M, 1).T
        return M.copy(), pin.computeGeneralizedGravity(model, data, q).copy()

    def _raw_evaluate(self, q: np.ndarray, dq: np.ndarray) -> ModelTerms:
        model, data, fid = self.model, self.data, self._fid
        q = self.configuration(q)
        # Forward kinematics with zero acceleration: the frame's classical acceleration
        # is then exactly the drift J̇ dq.
        pin.forwardKinematics(model, data, q, dq, self._zero)
        # the placement's 4x4 homogeneous matrix is one fresh array: p and R are views of
        # it (its translation and rotation properties are a conversion and a copy each)
        H = pin.updateFramePlacement(model, data, fid).homogeneous
        pin.computeJointJacobians(model, data)  # from the placements just computed
        # crba, computeMinverse, nonLinearEffects and getFrameJacobian return arrays of
        # their own; the acceleration's vector (linear, angular) is a view and is copied
        # once, its halves views of that copy.
        J6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        acc = pin.getFrameClassicalAcceleration(
            model, data, fid, pin.LOCAL_WORLD_ALIGNED
        ).vector.copy()
        M = pin.crba(model, data, q)
        Minv = pin.computeMinverse(model, data, q)
        h = pin.nonLinearEffects(model, data, q, dq)
        if self._has_friction:  # (adding a zero friction torque would change nothing)
            h = h + self.friction * dq
        return ModelTerms(
            M=M,
            Minv=Minv,
            h=h,
            p=H[:3, 3],
            J=J6[:3],
            dJ_dq=acc[:3],
            R=H[:3, :3],
            J_w=J6[3:],
            dJ_w_dq=acc[3:],
            J6=J6,
            dJ6_dq=acc,
        )

    def link_placement(self, q: np.ndarray, link: str) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), p (3,)): orientation and origin of the URDF link ``link`` in the world
        frame at joint positions ``q`` (m,) [rad]. A vector with coordinates v in the link's
        frame has world coordinates R v (a force measured in a sensor link, for instance).
        Returns fresh arrays; raises KeyError for a name that is no link of the URDF."""
        fid = self._link_ids[link]
        pin.forwardKinematics(self.model, self.data, self.configuration(q))
        placement = pin.updateFramePlacement(self.model, self.data, fid)
        return placement.rotation.copy(), placement.translation.copy()

    def joint_origins(self, q: np.ndarray) -> np.ndarray:
        """The origins (m, 3) of the joints' frames, world frame [m], in the model's order,
        at joint positions ``q`` (m,) [rad]. Returns a fresh array."""
        pin.forwardKinematics(self.model, self.data, self.configuration(q))
        return np.array([self.data.oMi[j].translation for j in range(1, self.model.njoints)])

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """End-effector position p (3,), world frame [m], at joint positions ``q`` (m,)."""
        pin.forwardKinematics(self.model, self.data, self.configuration(q))
        return pin.updateFramePlacement(self.model, self.data, self._fid).translation.copy()

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Joint torques (m,) for the motion (q, dq, ddq) in free space, friction included."""
        x = self.configuration(q)
        return pin.rnea(self.model, self.data, x, dq, ddq) + self.friction * dq
