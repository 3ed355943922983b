"""The controller's per-step work on plain values: one state (stamp, q, dq) and the
wrenches that came in, one effort command out. No ROS here.

:class:`ControllerCore` is what the ``ric_controller`` node computes for every state it
answers (the node adds the topics, validation of what arrives, parameters and
diagnostics), and what ``ric run --transport inproc`` steps against the simulator's world
in one process: both call the same methods, so both compute the same torques, bit for bit.

A step: pair the state with a wrench (:class:`~ric_controller.pairing.WrenchPairing`; the
tool's weight and the tared offset taken off in the sensor's frame), low-pass the force
(:class:`~ric_controller.force_filter.ForceFilter`), sample the target trajectory
(:class:`~ric_controller.targets.LiveTargets`: the crank's turn of eq. 19, a circle, a held
pose or a move to a target pose), blend gains, θ_d and mode after a parameter change
(:mod:`~ric_controller.blend`), take the desired contact force F_d off the force, compute
the torque (:func:`~ric_controller.law.compute_torque`, eq. 3-7), limit it (torque limits,
then the rate limit: :class:`~ric_controller.limiter.TorqueLimiter`), and hand it to the
guard (:class:`~ric_controller.guard.Guard`), whose reaction replaces it once tripped.
What the parameters must satisfy together, and the gains and task they give, is
:mod:`~ric_controller.core_params`.

Tasks (parameter ``task``): ``polar`` (the paper's crank coordinates (φ, r), l = 2),
``position`` (the end-effector point, world frame, l = 3), ``pose`` (point and orientation,
l = 6, :mod:`~ric_controller.pose_task`). Live targets (:meth:`ControllerCore.target_pose`,
:meth:`~ControllerCore.target_wrench`, :meth:`~ControllerCore.joint_posture`) refuse a bad
one, counted in ``rejected`` as ``target_pose_<why>`` etc., and keep the last good one.

The attributes of the parts are read and written as the core's own (``core.trajectory``,
``core.limits``, ``core.wrenches``, ...), as the node and the in-process run use them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .blend import TORQUE_PARTS, Blend, LawTargets, blend_torques, law_of_mode
from .core_params import (
    ERR_GAIN_LENGTH,
    ERR_NO_NULL_SPACE,
    ERR_TRAJECTORY,
    ERR_USE_TORQUE,
    GAIN_PARAMS,
    TASK_DIM,
    TASK_GAINS,
    TASK_LABELS,
    TASKS,
    TRAJECTORIES,
    check_params,
    computed_defaults,
    crank_centre,
    gains_from,
    make_task,
    task_gain,
)
from .force_filter import ForceFilter
from .guard import Guard, task_axes
from .law import ControlState, Target, TorqueParts, compute_torque
from .limiter import TorqueLimiter
from .model import RobotModel
from .pairing import WRENCH_BUFFER, WrenchPairing
from .targets import QUATERNION_TOLERANCE, TARGET_MAX_LEAD_NS, LiveTargets

# Names other modules take from here (they were defined here before the split by concern).
__all__ = [
    "ERR_GAIN_LENGTH",
    "ERR_NO_NULL_SPACE",
    "ERR_TRAJECTORY",
    "ERR_USE_TORQUE",
    "GAIN_PARAMS",
    "QUATERNION_TOLERANCE",
    "TARGET_MAX_LEAD_NS",
    "TASKS",
    "TASK_DIM",
    "TASK_GAINS",
    "TASK_LABELS",
    "TORQUE_PARTS",
    "TRAJECTORIES",
    "WRENCH_BUFFER",
    "Blend",
    "ControllerCore",
    "Step",
    "check_params",
    "computed_defaults",
    "crank_centre",
    "gains_from",
    "make_task",
    "task_gain",
]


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


class _Part:
    """An attribute of one of the core's parts, read and written as the core's own."""

    def __init__(self, part: str, doc: str) -> None:
        self.part = part
        self.__doc__ = doc

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, core, owner=None):
        if core is None:
            return self
        return getattr(getattr(core, self.part), self.name)

    def __set__(self, core, value) -> None:
        setattr(getattr(core, self.part), self.name, value)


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

    Its parts: :attr:`pairing` (the wrenches and the tare), :attr:`targets` (the
    trajectory and the live targets), :attr:`law_targets` (gains, θ_d and their blend),
    :attr:`limiter` (the torque limits, the rate limit and the last command),
    :attr:`force_filter` and :attr:`guard`.
    """

    # the wrench pairing and the tare
    wrenches = _Part("pairing", "the wrenches kept for pairing, in the order they came")
    wrench_last_ns = _Part("pairing", "the stamp of the last wrench that came")
    wrench_synced = _Part("pairing", "the last step found the wrench of its own stamp")
    force_fallback_steps = _Part("pairing", "steps at zero force: no usable wrench")
    moment = _Part("pairing", "the measured moment (3,) [Nm], world frame, about p")
    tare = _Part("pairing", "the F/T sensor's offset and its window")
    tare_result = _Part("pairing", "how the last tare window ended: (ok, message), or None")
    tared = _Part("pairing", "a ~/tare has succeeded")
    # the trajectory and the live targets
    trajectory = _Part("targets", "the target trajectory (or move) X_d(t)")
    pending_target = _Part("targets", "a target pose stamped ahead, or None")
    f_desired = _Part("targets", "the desired contact wrench F_d (6,), world frame, or None")
    reach = _Part("targets", "the sphere a target pose must lie in: (centre, radius)")
    root_link = _Part("targets", "the URDF's root link (a frame targets may be given in)")
    radius = _Part("targets", "the crank's radius [m]")
    x_initial = _Part("targets", "X of the initial posture (l,)")
    phi_initial = _Part("targets", "φ of the initial posture [rad] (polar task; else None)")
    # the law's targets and their blend
    gains = _Part("law_targets", "the live target gains")
    q_d = _Part("law_targets", "the live target posture θ_d (m,) [rad]")
    blend = _Part("law_targets", "the blend after a parameter change, or None")
    # the limits
    limits = _Part("limiter", "the torque limits (m,) [Nm]")
    last_tau = _Part("limiter", "the last command (m,) [Nm]")
    clamped_torques = _Part("limiter", "commands the torque limits changed")
    rate_limited_torques = _Part("limiter", "commands the rate limit changed")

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
        self.task_kind = params["task"]
        self.task = make_task(model, params)
        self.targets = LiveTargets(model, self.task, params, self.q0, world_frame, self.rejected)
        self.law_targets = LawTargets(gains_from(params), self._q_d_from(params))
        self.limiter = TorqueLimiter(self._limits_from(params))
        self.pairing = WrenchPairing(model, world_frame, self.log)
        # θ̇_d = θ̈_d = 0 of every step's target: one read-only zero vector, not two new ones
        self._zero_m = np.zeros(m)
        self._zero_m.flags.writeable = False
        self.x_previous = self._x_start()
        self.non_finite_torques = 0
        self.last_t_ns: int | None = None
        self.force_filter = ForceFilter(self.task)
        self.f_filtered = self.force_filter.world  # the force the law took, world frame
        # ft.use_torque: the low-pass of the measured moment (the moment the law took)
        self.m_filtered = np.zeros(3)
        # the guard (ric_controller.guard), and what ~/recover judges from: the last
        # state's dq, dX and the law's torque there
        self.guard = Guard(*task_axes(self.task_kind), m)
        self._last_dq: np.ndarray | None = None
        self._last_dx: np.ndarray | None = None
        self._last_tau_law: np.ndarray | None = None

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
            law = self.law_targets
            # from where the law is now (possibly mid-way through a blend), at the blend's
            # time constant in use until now
            law.start(self.last_t_ns or 0, self.params["gain_blend_tau_s"])
            law.gains = gains
            if q_d is not None:
                law.q_d = q_d
        if limits is not None:
            self.limiter.limits = limits
        self.params = new_params

    # -- blending ----------------------------------------------------------------------
    def alpha(self, t_ns: int) -> float:
        """Blend weight of the new values, 0 → 1 (:func:`~ric_controller.blend.blend_weight`)."""
        return self.law_targets.alpha(t_ns, self.params["gain_blend_tau_s"])

    # -- trajectory --------------------------------------------------------------------
    def initial_trajectory(self, t_start: float):
        """The trajectory ``trajectory.kind`` names, from the initial posture, starting at
        ``t_start`` [s] (:meth:`~ric_controller.targets.LiveTargets.initial_trajectory`)."""
        return self.targets.initial_trajectory(self.params, t_start)

    def start_turn(self) -> tuple[float, float]:
        """A new turn from the target now (the crank: from its φ; the circle: from its
        point, about the same centre); (that φ [rad] or 0.0, the time now [s]). ValueError
        for a trajectory that has no turn (hold, a move to a target pose)."""
        return self.targets.start_turn(self.params, self.last_t_ns or 0)

    def _x_start(self) -> np.ndarray:
        """The measured X the first step continues from: the initial posture's."""
        return self.targets.x_initial.copy()

    def restart(self, stamp: int) -> None:
        """Simulation time went back to ``stamp`` (the simulator was reset): start over."""
        self.force_filter.reset()
        self.f_filtered = self.force_filter.world
        self.m_filtered = np.zeros(3)
        self.pairing.restart(self.params, stamp)
        self.last_t_ns = None
        self.law_targets.blend = None
        self.limiter.last_tau = np.zeros(self.model.m)
        self.guard.reset()  # its signals start over; a trip stays latched until ~/recover
        self.targets.restart(self.params)
        self.x_previous = self._x_start()

    # -- live targets and the wrenches (module targets, pairing) ------------------------
    def target_pose(self, frame: str, position, quaternion, stamp_ns: int = 0) -> bool:
        """Move X_d to the pose ``position`` (3,) [m], ``quaternion`` (4,) (x, y, z, w) in
        ``frame``, the move starting at ``stamp_ns`` or at once (0, or not ahead of the last
        state); False for a refused one
        (:meth:`~ric_controller.targets.LiveTargets.target_pose`)."""
        return self.targets.target_pose(
            self.params, frame, position, quaternion, stamp_ns, self.last_t_ns or 0
        )

    def target_wrench(self, frame: str, force, torque) -> bool:
        """The desired contact wrench F_d, ``force`` (3,) [N] and ``torque`` (3,) [Nm] in
        ``frame``; zero removes it; False for a refused one
        (:meth:`~ric_controller.targets.LiveTargets.target_wrench`)."""
        return self.targets.target_wrench(frame, force, torque)

    def joint_posture(self, names, positions) -> bool:
        """θ_d [rad] of the joints ``names`` (the others keep theirs), reached through the
        first-order blend of a θ_d change (``gain_blend_tau_s``); False for a refused
        message (:meth:`~ric_controller.targets.LiveTargets.joint_posture`)."""
        law = self.law_targets
        q_d = self.targets.joint_posture(names, positions, law.q_d)
        if q_d is None:
            return False
        law.start(self.last_t_ns or 0, self.params["gain_blend_tau_s"])
        law.q_d = q_d
        return True

    def add_wrench(
        self,
        stamp: int,
        frame: str | None,
        force: np.ndarray | None,
        torque: np.ndarray | None = None,
    ) -> None:
        """A wrench that came (:meth:`~ric_controller.pairing.WrenchPairing.add`)."""
        self.pairing.add(stamp, frame, force, torque)

    def begin_tare(self) -> None:
        """Collect the readings of the next ``ft.tare_window_s`` of states (from the next
        one on); ``tare_result`` says how it ended."""
        self.pairing.begin_tare(self.params)

    def paired_force(self, stamp: int, q: np.ndarray, dq: np.ndarray | None = None) -> np.ndarray:
        """The measured force (3,) [N], world frame, for the state at ``stamp``
        (:meth:`~ric_controller.pairing.WrenchPairing.force`; :attr:`moment` too)."""
        return self.pairing.force(self.params, stamp, q, dq)

    # -- the control step --------------------------------------------------------------
    def step(self, stamp: int, q: np.ndarray, dq: np.ndarray) -> Step | None:
        """Answer the state at ``stamp`` [ns] with joint positions ``q`` (m,) [rad] and
        velocities ``dq`` (m,) [rad/s], paired with the wrenches added so far: the
        command to send, or None when there is none (the law refused the state, counted
        in ``rejected``, or gave a non-finite torque, counted in ``non_finite_torques``)."""
        p = self.params
        pairing = self.pairing
        force = pairing.force(p, stamp, q, dq)
        use_torque = p["ft.use_torque"]
        if p["ft.wait_for_tare"] and not pairing.tared:
            # an untared offset read in closed loop is pushed into the contact by the
            # force feedback, where no tare can see it any more: the loop stays open
            force = np.zeros(3)
            pairing.moment = np.zeros(3)
        dt = None if self.last_t_ns is None else (stamp - self.last_t_ns) * 1e-9
        frame, tau_f = p["force_filter_frame"], p["force_filter_tau_s"]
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
                self.m_filtered = self.m_filtered + (pairing.moment - self.m_filtered) * a
        # else a re-sent state: a low-pass takes nothing in no time, and the filter is left
        # as it is (adding (f - state) * 0 could flip the sign of a zero): the re-sent
        # state is answered with exactly the bytes of its first answer
        x_d, dx_d, ddx_d = self.targets.sample(p, stamp)
        law = self.law_targets
        tau_blend = p["gain_blend_tau_s"]
        gains = law.gains_at(stamp, tau_blend)
        zero = self._zero_m
        target = Target(x_d, dx_d, ddx_d, law.q_d_at(stamp, tau_blend), zero, zero)
        f_ext = self.f_filtered
        if use_torque:  # the pose task's wrench: force, then the moment about p
            f_ext = np.concatenate((f_ext, self.m_filtered))
        state = ControlState(q, dq, f_ext, self.targets.desired_wrench())
        try:
            # φ continuous from the last measurement: a crank that fell more than π behind
            # its target is behind, not ahead (the branch nearest φ_d would say ahead).
            if terms is None:
                terms = self.model.evaluate(q, dq)
            parts = compute_torque(
                state, target, gains, self.model, self.task, self.x_previous, terms
            )
            a = law.alpha(stamp, tau_blend)
            blend = law.blend
            if a < 1.0 and blend is not None and blend.old.mode != gains.mode:
                # Mode change: blend the torques of the two laws.
                old_law = law_of_mode(gains, blend.old.mode)
                old_parts = compute_torque(
                    state, target, old_law, self.model, self.task, self.x_previous, terms
                )
                blend_torques(old_parts, parts, a)
            elif a >= 1.0:
                law.blend = None
        except (ValueError, FloatingPointError) as exc:
            self.rejected.add("law", str(exc))
            return None
        self.x_previous = parts.x
        limited = self._guarded(stamp, q, dq, parts)
        if limited is not None:
            self.limiter.last_tau = limited
            self.last_t_ns = stamp
            return Step(limited, parts, target, self.f_filtered, self.m_filtered)
        return None

    def _guarded(
        self, stamp: int, q: np.ndarray, dq: np.ndarray, parts: TorqueParts
    ) -> np.ndarray | None:
        """The command (m,) [Nm] for the law's ``parts`` at the state (``stamp``, ``q``,
        ``dq``): their torque limited, watched by the guard, and replaced by the guard's
        reaction (limited too) once it tripped; None: a non-finite torque with no guard
        to answer it (counted)."""
        tau = parts.tau
        p = self.params
        guard = self.guard
        limiter = self.limiter
        max_step, resent = p["max_torque_step"], stamp == self.last_t_ns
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
        limited = limiter.limit(tau, max_step, resent) if finite else tau
        if guard.tripped is None and p["guard.enabled"]:
            finite = finite and math.isfinite(sum(self.f_filtered.tolist()))
            trip = guard.observe(p, stamp, tau, limiter.at_limit, parts.dx, finite)
            if trip is not None:
                self.log.error(
                    f"{trip.text}; reaction {p['guard.reaction']} until ~/recover "
                    f"({guard.trips} trips so far)"
                )
                guard.start_reaction(limiter.last_tau)
        if guard.tripped is not None:
            M, g = self.model.hold_terms(q)
            limited = limiter.limit(guard.reaction(p, stamp, dq, M, g), max_step, resent)
        return limited

    def recover(self) -> tuple[bool, str]:
        """``~/recover``: leave the guard's reaction, refused with the reason while the
        joints still move or the trip's cause is still there
        (:meth:`~ric_controller.guard.Guard.recover_refusal`). Accepted, the law takes
        over again with X_d held at the X measured last (the trajectory the trip
        interrupted is not resumed: its target has moved on). (accepted, message)."""
        guard = self.guard
        why = guard.recover_refusal(
            self.params, self._last_dq, self._last_dx, self._last_tau_law, self.limiter.limits
        )
        if why is not None:
            return False, why
        now = self.last_t_ns or 0
        trip = guard.recover(now)
        self.targets.hold(self.x_previous)
        return True, (
            f"recovered at t = {now * 1e-9:.4f} s from the trip at {trip.t_ns * 1e-9:.4f} s "
            f"({trip.cause}); the target held at the present X"
        )
