"""The ``ric_controller`` node: RIC torques from the simulator's state, event-driven.

Subscribes /joint_states and /ft_sensor/wrench; for every state (paired with the wrench
of the same stamp when it comes) computes one torque with its
:class:`~ric_controller.core.ControllerCore` (the per-step work, shared with the
in-process run) and publishes /effort_commands stamped with the state it answers.
Publishes what it computed on /ric_controller/* and /diagnostics at 1 Hz (wall clock).
Takes live targets on ~/target_pose (geometry_msgs/PoseStamped: X_d moves there, from
its header.stamp on, or at once for a stamp not ahead of the last state),
~/target_wrench (geometry_msgs/WrenchStamped: a desired contact wrench F_d, fed forward)
and ~/joint_posture (sensor_msgs/JointState: θ_d by joint name), in the executor thread;
a bad one is refused and counted (core.ControllerCore.target_pose etc.).
With ``command_interface: forward_effort`` the torques go out as a ros2_control
JointGroupEffortController takes them instead (std_msgs/Float64MultiArray on
``command_topic``, in ``command_joints`` order). The state's stamp is the time of the law
and of the trajectory: simulation time by default; with use_sim_time false, a driver's
clock, checked against the newest state only. Every topic name is relative, so the node's
namespace moves them.

Parameters come from a ROS 2 params file and can be changed while running; every change is
validated as a whole before anything changes, and accepted gain, weight, θ_d and mode
changes reach the law through a first-order blend (time constant ``gain_blend_tau_s``)
so the torque has no jump. The parameter table, the model built from it and the checks
of a change are in :mod:`ric_controller.node_params`; the values and level of
/diagnostics in :mod:`ric_controller.node_diagnostics`; this module is the node itself:
its wiring and the control path.

Threads: the control path (state and wrench in, torque out) runs in the process's main
thread on its own wait set (:class:`~ric_msgs_py.process.ControlInputs`); parameters,
services, the diagnostics timer and the simulation clock are served by an executor in a
second thread, under ``self.lock``.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt32
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_msgs_py import cdr
from ric_msgs_py.description import publish_robot_description
from ric_msgs_py.diagnostics import DiagnosticsReport, Window
from ric_msgs_py.params import ParameterConfigError, declare, fill_defaults
from ric_msgs_py.process import ControlInputs, locked, run_control_node

from .core import TORQUE_PARTS, ControllerCore, check_params, computed_defaults
from .node_diagnostics import COMPUTE_WINDOW, report_values, report_verdict
from .node_params import (
    GRAVITY_COMPENSATION,
    check_request,
    controller_params,
    model_from_params,
    request_values,
    shared_params,
)

# A state stamped further ahead than this of both /clock and the newest state accepted
# is refused (a fault or an attack). Both, because /clock comes at a lower rate than the
# states and through the executor thread, so on a loaded machine it can lag the states by
# many steps; and a margin of a second, because a controller that stalled finds the next
# state queued far ahead of the last one it took.
FUTURE_TOLERANCE_NS = 1_000_000_000
# Wall-clock time a state waits for the wrench of its own stamp, while the sensor stamps
# its wrenches as the states (the simulator publishes a step's wrench just before its
# state: it is in flight). Generous, so that a loaded machine does not change a lockstep
# result; paid once when such a sensor stops (then it is no longer waited for: in realtime
# the simulator's watchdog brakes meanwhile). A sensor on its own clock is never waited for.
WRENCH_WAIT_S = 0.5
# Wall-clock time ~/tare waits for its window's states, beyond the window itself.
TARE_WAIT_S = 5.0
# The live targets (~/target_pose ...): the last one counts; a few kept for a burst.
TARGET_QOS = 10


def part_names(joints: list[str]) -> list[str]:
    """The names of /ric_controller/torques' values: each part, each joint."""
    return [f"{part}.{j}" for part in TORQUE_PARTS for j in joints]


class InternalsWriter:
    """The step's quantities as /ric_controller/* publishes them, serialized in place
    (:mod:`ric_msgs_py.cdr`): the same bytes from the node and from an in-process run."""

    def __init__(self, joints: list[str], labels) -> None:
        self._task = cdr.JointStateWriter(
            [*labels, *(f"{n}_d" for n in labels), *(f"d{n}" for n in labels)]
        )
        self._zeros = np.zeros(len(labels))
        self._force = cdr.WrenchWriter(contract.WORLD_FRAME)
        self._torques = cdr.JointStateWriter(
            part_names(joints), counts=(0, 0, len(TORQUE_PARTS) * len(joints))
        )

    def task_state(self, stamp: int, parts, target) -> bytes:
        """/ric_controller/task_state: X, X_d and dX per task coordinate (positions),
        their rates (velocities), the task force and the target's acceleration
        (efforts)."""
        return self._task.write(
            stamp,
            np.concatenate([parts.x, target.x_d, parts.dx]),
            np.concatenate([parts.xdot, target.dx_d, parts.xdot - target.dx_d]),
            np.concatenate([parts.f_task, target.ddx_d, self._zeros]),
        )

    def force(self, stamp: int, f_filtered) -> bytes:
        """/ric_controller/force: the filtered force the law took, world frame."""
        return self._force.write(stamp, f_filtered)

    def torques(self, stamp: int, tau_sent, parts) -> bytes:
        """/ric_controller/torques: the torque sent, then the law's parts."""
        return self._torques.write(
            stamp,
            effort=np.concatenate([tau_sent, parts.tau_effector, parts.tau_comp, parts.tau_joint]),
        )


class _ForwardEffortWriter:
    """Serialized Float64MultiArray commands: the arm's torques in the effort controller's
    joint order. A forward command carries no stamp, so ``write`` drops it; same call as
    :class:`~ric_msgs_py.cdr.JointStateWriter`'s, so the control step does not tell them
    apart."""

    def __init__(self, order: np.ndarray) -> None:
        self._order = order
        self._writer = cdr.Float64ArrayWriter(len(order))

    def write(self, stamp_ns: int, effort) -> bytes:
        return self._writer.write(effort[self._order])


def _core_attribute(name: str, doc: str) -> property:
    """The node's view of its core's ``name``."""
    return property(
        lambda self: getattr(self.core, name),
        lambda self, value: setattr(self.core, name, value),
        doc=doc,
    )


class ControllerNode(Node):
    """RIC controller node (see module docstring). The per-step computation is its
    :class:`~ric_controller.core.ControllerCore` (``self.core``); the attributes below are
    the core's."""

    params = _core_attribute("params", "every parameter value in use")
    gains = _core_attribute("gains", "the live target gains")
    q_d = _core_attribute("q_d", "the live target posture θ_d (m,) [rad]")
    blend = _core_attribute("blend", "the blend after a parameter change, or None")
    limits = _core_attribute("limits", "torque limits (m,) [Nm]")
    trajectory = _core_attribute("trajectory", "the target trajectory (or move) X_d(t)")
    task = _core_attribute("task", "the task (polar, position or pose)")
    _wrenches = _core_attribute("wrenches", "wrenches kept for pairing")
    _wrench_last_ns = _core_attribute("wrench_last_ns", "stamp of the last wrench")
    _wrench_synced = _core_attribute("wrench_synced", "the last step had its own wrench")
    _f_filtered = _core_attribute("f_filtered", "the force the law took, world frame")
    _last_t_ns = _core_attribute("last_t_ns", "stamp of the last state answered")
    _last_tau = _core_attribute("last_tau", "the last command (m,) [Nm]")
    non_finite_torques = _core_attribute("non_finite_torques", "non-finite torques")
    clamped_torques = _core_attribute("clamped_torques", "commands at a torque limit")
    rate_limited_torques = _core_attribute("rate_limited_torques", "rate-limited commands")
    force_fallback_steps = _core_attribute("force_fallback_steps", "steps at zero force")

    def __init__(self, **node_kwargs) -> None:
        super().__init__(contract.CONTROLLER_NODE, **node_kwargs)
        # Simulation time unless the params file, the command line or the constructor
        # says otherwise (an override passed to Node would win over the params file, and
        # its use_sim_time: false for a real driver would be ignored). _parameter_overrides
        # is where rclpy keeps what all of them gave.
        if "use_sim_time" not in self._parameter_overrides:
            self.set_parameters([Parameter("use_sim_time", value=True)])
        shared = declare(self, shared_params())
        self.model = model_from_params(shared)
        m = self.model.m
        self.specs = {s.name: s for s in controller_params(m) if s.name not in shared}
        params = declare(self, self.specs.values())
        params.update(shared)
        self.arm_joints = list(self.model.joint_names)
        defaults = computed_defaults(self.model, params)
        defaults["command_joints"] = self.arm_joints
        defaults["controlled_joints"] = self.arm_joints
        fill_defaults(self, [*shared_params(), *self.specs.values()], params, defaults)
        try:
            command_order = contract.command_order(params["command_joints"], self.arm_joints)
        except ValueError as exc:
            raise ParameterConfigError("command_joints", str(exc)) from None
        errors = check_params(self.specs, params)
        if errors:
            raise ParameterConfigError(*errors[0])
        self.rejected = contract.Rejections(self.get_logger(), "input")
        self.core = ControllerCore(
            self.model, params, contract.WORLD_FRAME, self.get_logger(), self.rejected
        )
        self._max_lag_ns = round(self.params["max_state_lag_s"] * 1e9)
        self._driver_clock = not self.get_parameter("use_sim_time").value
        # Held by the control path while it works, and by every executor callback.
        self.lock = threading.RLock()
        # Validation reads only; applying takes the lock for the swap alone.
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        if self.params["command_interface"] == "forward_effort":
            self.pub_cmd = self.create_publisher(
                Float64MultiArray, self.params["command_topic"], contract.COMMAND_QOS
            )
        else:
            self.pub_cmd = self.create_publisher(
                JointState, contract.relative(contract.EFFORT_COMMANDS), contract.COMMAND_QOS
            )
        t = contract.CONTROLLER_TOPICS
        q = contract.STATE_PUB_QOS
        rel = contract.relative  # every name relative: --ros-args -r __ns:=/left moves them
        self.pub_task = self.create_publisher(JointState, rel(t["task_state"]), q)
        self.pub_force = self.create_publisher(WrenchStamped, rel(t["force"]), q)
        self.pub_torques = self.create_publisher(JointState, rel(t["torques"]), q)
        self.pub_compute = self.create_publisher(Float64, rel(t["compute_time"]), q)
        self.pub_description = publish_robot_description(
            self, self.model.urdf_path, text=self.model.urdf_text
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, rel(contract.DIAGNOSTICS), 10)
        self.inputs = ControlInputs(
            self,
            [
                (JointState, rel(contract.JOINT_STATES), contract.CONTROL_QOS),
                (WrenchStamped, rel(contract.WRENCH), contract.CONTROL_QOS),
                (UInt32, rel(contract.SIM_RESETS), contract.RESET_QOS),
            ],
            raw=True,
        )
        # the simulator's announcements as this node's namespace puts them (its publisher
        # is checked by name on that topic)
        self._resets_topic = self.resolve_topic_name(rel(contract.SIM_RESETS))
        self.create_service(Trigger, "~/start_turn", locked(self.lock, self._on_start_turn))
        targets = contract.CONTROLLER_TARGETS
        for kind, name in (
            (PoseStamped, "target_pose"),
            (WrenchStamped, "target_wrench"),
            (JointState, "joint_posture"),
        ):
            self.create_subscription(
                kind,
                rel(targets[name]),
                locked(self.lock, getattr(self, f"_on_{name}")),
                TARGET_QOS,
            )
        # not locked: it waits (in this thread) for the control path to collect the window
        self._tare_done = threading.Event()
        self.create_service(Trigger, "~/tare", self._on_tare)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)

        self.skipped_late_states = 0
        self.steps = 0
        self._pending_state = None  # (stamp_ns, q, dq)
        self._newest_state_ns = None  # stamp of the newest state accepted
        self._reset_announced = False  # the simulator announced a reset not yet acted on
        self._wrench_frames = self.model.link_names | {contract.WORLD_FRAME}
        self._pending_since = 0.0  # monotonic time the pending state came
        self._last_valid_wall = time.monotonic()
        self._compute_us = np.full(COMPUTE_WINDOW, np.nan)  # ring of the last steps' [µs]
        self._compute_n = 0
        self._rate_window = (time.monotonic(), 0)
        self.achieved_rate = 0.0
        self._internals = InternalsWriter(self.arm_joints, self.task.labels)
        self._cmd_writer = (
            _ForwardEffortWriter(command_order)
            if self.params["command_interface"] == "forward_effort"
            else cdr.JointStateWriter(self.arm_joints, counts=(0, 0, m))
        )
        self._report = DiagnosticsReport(f"{contract.CONTROLLER_NODE}: loop", "ric")
        self._window = Window()  # the reports' counts, for the rates of their level
        self.get_logger().info(f"mode {self.gains.mode}, {self._describe_task()}")
        # Status at once instead of a second later; and the first report, several times
        # slower than the next ones (code run for the first time), is not paid in the loop.
        self._publish_diagnostics()

    def _describe_task(self) -> str:
        p, core = self.params, self.core
        when = f"{p['trajectory.t_f']} s from t = {p['trajectory.start_s']} s"
        if core.task_kind == "polar":
            return (
                f"task polar, crank centre {np.round(self.task.centre, 4).tolist()} m, "
                f"radius {core.radius} m, turn of {when}"
            )
        text = (
            f"task {core.task_kind} of {self.model.ee_frame}, {self.model.m} joints "
            f"({', '.join(self.model.joint_names)}), trajectory {p['trajectory.kind']}"
        )
        if p["trajectory.kind"] == "circle":
            c = core.trajectory
            text += (
                f" of radius {c.radius:.3f} m about {np.round(c.centre, 4).tolist()} m,"
                f" {p['trajectory.turns']:g} turns in {when}"
            )
        return text + f"; targets within {core.reach[1]:.3f} m of the first joint"

    # -- parameters (node_params: the table, the checks) -------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate the whole request (no side effects here)."""
        return check_request(
            self.specs, self.params, self.get_parameter("use_sim_time").value, params
        )

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted request: the law blends toward the new values. The new gains
        are built first; the control path waits only for the swap."""
        new_params, changed = request_values(self.specs, self.params, params)
        prepared = self.core.prepare(new_params, changed)
        with self.lock:
            self.core.apply(prepared)
            self._max_lag_ns = round(self.params["max_state_lag_s"] * 1e9)
        self.get_logger().info("parameters changed: " + ", ".join(sorted(changed)))

    # -- trajectory --------------------------------------------------------------------
    def _on_start_turn(self, request, response):
        try:
            phi, t = self.core.start_turn()
        except ValueError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success = True
        response.message = (
            f"turn of {self.trajectory.turns:g} in {self.trajectory.t_f:g} s "
            f"from phi = {math.degrees(phi):.1f} deg at t = {t:.3f} s"
        )
        self.get_logger().info(response.message)
        return response

    # -- live targets (executor thread, under the lock) ---------------------------------
    def _on_target_pose(self, msg: PoseStamped) -> None:
        """header.stamp says when the move starts (0: at once; core.ControllerCore
        .target_pose)."""
        p, o = msg.pose.position, msg.pose.orientation
        stamp = contract.stamp_to_ns(msg.header.stamp)
        if not self.core.target_pose(
            msg.header.frame_id, (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), stamp_ns=stamp
        ):
            return
        what = f"target pose ({p.x:.4g}, {p.y:.4g}, {p.z:.4g}) m"
        if self.core.pending_target is not None:
            self.get_logger().info(
                f"{what}: its move starts at t = {stamp * 1e-9:.3f} s", throttle_duration_sec=1.0
            )
        else:
            self.get_logger().info(
                f"{what}: a move of {self.core.trajectory.T:.3g} s", throttle_duration_sec=1.0
            )

    def _on_target_wrench(self, msg: WrenchStamped) -> None:
        f, t = msg.wrench.force, msg.wrench.torque
        self.core.target_wrench(msg.header.frame_id, (f.x, f.y, f.z), (t.x, t.y, t.z))

    def _on_joint_posture(self, msg: JointState) -> None:
        self.core.joint_posture(msg.name, msg.position)

    def _on_tare(self, request, response):
        """Average the F/T readings (tool weight removed) over ``ft.tare_window_s`` of
        states and take that offset off every later reading; refused while the arm moves
        or is in contact (core.ControllerCore.begin_tare)."""
        with self.lock:
            self._tare_done.clear()
            self.core.begin_tare()
        done = self._tare_done.wait(TARE_WAIT_S + self.params["ft.tare_window_s"])
        with self.lock:
            if not done and self.core.tare_result is None:
                self.core.tare.abandon()
                self.core.tare_result = (
                    False,
                    f"no states came within {TARE_WAIT_S:g} s beyond the window",
                )
            response.success, response.message = self.core.tare_result
        # two call sites: rclpy refuses a call site that changes its severity
        if response.success:
            self.get_logger().info(f"tare: {response.message}")
        else:
            self.get_logger().warning(f"tare: {response.message}")
        return response

    # -- inputs ------------------------------------------------------------------------
    def control_turn(self, max_wait_s: float = 0.01) -> None:
        """Wait (at most ``max_wait_s``) for states, take every one that came and the
        wrenches that go with them (each is validated and a bad one counted), and answer
        the newest state once its wrench is in. Older states still queued behind a newer
        one are skipped, not answered: a controller that fell behind catches up at once."""
        # Woken by states only: the simulator publishes a step's wrench just before its
        # state, so it is normally there when the state is, and waking for it too would
        # cost a second wake-up per step. Only a state still missing its wrench waits on
        # the wrench topic as well; a turn that times out takes the wrenches that came
        # meanwhile (so a stream of wrenches alone is still validated and counted).
        ready = self.inputs.wait(max_wait_s, (0, 2) if self._pending_state is None else (0, 1, 2))
        with self.lock:
            if 2 in ready:  # before the states: the simulator announces a reset first
                self._take_resets()
            if not ready:
                while self._take_wrench():
                    pass
            # States are drained to the newest; wrenches are taken until the one of the
            # newest state's stamp (a take that finds nothing costs as much as one that
            # finds a message, so no take beyond that). Not "until one at least as new":
            # a wrench stamped ahead (a refused state's, say) must not hide the right one.
            if 0 in ready:
                while (msg := self.inputs.take(0)) is not None:
                    self._accept_state(msg)
            while self._pending_state is not None and self._wants_wrench():
                if not self._take_wrench():
                    break
            self._try_step()

    def _wants_wrench(self) -> bool:
        """Take more wrenches for the pending state? While the sensor stamps its wrenches
        as the states, until the one of its stamp (or a later one) came; else all there
        are, so that it is paired with the newest."""
        return not self._wrench_synced or self._wrench_last_ns < self._pending_state[0]

    def _take_wrench(self) -> bool:
        msg = self.inputs.take(1)
        if msg is None:
            return False
        self._on_wrench(msg)
        return True

    def _on_wrench(self, data: bytes) -> None:
        """One serialized wrench: validate, keep it or count why not."""
        try:
            stamp, frame, force = contract.parse_wrench_in_frame_cdr(data, self._wrench_frames)
        except contract.ContractError as exc:
            self.rejected.add(f"wrench_{exc.kind}", str(exc))
            if exc.stamp_ns is not None:  # a measurement at that time, but no usable one
                self.core.add_wrench(exc.stamp_ns, None, None)
            return
        self.core.add_wrench(stamp, frame, force)

    def _accept_state(self, data: bytes) -> bool:
        """Validate a serialized state; a good one becomes the pending state (True)."""
        try:
            stamp, q, dq, _ = contract.parse_joint_state_cdr(data, self.arm_joints)
        except contract.ContractError as exc:
            self.rejected.add(f"state_{exc.kind}", str(exc))
            return False
        # On a driver's clock (use_sim_time false) the states' stamps are the only time:
        # this node's own clock may be another machine's, or another epoch.
        now = (self._newest_state_ns or 0) if self._driver_clock else self._sim_time_ns()
        known = max(now, self._newest_state_ns or 0)
        if known > 0 and stamp > known + FUTURE_TOLERANCE_NS:
            self.rejected.add(
                "state_future_stamp",
                f"stamp {stamp * 1e-9:.3f} s is ahead of the "
                f"simulation clock ({now * 1e-9:.3f} s) and "
                "of the last state",
            )
            return False
        if self._last_t_ns is not None and stamp < self._last_t_ns:
            if not self._reset_announced:
                self._take_resets()  # one that came after the wait returned
            if not self._reset_announced:
                # Time goes back only when the simulator says so (contract.SIM_RESETS): a
                # state alone, even one at t = 0, is no proof of a reset.
                self.rejected.add(
                    "state_unannounced_reset" if stamp == 0 else "state_past_stamp",
                    f"stamp {stamp * 1e-9:.3f} s is older than the last state "
                    f"({self._last_t_ns * 1e-9:.3f} s) and no reset was announced",
                )
                return False
            # The simulator was reset: the first state before the last one starts the
            # controller over (normally t = 0, published right after the announcement).
            self._restart(stamp)
        elif stamp < now - self._max_lag_ns:
            self.skipped_late_states += 1
            return False
        if self._driver_clock and self._last_t_ns is None and self._pending_state is None:
            # the first state (of the run, or after a reset) is the trajectory's origin
            core = self.core
            core.trajectory = core.initial_trajectory(
                stamp * 1e-9 + self.params["trajectory.start_s"]
            )
        # A state the simulator re-sends (same stamp) is answered again: with dt = 0 the
        # step is the same computation and changes no state of the controller.
        # A state still waiting for its wrench is superseded by a newer one (counted, in
        # this turn or from an earlier one: it is never answered).
        if self._pending_state is not None and self._pending_state[0] != stamp:
            self.skipped_late_states += 1
        self._pending_state = (stamp, q, dq)
        self._pending_since = time.monotonic()
        self._newest_state_ns = stamp
        return True

    def _take_resets(self) -> None:
        """Take the simulator's reset announcements. One is trusted only while the
        simulator node is the topic's one publisher (a second publisher on it is refused,
        ``reset_untrusted``), and arms one restart if there is anything to restart."""
        while (data := self.inputs.take(2)) is not None:
            try:
                count = cdr.uint32_field(data, "reset announcement")
            except contract.ContractError as exc:
                self.rejected.add(f"reset_{exc.kind}", str(exc))
                continue
            nodes = [p.node_name for p in self.get_publishers_info_by_topic(self._resets_topic)]
            if nodes != [contract.SIM_NODE]:
                self.rejected.add(
                    "reset_untrusted",
                    f"reset {count} announced on "
                    f"{self._resets_topic}, published by {nodes}, not by "
                    f"{contract.SIM_NODE} alone",
                )
                continue
            self.get_logger().info(f"the simulator announced reset {count}")
            self._reset_announced = self._last_t_ns is not None

    def _sim_time_ns(self) -> int:
        """The node's clock (simulation time from /clock) [ns], as get_clock().now() reads
        it but without building a Time object: a cost paid for every state."""
        handle = self.get_clock().handle
        with handle:  # rclpy's guard against the clock being destroyed meanwhile
            return handle.get_now().nanoseconds

    def _try_step(self) -> None:
        """Answer the pending state, unless the wrench of its own stamp is still on its way
        from a sensor that stamps as the states do (at most WRENCH_WAIT_S): the lockstep
        simulation keeps its exact pairing. Any other sensor is not waited for."""
        if self._pending_state is None:
            return
        if (
            self._wrench_synced
            and self._wrench_last_ns < self._pending_state[0]
            and time.monotonic() - self._pending_since < WRENCH_WAIT_S
        ):
            return
        self._step(*self._pending_state)

    def _restart(self, stamp: int) -> None:
        """Simulation time went back (the simulator was reset): start over."""
        self.get_logger().info(
            f"simulation time went back to {stamp * 1e-9:.3f} s: restarting filter and trajectory"
        )
        self._reset_announced = False
        self.core.restart(stamp)

    # -- the control step --------------------------------------------------------------
    def _step(self, stamp: int, q: np.ndarray, dq: np.ndarray) -> None:
        t0 = time.perf_counter()
        self._pending_state = None
        out = self.core.step(stamp, q, dq)
        if self.core.tare_result is not None and not self._tare_done.is_set():
            self._tare_done.set()
        if out is None:
            return
        parts, target, limited = out.parts, out.target, out.tau
        # serialized in place (ric_msgs_py.cdr): no message object for rclpy to convert
        self.pub_cmd.publish(self._cmd_writer.write(stamp, effort=limited))
        compute_us = (time.perf_counter() - t0) * 1e6
        self._compute_us[self._compute_n % COMPUTE_WINDOW] = compute_us
        self._compute_n += 1
        self.steps += 1
        self._last_valid_wall = time.monotonic()
        if self.params["publish_internals"]:
            self._publish_internals(stamp, parts, target, limited, compute_us)

    def _publish_internals(self, stamp, parts, target, tau_sent, compute_us) -> None:
        """The step's quantities on /ric_controller/*; a topic nobody subscribes to is
        skipped (building its message would cost the loop time for no reader)."""
        labels = self.task.labels
        if self.pub_task.get_subscription_count():
            self._publish_task(stamp, parts, target, labels)
        if self.pub_force.get_subscription_count():
            self.pub_force.publish(self._internals.force(stamp, self._f_filtered))
        if self.pub_torques.get_subscription_count():
            self.pub_torques.publish(self._internals.torques(stamp, tau_sent, parts))
        if self.pub_compute.get_subscription_count():
            self.pub_compute.publish(Float64(data=compute_us))

    def _publish_task(self, stamp, parts, target, labels) -> None:
        self.pub_task.publish(self._internals.task_state(stamp, parts, target))

    # -- diagnostics (node_diagnostics: the values, the verdict) -----------------------
    def diagnostics_values(self) -> dict:
        """What /diagnostics reports but the window's rates. What the control path changes
        is read under the lock at one instant (plain reads and one copy of the compute
        times); the percentiles are computed while it goes on."""
        with self.lock:
            snap = {
                "compute_us": self._compute_us[: min(self._compute_n, COMPUTE_WINDOW)].copy(),
                "rejected": dict(self.rejected),
                "steps": self.steps,
                "skipped_late_states": self.skipped_late_states,
                "non_finite_torques": self.non_finite_torques,
                "clamped_torques": self.clamped_torques,
                "rate_limited_torques": self.rate_limited_torques,
                "last_valid_wall": self._last_valid_wall,
                "mode": self.gains.mode,
                "blending": self.blend is not None,
                "input_timeout_s": self.params["input_timeout_s"],
                "force_fallback_steps": self.force_fallback_steps,
            }
        return report_values(snap, self.achieved_rate)

    def _publish_diagnostics(self) -> None:
        # Not under the lock as a whole (diagnostics_values takes it for its copies): on
        # cold caches a report takes up to a millisecond, longer than a control step.
        now = time.monotonic()
        values = self.diagnostics_values()
        # the rate from this report's own step count (read with the rest under the lock)
        t0, n0 = self._rate_window
        self.achieved_rate = (values["steps"] - n0) / max(now - t0, 1e-9)
        self._rate_window = (now, values["steps"])
        values["achieved_rate_hz"] = f"{self.achieved_rate:.1f}"
        level, message, rates = report_verdict(self._window, values, now)
        values.update(rates)
        self.pub_diag.publish(
            self._report.fill(level, message, values, self.get_clock().now().to_msg())
        )

    def destroy_node(self):
        self.inputs.destroy()
        return super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run_control_node(
        ControllerNode,
        contract.CONTROLLER_NODE,
        argv,
        lambda: [
            *shared_params(),
            *(s for s in controller_params(4) if s is not GRAVITY_COMPENSATION),
        ],
        __doc__.split("\n\n")[0],
    )
