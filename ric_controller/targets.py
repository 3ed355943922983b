"""The controller's targets: the trajectory X_d(t) the task tracks (the crank's turn of
eq. 19, a circle, a held pose, a move to a target pose) and the live targets that change
it, each checked: a target pose, a desired contact wrench F_d, a joint posture θ_d by joint
name. A bad one is refused, counted (``<topic>_<why>``) and the last good one kept. No ROS
here.

Tasks: ``polar`` (X = (φ, r), the crank's coordinates), ``position`` (X = p (3,) [m],
world frame), ``pose`` (X = (p, log R) (6,), world frame).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .model import RobotModel
from .trajectory import (
    CircleTrajectory,
    CrankTrajectory,
    Hold,
    PoseMove,
    QuinticPath,
    move_duration,
)

# |q| of a target orientation may differ from 1 by this much (it is normalised)
QUATERNION_TOLERANCE = 1e-3
# A target pose stamped further ahead of the last state than this is refused: a stamp of
# the wall clock on simulation time (or another epoch) would otherwise hold it for ever.
# Generous: a scenario sends its target at the start, stamped at its time.
TARGET_MAX_LEAD_NS = 600 * 1_000_000_000


class LiveTargets:
    """The target trajectory and the live targets of one controller.

    Args:
        model: the robot model.
        task: the task object (:func:`~ric_controller.core_params.make_task`).
        p: the controller's parameters (read here for the initial posture, the crank's
            radius, the task and the reach; each method takes the ones in use).
        q0: the initial posture (m,) [rad].
        world_frame: the frame name of a target given in world coordinates.
        rejected: counts a refused target (``add(kind, why)``).
    """

    def __init__(
        self, model: RobotModel, task, p: dict, q0: np.ndarray, world_frame: str, rejected
    ) -> None:
        self.model = model
        self.world_frame = world_frame
        self.rejected = rejected
        self.root_link = model.root_link
        self.task_kind = p["task"]
        self.radius = p["crank.radius"]
        terms0 = model.evaluate(q0, np.zeros(model.m))
        # X of the initial posture (l,); the polar task: its φ [rad] (None for the others)
        self.phi_initial: float | None = None
        if self.task_kind == "polar":
            self.phi_initial = task.coordinates(terms0.p, math.pi)[0]
            self.x_initial = np.array((self.phi_initial, self.radius))
        else:
            # the point (position), and log R (pose)
            self.x_initial = (
                terms0.p.copy()
                if self.task_kind == "position"
                else np.concatenate((terms0.p, pin.log3(terms0.R)))
            )
        self.trajectory = self.initial_trajectory(p, p["trajectory.start_s"])
        # the desired contact wrench F_d (6,) world frame (None: none)
        self.f_desired: np.ndarray | None = None
        # a target pose stamped ahead of the last state: (stamp_ns, position (3,), R (3, 3))
        self.pending_target: tuple[int, np.ndarray, np.ndarray] | None = None
        # the sphere a target pose must lie in: (centre (3,) [m], radius [m])
        self.reach = (model.base_point(), p["target.reach_radius"] or model.chain_length())

    # -- the trajectory ----------------------------------------------------------------
    def new_trajectory(self, p: dict, phi_0: float, t_start: float) -> CrankTrajectory:
        """A turn of the crank (eq. 19) from φ = ``phi_0`` [rad], starting at ``t_start`` [s]."""
        return CrankTrajectory(
            phi_0=phi_0,
            r_0=self.radius,
            t_f=p["trajectory.t_f"],
            turns=p["trajectory.turns"],
            t_start=t_start,
        )

    def _circle(
        self, p: dict, p_start: np.ndarray, centre: np.ndarray, t_start: float
    ) -> CircleTrajectory:
        rotation = None if self.task_kind == "position" else self.x_initial[3:]
        return CircleTrajectory(
            p_start,
            centre - p_start,
            p["circle.normal"],
            p["trajectory.t_f"],
            p["trajectory.turns"],
            t_start,
            rotation,
        )

    def initial_trajectory(self, p: dict, t_start: float):
        """The trajectory ``trajectory.kind`` names, from the initial posture, starting at
        ``t_start`` [s]: the crank's turn (eq. 19), the circle (:class:`CircleTrajectory`,
        centre the initial point + ``circle.centre_offset``), or the initial X held."""
        kind = p["trajectory.kind"]
        if kind == "crank":
            assert self.phi_initial is not None  # check_params: crank goes with polar
            return self.new_trajectory(p, self.phi_initial, t_start)
        if kind == "circle":
            p0 = self.x_initial[:3]
            return self._circle(p, p0, p0 + np.asarray(p["circle.centre_offset"]), t_start)
        return Hold(self.x_initial.copy())

    def start_turn(self, p: dict, now_ns: int) -> tuple[float, float]:
        """A new turn from the target at ``now_ns`` (the crank: from its φ; the circle: from
        its point, about the same centre); (that φ [rad] or 0.0, the time now [s]).
        ValueError for a trajectory that has no turn (hold, a move to a target pose)."""
        t = now_ns * 1e-9
        x_d, _, _ = self.trajectory.sample(t)
        if isinstance(self.trajectory, CrankTrajectory):
            self.trajectory = self.new_trajectory(p, float(x_d[0]), t)
            return float(x_d[0]), t
        if isinstance(self.trajectory, CircleTrajectory):
            self.trajectory = self._circle(p, x_d[:3], self.trajectory.centre, t)
            return 0.0, t
        raise ValueError(
            f"no turn to start: the target is held or moving to a target pose "
            f"(trajectory.kind {p['trajectory.kind']})"
        )

    def hold(self, x: np.ndarray) -> None:
        """X_d held at ``x`` (l,) from now on; a pending target dropped."""
        self.trajectory = Hold(x.copy())
        self.pending_target = None

    def restart(self, p: dict) -> None:
        """The simulation was reset: the initial trajectory again; a pending target (of the
        old run's time) dropped."""
        self.pending_target = None
        self.trajectory = self.initial_trajectory(p, p["trajectory.start_s"])

    def sample(self, p: dict, stamp: int):
        """X_d, Ẋ_d, Ẍ_d (l,) at the state time ``stamp`` [ns], a pending target's move
        started first when its stamp has come."""
        if self.pending_target is not None and stamp >= self.pending_target[0]:
            # a target stamped ahead: its move starts at its stamp
            at, position, R1 = self.pending_target
            self.pending_target = None
            self._move_to(p, position, R1, at * 1e-9)
        return self.trajectory.sample(stamp * 1e-9)

    def desired_wrench(self) -> np.ndarray | None:
        """F_d as the law takes it: the wrench (6,) for the pose task, the force (3,) for
        the others, world frame; None: none."""
        f_d = self.f_desired
        if f_d is not None and self.task_kind != "pose":
            return f_d[:3]
        return f_d

    # -- live targets ------------------------------------------------------------------
    def _refuse(self, topic: str, why: str, text: str) -> bool:
        self.rejected.add(f"{topic}_{why}", text)
        return False

    def _refuse_frame(self, topic: str, frame: str) -> bool:
        """A target given in a frame it may not be in (world or the root link only)."""
        return self._refuse(
            topic,
            "frame",
            f"frame {frame!r} is neither {self.world_frame!r} nor the root link {self.root_link!r}",
        )

    def target_pose(
        self, p: dict, frame: str, position, quaternion, stamp_ns: int, now_ns: int
    ) -> bool:
        """Move X_d to the pose ``position`` (3,) [m], ``quaternion`` (4,) (x, y, z, w) in
        ``frame`` (world, or the URDF's root link): a :class:`QuinticPath` (position
        task; the orientation is not used) or :class:`PoseMove` (pose task) from the
        X_d, Ẋ_d, Ẍ_d of its start (no jump), of ``target.duration_s`` or longer where
        ``target.max_linear_speed`` / ``target.max_angular_speed`` require it.

        ``stamp_ns`` (the message's header.stamp) says when the move starts: at or before
        ``now_ns`` (the last state answered; 0, unset, included) it starts at once, from
        that state's time; ahead of it the target is pending (:attr:`pending_target`) and
        its move starts at ``stamp_ns``, taken by the first state stamped at or after it
        (so a target sent early starts at the same state however late it came). A later
        target replaces a pending one. A bad target is refused (counted as
        ``target_pose_<why>``; False) and the last good one kept; ``future_stamp``: more
        than :data:`TARGET_MAX_LEAD_NS` ahead (a wall-clock stamp on simulation time)."""
        topic = "target_pose"
        position = np.asarray(position, dtype=float)
        quaternion = np.asarray(quaternion, dtype=float)
        if self.task_kind == "polar":
            return self._refuse(topic, "task", "the polar task takes no target pose")
        if (
            np.count_nonzero(np.isfinite(position)) != 3
            or np.count_nonzero(np.isfinite(quaternion)) != 4
        ):
            return self._refuse(topic, "non_finite", "position or orientation not finite")
        if frame not in (self.world_frame, self.root_link):
            return self._refuse_frame(topic, frame)
        norm = float(np.linalg.norm(quaternion))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            return self._refuse(
                topic,
                "quaternion",
                f"quaternion of norm {norm:.4g}, not 1 (within {QUATERNION_TOLERANCE:g})",
            )
        centre, radius = self.reach
        dist = float(np.linalg.norm(position - centre))
        if dist > radius:
            return self._refuse(
                topic,
                "reach",
                f"target {np.round(position, 4).tolist()} m "
                f"is {dist:.3f} m from the first joint, beyond the arm's "
                f"reach of {radius:.3f} m (target.reach_radius)",
            )
        if stamp_ns > now_ns + TARGET_MAX_LEAD_NS:
            return self._refuse(
                topic,
                "future_stamp",
                f"stamp {stamp_ns * 1e-9:.3f} s is "
                f"more than {TARGET_MAX_LEAD_NS * 1e-9:g} s ahead of the "
                f"last state ({now_ns * 1e-9:.3f} s)",
            )
        qx, qy, qz, qw = quaternion / norm
        R1 = pin.Quaternion(qw, qx, qy, qz).toRotationMatrix()
        if stamp_ns > now_ns:
            self.pending_target = (stamp_ns, position, R1)
            return True
        self.pending_target = None  # the newest target wins
        self._move_to(p, position, R1, now_ns * 1e-9)
        return True

    def _move_to(self, p: dict, position: np.ndarray, R1: np.ndarray, t: float) -> None:
        """X_d from the trajectory's X_d, Ẋ_d, Ẍ_d at ``t`` [s] to ``position`` (3,) [m]
        and ``R1`` (3, 3) (pose task), the move starting at ``t``."""
        x, v, a = self.trajectory.sample(t)
        T = move_duration(
            x[:3], v[:3], a[:3], position, p["target.duration_s"], p["target.max_linear_speed"]
        )
        if self.task_kind == "position":
            self.trajectory = QuinticPath.between(x, v, a, position, T, t)
            return
        R0 = pin.exp3(x[3:])
        T = max(
            T,
            move_duration(
                np.zeros(3), v[3:], a[3:], pin.log3(R1 @ R0.T), T, p["target.max_angular_speed"]
            ),
        )
        self.trajectory = PoseMove(x[:3], v[:3], a[:3], R0, v[3:], a[3:], position, R1, T, t)

    def target_wrench(self, frame: str, force, torque) -> bool:
        """The desired contact wrench F_d: ``force`` (3,) [N] and ``torque`` (3,) [Nm] in
        ``frame`` (world, or the URDF's root link), the wrench the end-effector is to exert
        on the environment; the target impedance then answers F_ext − F_d
        (:func:`~ric_controller.law.compute_torque`; the torque only with the pose task).
        Zero removes it. A bad one is refused (``target_wrench_<why>``)."""
        topic = "target_wrench"
        w = np.concatenate((np.asarray(force, dtype=float), np.asarray(torque, dtype=float)))
        if np.count_nonzero(np.isfinite(w)) != 6:
            return self._refuse(topic, "non_finite", "force or torque not finite")
        if frame not in (self.world_frame, self.root_link):
            return self._refuse_frame(topic, frame)
        self.f_desired = w if np.count_nonzero(w) else None
        return True

    def joint_posture(self, names, positions, q_d: np.ndarray) -> np.ndarray | None:
        """θ_d (m,) [rad]: ``q_d`` with the joints ``names`` at ``positions`` (the others
        keep theirs), or None for a bad message, refused (``joint_posture_<why>``: unknown
        or repeated names, a count of positions that is not the count of names, a value
        not finite or outside the joint's limits)."""
        topic, joints = "joint_posture", self.model.joint_names
        names, positions = list(names), np.asarray(positions, dtype=float)
        unknown = [n for n in names if n not in joints]
        if unknown or not names or len(set(names)) != len(names):
            self._refuse(topic, "names", f"names {names} must be distinct joints of {list(joints)}")
            return None
        if positions.shape != (len(names),):
            self._refuse(topic, "length", f"{positions.size} positions for {len(names)} names")
            return None
        if np.count_nonzero(np.isfinite(positions)) != len(names):
            self._refuse(topic, "non_finite", "a position is not finite")
            return None
        idx = [joints.index(n) for n in names]
        lo, hi = self.model.lower_limits[idx], self.model.upper_limits[idx]
        if np.count_nonzero((positions < lo) | (positions > hi)):
            self._refuse(
                topic,
                "limit",
                f"positions {positions.tolist()} outside the "
                f"joints' limits [{lo.tolist()}, {hi.tolist()}] rad",
            )
            return None
        q_d = q_d.copy()
        q_d[idx] = positions
        return q_d
