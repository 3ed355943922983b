"""The controller's per-step work on plain values: one state (stamp, q, dq) and the
wrenches that came in, one effort command out. No ROS here.

:class:`ControllerCore` is what the ``ric_controller`` node computes for every state it
answers (the node adds the topics, validation of what arrives, parameters and
diagnostics), and what ``ric run --transport inproc`` steps against the simulator's world
in one process: both call the same methods, so both compute the same torques, bit for bit.

A step: pair the state with a wrench (:meth:`ControllerCore.paired_force`; the tool's
weight and the tared offset taken off in the sensor's frame), low-pass the
force, sample the target trajectory (the crank's turn of eq. 19, a circle, a held pose or a
move to a target pose), blend gains, θ_d and mode after a parameter change, take the
desired contact force F_d off the force, compute the torque
(:func:`~ric_controller.law.compute_torque`, eq. 3-7), then limit it (torque limits, then
the rate limit).

Tasks (parameter ``task``): ``polar`` (the paper's crank coordinates (φ, r), l = 2),
``position`` (the end-effector point, world frame, l = 3), ``pose`` (point and orientation,
l = 6, :mod:`~ric_controller.pose_task`). Live targets (:meth:`ControllerCore.target_pose`,
:meth:`~ControllerCore.target_wrench`, :meth:`~ControllerCore.joint_posture`) refuse a bad
one, counted in ``rejected`` as ``target_pose_<why>`` etc., and keep the last good one.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .force_filter import ForceFilter
from .ft_sensor import Tare, tool_wrench
from .guard import Guard, task_axes
from .law import ControlState, Gains, Target, TorqueParts, compute_torque
from .model import RobotModel
from .pose_task import PoseTask
from .task import CartesianTask, PolarTask
from .trajectory import (
    CircleTrajectory,
    CrankTrajectory,
    Hold,
    PoseMove,
    QuinticPath,
    move_duration,
)

# Wrenches kept for pairing with states: a sensor at 4x the state rate over the steps of a
# controller that fell behind.
WRENCH_BUFFER = 64
GAIN_PARAMS = ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des", "weight")
TORQUE_PARTS = ("tau", "tau_effector", "tau_comp", "tau_joint")
TASKS = ("polar", "position", "pose")
TRAJECTORIES = ("crank", "circle", "hold")
# The target impedance's defaults per task (diagonals per task coordinate). polar: the
# paper's. position: 2 kg, 800 N/m, critically damped (80 Ns/m; 20 rad/s); pose: that and,
# per rotation axis, 0.05 kg m², 30 Nm/rad, critically damped (2.45 Nms/rad; 24.5 rad/s).
TASK_GAINS = {
    "polar": {"M_e": [2.25e-3, 0.1], "B_e": [0.45, 2.0], "K_e": [22.5, 10.0]},
    "position": {"M_e": [2.0] * 3, "B_e": [80.0] * 3, "K_e": [800.0] * 3},
    "pose": {
        "M_e": [2.0] * 3 + [0.05] * 3,
        "B_e": [80.0] * 3 + [2.45] * 3,
        "K_e": [800.0] * 3 + [30.0] * 3,
    },
}
TASK_DIM = {"polar": 2, "position": 3, "pose": 6}
# |q| of a target orientation may differ from 1 by this much (it is normalised)
QUATERNION_TOLERANCE = 1e-3
# A target pose stamped further ahead of the last state than this is refused: a stamp of
# the wall clock on simulation time (or another epoch) would otherwise hold it for ever.
# Generous: a scenario sends its target at the start, stamped at its time.
TARGET_MAX_LEAD_NS = 600 * 1_000_000_000
ERR_GAIN_LENGTH = "needs {l} values (one per coordinate of the {task} task: {labels}), got {n}"
ERR_TRAJECTORY = (
    "{kind!r} does not go with task {task!r} (crank: polar; circle, hold: position or pose)"
)
ERR_USE_TORQUE = (
    "ft.use_torque needs task 'pose': a {task!r} task has no rotation to answer a moment with"
)
# l >= m: J (l x m) has no null space, so the joint impedance has nowhere to act: ric's
# projector (eq. 16) and the consistent one are zero in exact arithmetic, and what the
# damped inverses leave of them only disturbs the task.
ERR_NO_NULL_SPACE = (
    "{mode} needs a null space: the {task} task has l = {l} coordinates and the arm m = {m} "
    "controlled joints, so no joint motion leaves the task alone and the joint impedance "
    "has nowhere to act; use mode conventional, a task of fewer coordinates (position), "
    "or control more joints"
)


def task_gain(p: dict, name: str) -> list:
    """``M_e``, ``B_e`` or ``K_e`` of ``p``, or the task's default when it is []."""
    return p[name] or TASK_GAINS[p["task"]][name]


def gains_from(p: dict) -> Gains:
    """The law's gains from the parameters ``p`` (diagonals; ValueError if not valid)."""
    return Gains.from_diagonals(
        task_gain(p, "M_e"),
        task_gain(p, "B_e"),
        task_gain(p, "K_e"),
        p["M_j_des"],
        p["B_j_des"],
        p["K_j_des"],
        p["weight"],
        mode=p["mode"],
        damping=p["singularity_damping"],
    )


def make_task(model: RobotModel, p: dict):
    """The task ``p["task"]`` names: PolarTask about the crank centre, CartesianTask(3) or
    PoseTask."""
    kind = p["task"]
    if kind == "polar":
        return PolarTask(crank_centre(model, p))
    return CartesianTask(3) if kind == "position" else PoseTask()


def check_params(specs: dict, p: dict) -> list[tuple[str, str]]:
    """Every (parameter, reason) that makes ``p`` unusable, ``specs`` {name: ParamSpec}
    being the controller's own; ``gains`` stands for a reason that concerns the gains
    together (its text names the matrix)."""
    errors = [(name, reason) for name, spec in specs.items() if (reason := spec.check(p[name]))]
    if errors:
        return errors
    task, l = p["task"], TASK_DIM[p["task"]]
    for name in ("M_e", "B_e", "K_e"):
        if p[name] and len(p[name]) != l:
            errors.append(
                (
                    name,
                    ERR_GAIN_LENGTH.format(
                        l=l, task=task, labels=", ".join(TASK_LABELS[task]), n=len(p[name])
                    ),
                )
            )
    m = len(p["weight"])
    if p["mode"] in ("ric", "consistent") and l >= m:
        errors.append(("mode", ERR_NO_NULL_SPACE.format(mode=p["mode"], task=task, l=l, m=m)))
    if p.get("ft.use_torque") and task != "pose":
        errors.append(("ft.use_torque", ERR_USE_TORQUE.format(task=task)))
    kind = p["trajectory.kind"]
    if (kind == "crank") != (task == "polar"):
        errors.append(("trajectory.kind", ERR_TRAJECTORY.format(kind=kind, task=task)))
    elif kind == "circle":
        try:
            CircleTrajectory(np.zeros(3), p["circle.centre_offset"], p["circle.normal"])
        except ValueError as exc:
            name = "circle.normal" if "circle.normal must" in str(exc) else "circle.centre_offset"
            errors.append((name, str(exc)))
    if not errors:
        try:
            gains_from(p)
        except ValueError as exc:
            errors += [("gains", e) for e in str(exc).split("; ")]
    return errors


TASK_LABELS = {"polar": PolarTask.labels, "position": ("x", "y", "z"), "pose": PoseTask.labels}


def crank_centre(model: RobotModel, p: dict) -> np.ndarray:
    """The crank centre (2,) [m], world frame: ``crank.centre``, or when unset the initial
    end-effector position + (radius, 0), so the end-effector starts at crank angle π."""
    if p["crank.centre"]:
        return np.array(p["crank.centre"])
    q0 = np.deg2rad(p["initial_joint_angles_deg"])
    p0 = model.evaluate(q0, np.zeros(model.m)).p
    return p0[:2] + np.array([p["crank.radius"], 0.0])


def computed_defaults(model: RobotModel, p: dict) -> dict:
    """The values of the parameters whose default is computed at start."""
    return {
        "crank.centre": crank_centre(model, p),
        "q_d_deg": p["initial_joint_angles_deg"],
        "torque_limits": model.effort_limits,
        **{name: task_gain(p, name) for name in ("M_e", "B_e", "K_e")},
    }


@dataclass
class Blend:
    """A first-order transition from ``old`` gains/mode and ``old_q_d`` to the live target."""

    old: Gains
    old_q_d: np.ndarray
    started_ns: int


@dataclass
class Step:
    """What one step computed: the command ``tau`` (m,) [Nm] after the limits, the law's
    ``parts`` (before them) and the ``target`` it tracked; ``force``: (3,) [N], world
    frame, the filtered force the law took; ``moment`` (3,) [Nm], world frame, about the
    end-effector point: the filtered moment it took (zero without ``ft.use_torque``)."""

    tau: np.ndarray
    parts: TorqueParts
    target: Target
    force: np.ndarray
    moment: np.ndarray


class _Quiet:
    def __getattr__(self, name):
        return lambda *args, **kwargs: None


class ControllerCore:
    """The controller's state between steps and the step itself (module docstring).

    Args:
        model: the robot model.
        params: every parameter of the controller, shared ones included, checked
            (:func:`check_params`) and with the computed defaults filled in
            (:func:`computed_defaults`). Read at each step (the dict may be replaced
            through :meth:`apply`).
        world_frame: the frame name of a wrench given in world coordinates.
        log: where warnings go (``warning``/``error`` with ``throttle_duration_sec``, as a
            ROS logger takes them); None: nowhere.
        rejected: counts a step the law refused (``add(kind, why)``); None: not counted.
    """

    def __init__(
        self, model: RobotModel, params: dict, world_frame: str = "world", log=None, rejected=None
    ) -> None:
        self.model = model
        self.params = params
        self.world_frame = world_frame
        self.log = log or _Quiet()
        self.rejected = rejected if rejected is not None else _Quiet()
        m = model.m
        self.q0 = np.deg2rad(params["initial_joint_angles_deg"])
        self.radius = params["crank.radius"]
        self.task_kind = params["task"]
        self.task = make_task(model, params)
        terms0 = model.evaluate(self.q0, np.zeros(m))
        if self.task_kind == "polar":
            self.phi_initial = self.task.coordinates(terms0.p, math.pi)[0]
            self.x_initial = np.array((self.phi_initial, self.radius))
        else:
            # X of the initial posture: the point (position), and log R (pose)
            self.x_initial = (
                terms0.p.copy()
                if self.task_kind == "position"
                else np.concatenate((terms0.p, pin.log3(terms0.R)))
            )
        self.gains = gains_from(params)  # live target
        self.q_d = self._q_d_from(params)
        self.blend: Blend | None = None
        self.limits = self._limits_from(params)
        # θ̇_d = θ̈_d = 0 of every step's target: one read-only zero vector, not two new ones
        self._zero_m = np.zeros(m)
        self._zero_m.flags.writeable = False
        self.trajectory = self.initial_trajectory(params["trajectory.start_s"])
        self.x_previous = self._x_start()
        # live targets: the desired contact wrench F_d (6,) world frame (None: none), the
        # reach sphere a target pose must lie in (centre, radius)
        self.f_desired: np.ndarray | None = None
        # a target pose stamped ahead of the last state: (stamp_ns, position (3,), R (3, 3))
        self.pending_target: tuple[int, np.ndarray, np.ndarray] | None = None
        self.reach = (model.base_point(), params["target.reach_radius"] or model.chain_length())
        self.root_link = model.root_link
        self.non_finite_torques = 0
        self.clamped_torques = 0
        self.rate_limited_torques = 0
        self.force_fallback_steps = 0
        self.last_tau = np.zeros(m)
        self._tau_before = self.last_tau
        self.last_t_ns: int | None = None
        # (stamp_ns, frame, force (3,) and torque (3,) in that frame, or None for a refused
        # one), in the order they came; and the stamp of the last one that came
        self.wrenches: deque[tuple[int, str, np.ndarray | None, np.ndarray | None]] = deque(
            maxlen=WRENCH_BUFFER
        )
        self.wrench_last_ns = -1
        self.wrench_synced = True  # the last step found the wrench of its own stamp
        self.force_filter = ForceFilter(self.task)
        self.f_filtered = self.force_filter.world  # the force the law took, world frame
        # ft.use_torque: the measured moment about the end-effector point (3,) [Nm], world
        # frame, and its low-pass (the moment the law took); zero without
        self.moment = np.zeros(3)
        self.m_filtered = np.zeros(3)
        # F/T sensor: the offset ~/tare found (sensor frame), the window being collected
        # (end stamp) and how the last window ended (ok, message)
        self.tare = Tare()  # its offset (6,): force and torque, sensor frame
        self.tare_until_ns: int | None = None
        self.tare_result: tuple[bool, str] | None = None
        self.tared = False  # a ~/tare has succeeded (ft.wait_for_tare: the force loop closes)
        # the guard (ric_controller.guard), and what ~/recover judges from: the last
        # state's dq, dX and the law's torque there
        self.guard = Guard(*task_axes(self.task_kind), m)
        self._last_dq: np.ndarray | None = None
        self._last_dx: np.ndarray | None = None
        self._last_tau_law: np.ndarray | None = None
        self._at_limit = False  # the last _limited changed the torque it was given

    # -- parameters --------------------------------------------------------------------
    def _q_d_from(self, p: dict) -> np.ndarray:
        return np.deg2rad(p["q_d_deg"]) if p["q_d_deg"] else self.q0.copy()

    def _limits_from(self, p: dict) -> np.ndarray:
        return (
            np.array(p["torque_limits"], float)
            if p["torque_limits"]
            else self.model.effort_limits.copy()
        )

    def prepare(self, new_params: dict, changed: set) -> tuple:
        """What :meth:`apply` needs for accepted parameters ``new_params`` of which
        ``changed`` changed, built outside the control path's lock."""
        law_changed = bool(changed & {*GAIN_PARAMS, "mode", "singularity_damping", "q_d_deg"})
        gains = gains_from(new_params) if law_changed else None
        # θ_d only when q_d_deg changed: one ~/joint_posture set stays otherwise
        q_d = self._q_d_from(new_params) if "q_d_deg" in changed else None
        limits = self._limits_from(new_params) if "torque_limits" in changed else None
        return new_params, gains, q_d, limits

    def apply(self, prepared: tuple) -> None:
        """Take prepared parameters: the law blends toward new gains, mode and θ_d."""
        new_params, gains, q_d, limits = prepared
        if gains is not None:
            now = self.last_t_ns or 0
            # Start from where the law is now (possibly mid-way through a blend).
            self.blend = Blend(
                old=self.blended_gains(now), old_q_d=self.blended_q_d(now), started_ns=now
            )
            self.gains = gains
            if q_d is not None:
                self.q_d = q_d
        if limits is not None:
            self.limits = limits
        self.params = new_params

    # -- blending ----------------------------------------------------------------------
    def alpha(self, t_ns: int) -> float:
        """Blend weight of the new values, 0 → 1 (first order, rate independent)."""
        if self.blend is None:
            return 1.0
        tau = self.params["gain_blend_tau_s"]
        if tau <= 0:
            return 1.0
        a = 1.0 - math.exp(-max(0, t_ns - self.blend.started_ns) * 1e-9 / tau)
        return 1.0 if a > 0.9999 else a

    def blended_gains(self, t_ns: int) -> Gains:
        a = self.alpha(t_ns)
        if a >= 1.0 or self.blend is None:
            return self.gains
        old, new = self.blend.old, self.gains
        return Gains.trusted(  # convex combinations of valid gains are valid
            **{k: (1 - a) * getattr(old, k) + a * getattr(new, k) for k in GAIN_PARAMS},
            mode=new.mode,
            damping=(1 - a) * old.damping + a * new.damping,
        )

    def blended_q_d(self, t_ns: int) -> np.ndarray:
        a = self.alpha(t_ns)
        if a >= 1.0 or self.blend is None:
            return self.q_d
        return (1 - a) * self.blend.old_q_d + a * self.q_d

    # -- trajectory --------------------------------------------------------------------
    def new_trajectory(self, phi_0: float, t_start: float) -> CrankTrajectory:
        return CrankTrajectory(
            phi_0=phi_0,
            r_0=self.radius,
            t_f=self.params["trajectory.t_f"],
            turns=self.params["trajectory.turns"],
            t_start=t_start,
        )

    def _circle(self, p_start: np.ndarray, centre: np.ndarray, t_start: float) -> CircleTrajectory:
        p = self.params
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

    def initial_trajectory(self, t_start: float):
        """The trajectory ``trajectory.kind`` names, from the initial posture, starting at
        ``t_start`` [s]: the crank's turn (eq. 19), the circle (:class:`CircleTrajectory`,
        centre the initial point + ``circle.centre_offset``), or the initial X held."""
        kind = self.params["trajectory.kind"]
        if kind == "crank":
            return self.new_trajectory(self.phi_initial, t_start)
        if kind == "circle":
            p0 = self.x_initial[:3]
            return self._circle(p0, p0 + np.asarray(self.params["circle.centre_offset"]), t_start)
        return Hold(self.x_initial.copy())

    def start_turn(self) -> tuple[float, float]:
        """A new turn from the target now (the crank: from its φ; the circle: from its
        point, about the same centre); (that φ [rad] or 0.0, the time now [s]). ValueError
        for a trajectory that has no turn (hold, a move to a target pose)."""
        t = (self.last_t_ns or 0) * 1e-9
        x_d, _, _ = self.trajectory.sample(t)
        if isinstance(self.trajectory, CrankTrajectory):
            self.trajectory = self.new_trajectory(float(x_d[0]), t)
            return float(x_d[0]), t
        if isinstance(self.trajectory, CircleTrajectory):
            self.trajectory = self._circle(x_d[:3], self.trajectory.centre, t)
            return 0.0, t
        raise ValueError(
            f"no turn to start: the target is held or moving to a target pose "
            f"(trajectory.kind {self.params['trajectory.kind']})"
        )

    def _x_start(self) -> np.ndarray:
        """The measured X the first step continues from: the initial posture's."""
        return self.x_initial.copy()

    def restart(self, stamp: int) -> None:
        """Simulation time went back to ``stamp`` (the simulator was reset): start over."""
        self.force_filter.reset()
        self.f_filtered = self.force_filter.world
        self.m_filtered = np.zeros(3)
        if self.tare.collecting:
            self.tare.abandon()
            self.tare_result = (False, "the simulation was reset during the tare window")
        self.last_t_ns = None
        # the old run's wrenches go; one of the new run that came already stays
        keep = [
            w
            for w in self.wrenches
            if w[0] <= stamp + round(self.params["wrench_tolerance_s"] * 1e9)
        ]
        self.wrenches.clear()
        self.wrenches.extend(keep)
        self.wrench_last_ns = keep[-1][0] if keep else -1
        self.blend = None
        self.last_tau = np.zeros(self.model.m)
        self.guard.reset()  # its signals start over; a trip stays latched until ~/recover
        self.pending_target = None  # the old run's time
        self.trajectory = self.initial_trajectory(self.params["trajectory.start_s"])
        self.x_previous = self._x_start()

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

    def target_pose(self, frame: str, position, quaternion, stamp_ns: int = 0) -> bool:
        """Move X_d to the pose ``position`` (3,) [m], ``quaternion`` (4,) (x, y, z, w) in
        ``frame`` (world, or the URDF's root link): a :class:`QuinticPath` (position
        task; the orientation is not used) or :class:`PoseMove` (pose task) from the
        X_d, Ẋ_d, Ẍ_d of its start (no jump), of ``target.duration_s`` or longer where
        ``target.max_linear_speed`` / ``target.max_angular_speed`` require it.

        ``stamp_ns`` (the message's header.stamp) says when the move starts: at or before
        the last state answered (0, unset, included) it starts at once, from that state's
        time; ahead of it the target is pending (:attr:`pending_target`) and its move
        starts at ``stamp_ns``, taken by the first state stamped at or after it (so a
        target sent early starts at the same state however late it came). A later target
        replaces a pending one. A bad target is refused (counted as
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
        now = self.last_t_ns or 0
        if stamp_ns > now + TARGET_MAX_LEAD_NS:
            return self._refuse(
                topic,
                "future_stamp",
                f"stamp {stamp_ns * 1e-9:.3f} s is "
                f"more than {TARGET_MAX_LEAD_NS * 1e-9:g} s ahead of the "
                f"last state ({now * 1e-9:.3f} s)",
            )
        qx, qy, qz, qw = quaternion / norm
        R1 = pin.Quaternion(qw, qx, qy, qz).toRotationMatrix()
        if stamp_ns > now:
            self.pending_target = (stamp_ns, position, R1)
            return True
        self.pending_target = None  # the newest target wins
        self._move_to(position, R1, now * 1e-9)
        return True

    def _move_to(self, position: np.ndarray, R1: np.ndarray, t: float) -> None:
        """X_d from the trajectory's X_d, Ẋ_d, Ẍ_d at ``t`` [s] to ``position`` (3,) [m]
        and ``R1`` (3, 3) (pose task), the move starting at ``t``."""
        p = self.params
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

    def joint_posture(self, names, positions) -> bool:
        """θ_d [rad] of the joints ``names`` (the others keep theirs), reached through the
        first-order blend of a θ_d change (``gain_blend_tau_s``). A bad message is refused
        (``joint_posture_<why>``: unknown or repeated names, a count of positions that is
        not the count of names, a value not finite or outside the joint's limits)."""
        topic, joints = "joint_posture", self.model.joint_names
        names, positions = list(names), np.asarray(positions, dtype=float)
        unknown = [n for n in names if n not in joints]
        if unknown or not names or len(set(names)) != len(names):
            return self._refuse(
                topic, "names", f"names {names} must be distinct joints of {list(joints)}"
            )
        if positions.shape != (len(names),):
            return self._refuse(
                topic, "length", f"{positions.size} positions for {len(names)} names"
            )
        if np.count_nonzero(np.isfinite(positions)) != len(names):
            return self._refuse(topic, "non_finite", "a position is not finite")
        idx = [joints.index(n) for n in names]
        lo, hi = self.model.lower_limits[idx], self.model.upper_limits[idx]
        if np.count_nonzero((positions < lo) | (positions > hi)):
            return self._refuse(
                topic,
                "limit",
                f"positions {positions.tolist()} outside the "
                f"joints' limits [{lo.tolist()}, {hi.tolist()}] rad",
            )
        q_d = self.q_d.copy()
        q_d[idx] = positions
        now = self.last_t_ns or 0
        self.blend = Blend(
            old=self.blended_gains(now), old_q_d=self.blended_q_d(now), started_ns=now
        )
        self.q_d = q_d
        return True

    # -- wrenches ----------------------------------------------------------------------
    def add_wrench(
        self,
        stamp: int,
        frame: str | None,
        force: np.ndarray | None,
        torque: np.ndarray | None = None,
    ) -> None:
        """A wrench that came, in the order they come: its force (3,) [N] and torque (3,)
        [Nm, about the frame's origin] in ``frame`` (None: no torque known, zero), or
        ``force`` None for a refused measurement at ``stamp`` (pairs as no usable one)."""
        # "": no frame (a refused one)
        self.wrenches.append((stamp, frame or "", force, torque))
        self.wrench_last_ns = stamp

    def begin_tare(self) -> None:
        """Collect the readings of the next ``ft.tare_window_s`` of states (from the next
        one on); ``tare_result`` says how it ended."""
        offset = self.tare.offset  # kept until the new window ends
        self.tare = Tare(self.params["ft.tare_max_joint_speed"], self.params["ft.tare_max_force"])
        self.tare.offset = offset
        self.tare.begin()
        self.tare_until_ns = None
        self.tare_result = None

    def _tare_sample(
        self, stamp: int, reading: np.ndarray, dq: np.ndarray, tool: np.ndarray
    ) -> None:
        """One reading (6,) [N, Nm], sensor frame, of the window being collected."""
        if self.tare_until_ns is None:
            self.tare_until_ns = stamp + round(self.params["ft.tare_window_s"] * 1e9)
        reason = self.tare.add(reading, dq, tool)
        if reason is not None:
            self.tare_result = (False, reason)
        elif stamp >= self.tare_until_ns:
            n = self.tare.count
            offset = self.tare.finish()
            self.tared = True
            self.tare_result = (
                True,
                f"offset {np.round(offset[:3], 4).tolist()} N and "
                f"{np.round(offset[3:], 4).tolist()} Nm (sensor frame), the mean of {n} readings",
            )

    def paired_force(self, stamp: int, q: np.ndarray, dq: np.ndarray | None = None) -> np.ndarray:
        """The measured force (3,) [N], world frame, for the state at ``stamp`` with joint
        positions ``q`` (and velocities ``dq``, for a tare window): the newest wrench
        stamped within [stamp − max_wrench_age_s, stamp + wrench_tolerance_s], less the
        tool's weight (``tool.mass`` at ``tool.com``) and the tared offset, both in the
        sensor's frame, turned from that frame into the world frame at ``q``.
        None qualifies, or it was refused: zero force, counted (``force_fallback_steps``)
        (and a tare window being collected is abandoned).

        With ``ft.use_torque`` it sets :attr:`moment` too: the wrench's torque, less the
        tool's and the offset's, turned into the world frame and carried from the
        sensor's origin to the end-effector point p, m_p = R τ_s + (o_s − p) × R f_s
        (zero when no wrench qualifies)."""
        w = self.wrenches[-1] if self.wrenches else None
        if w is None or w[0] != stamp:  # (the lockstep simulation: the last one is it)
            lo = stamp - round(self.params["max_wrench_age_s"] * 1e9)
            hi = stamp + round(self.params["wrench_tolerance_s"] * 1e9)
            w = None
            for c in reversed(self.wrenches):  # newest first: they come in stamp order
                if c[0] < lo:
                    break
                if c[0] <= hi and (w is None or c[0] > w[0]):
                    w = c
        self.wrench_synced = w is not None and w[0] == stamp
        use_torque = self.params["ft.use_torque"]
        if w is None or w[2] is None:
            self.force_fallback_steps += 1
            self.log.warning(
                f"no usable wrench within max_wrench_age_s of the state at "
                f"{stamp * 1e-9:.3f} s: zero force ({self.force_fallback_steps} steps so far)",
                throttle_duration_sec=1.0,
            )
            if self.tare.collecting:
                self.tare.abandon()
                self.tare_result = (False, "no usable wrench paired with a state")
            if use_torque:
                self.moment = np.zeros(3)
            return np.zeros(3)
        mass = self.params["tool.mass"]
        if not (mass or self.tare.collecting or np.count_nonzero(self.tare.offset) or use_torque):
            # the plain sensor (the default): the reading is the force
            if w[1] == self.world_frame:
                return w[2]
            return np.dot(self.model.link_placement(q, w[1])[0], w[2])
        world = w[1] == self.world_frame
        R, origin = (np.eye(3), np.zeros(3)) if world else self.model.link_placement(q, w[1])
        reading = np.concatenate((w[2], np.zeros(3) if w[3] is None else w[3]))
        tool = tool_wrench(mass, self.params["tool.com"], R)
        if self.tare.collecting:
            self._tare_sample(stamp, reading, np.zeros(self.model.m) if dq is None else dq, tool)
        net = self.tare.apply(reading, tool)
        force = np.dot(R, net[:3])
        if use_torque:  # a wrench's torque is about its frame's origin (world: 0)
            moment = np.dot(R, net[3:]) + np.cross(origin - self.model.ee_position(q), force)
            self.moment = moment
        return force

    # -- the control step --------------------------------------------------------------
    def step(self, stamp: int, q: np.ndarray, dq: np.ndarray) -> Step | None:
        """Answer the state at ``stamp`` [ns] with joint positions ``q`` (m,) [rad] and
        velocities ``dq`` (m,) [rad/s], paired with the wrenches added so far: the
        command to send, or None when there is none (the law refused the state, counted
        in ``rejected``, or gave a non-finite torque, counted in ``non_finite_torques``)."""
        force = self.paired_force(stamp, q, dq)
        use_torque = self.params["ft.use_torque"]
        if self.params["ft.wait_for_tare"] and not self.tared:
            # an untared offset read in closed loop is pushed into the contact by the
            # force feedback, where no tare can see it any more: the loop stays open
            force = np.zeros(3)
            self.moment = np.zeros(3)
        dt = None if self.last_t_ns is None else (stamp - self.last_t_ns) * 1e-9
        frame, tau_f = self.params["force_filter_frame"], self.params["force_filter_tau_s"]
        # the model's terms at (q, dq), once: the task-frame filter takes the point p from
        # them, and the law the rest (None: the law evaluates them)
        terms = None
        if dt != 0.0 or tau_f <= 0:
            if frame == "task":
                terms = self.model.evaluate(q, dq)
            self.f_filtered = self.force_filter.update(
                force, dt, tau_f, frame, None if terms is None else terms.p
            )
            if use_torque:  # the moment's low-pass: the force's (a pose task's
                # coordinates are the world's, so its frame makes no difference)
                a = 1.0 if tau_f <= 0 else (0.0 if dt is None else 1.0 - math.exp(-dt / tau_f))
                self.m_filtered = self.m_filtered + (self.moment - self.m_filtered) * a
        # else a re-sent state: a low-pass takes nothing in no time, and the filter is left
        # as it is (adding (f - state) * 0 could flip the sign of a zero): the re-sent
        # state is answered with exactly the bytes of its first answer
        t = stamp * 1e-9
        if self.pending_target is not None and stamp >= self.pending_target[0]:
            # a target stamped ahead: its move starts at its stamp
            at, position, R1 = self.pending_target
            self.pending_target = None
            self._move_to(position, R1, at * 1e-9)
        x_d, dx_d, ddx_d = self.trajectory.sample(t)
        gains = self.blended_gains(stamp)
        zero = self._zero_m
        target = Target(x_d, dx_d, ddx_d, self.blended_q_d(stamp), zero, zero)
        # F_d: the pose task takes a wrench, the others a force
        f_d = self.f_desired
        if f_d is not None and self.task_kind != "pose":
            f_d = f_d[:3]
        f_ext = self.f_filtered
        if use_torque:  # the pose task's wrench: force, then the moment about p
            f_ext = np.concatenate((f_ext, self.m_filtered))
        state = ControlState(q, dq, f_ext, f_d)
        try:
            # φ continuous from the last measurement: a crank that fell more than π behind
            # its target is behind, not ahead (the branch nearest φ_d would say ahead).
            if terms is None:
                terms = self.model.evaluate(q, dq)
            parts = compute_torque(
                state, target, gains, self.model, self.task, self.x_previous, terms
            )
            a = self.alpha(stamp)
            blend = self.blend
            if a < 1.0 and blend is not None and blend.old.mode != gains.mode:
                # Mode change: blend the torques of the two laws.
                old_law = Gains.trusted(
                    **{k: getattr(gains, k) for k in GAIN_PARAMS},
                    mode=blend.old.mode,
                    damping=gains.damping,
                )
                old_parts = compute_torque(
                    state, target, old_law, self.model, self.task, self.x_previous, terms
                )
                for name in TORQUE_PARTS:
                    setattr(
                        parts, name, (1 - a) * getattr(old_parts, name) + a * getattr(parts, name)
                    )
            elif a >= 1.0:
                self.blend = None
        except (ValueError, FloatingPointError) as exc:
            self.rejected.add("law", str(exc))
            return None
        self.x_previous = parts.x
        tau = parts.tau
        p = self.params
        guard = self.guard
        # np.count_nonzero, not .all()/.any() (ric_msgs_py.fastnp: a third of the time on
        # a few booleans, which counts in the per-step path)
        finite = np.count_nonzero(np.isfinite(tau)) == tau.size
        if not finite:
            self.non_finite_torques += 1
            self.log.error(
                "the law produced a non-finite torque; "
                + ("the guard's reaction sent" if p["guard.enabled"] else "nothing sent"),
                throttle_duration_sec=1.0,
            )
            if not p["guard.enabled"] and guard.tripped is None:
                return None
        self._last_dq, self._last_dx, self._last_tau_law = dq, parts.dx, tau
        limited = self._limited(tau, stamp) if finite else tau
        if guard.tripped is None and p["guard.enabled"]:
            finite = finite and math.isfinite(sum(self.f_filtered.tolist()))
            trip = guard.observe(p, stamp, tau, self._at_limit, parts.dx, finite)
            if trip is not None:
                self.log.error(
                    f"{trip.text}; reaction {p['guard.reaction']} until ~/recover "
                    f"({guard.trips} trips so far)"
                )
                guard.start_reaction(self.last_tau)
        if guard.tripped is not None:
            M, g = self.model.hold_terms(q)
            limited = self._limited(guard.reaction(p, stamp, dq, M, g), stamp)
        self.last_tau = limited
        self.last_t_ns = stamp
        return Step(limited, parts, target, self.f_filtered, self.m_filtered)

    def _limited(self, tau: np.ndarray, stamp: int) -> np.ndarray:
        """``tau`` (m,) [Nm] clamped to the torque limits, then moved at most
        ``max_torque_step`` from the last command (each counted when it acted)."""
        # np.minimum/maximum: the same as np.clip here, without its wrapper's cost
        limits = self.limits
        limited = np.minimum(np.maximum(tau, -limits), limits)
        self._at_limit = bool(np.count_nonzero(limited != tau))  # for the guard
        if self._at_limit:
            self.clamped_torques += 1
        step = self.params["max_torque_step"]
        if step > 0:
            # A re-sent state is answered from the same previous torque as the first time.
            prev = self._tau_before if stamp == self.last_t_ns else self.last_tau
            self._tau_before = prev
            moved = prev + np.minimum(np.maximum(limited - prev, -step), step)
            if np.count_nonzero(moved != limited):
                self.rate_limited_torques += 1
                self._at_limit = True
            limited = moved
        return limited

    def recover(self) -> tuple[bool, str]:
        """``~/recover``: leave the guard's reaction, refused with the reason while the
        joints still move or the trip's cause is still there
        (:meth:`~ric_controller.guard.Guard.recover_refusal`). Accepted, the law takes
        over again with X_d held at the X measured last (the trajectory the trip
        interrupted is not resumed: its target has moved on). (accepted, message)."""
        guard = self.guard
        why = guard.recover_refusal(
            self.params, self._last_dq, self._last_dx, self._last_tau_law, self.limits
        )
        if why is not None:
            return False, why
        now = self.last_t_ns or 0
        trip = guard.recover(now)
        self.trajectory = Hold(self.x_previous.copy())
        self.pending_target = None
        return True, (
            f"recovered at t = {now * 1e-9:.4f} s from the trip at {trip.t_ns * 1e-9:.4f} s "
            f"({trip.cause}); the target held at the present X"
        )
