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
so the torque has no jump.

The node is this module and its parts, one concern each (mixins of
:class:`ControllerNode`): this module wires it (parameters, publishers, subscriptions)
and runs the control path (state in, torque out); :mod:`ric_controller.node_io` checks
what comes in on that path (a bad message refused and counted) and serializes what goes
out; :mod:`ric_controller.node_targets` serves the live targets, ~/tare and
~/start_turn; :mod:`ric_controller.node_diagnostics` keeps the compute times and
publishes /diagnostics. The parameter table, the model built from it and the checks of
a change are in :mod:`ric_controller.node_params`.

Threads: the control path (state and wrench in, torque out) runs in the process's main
thread on its own wait set (:class:`~ric_msgs_py.process.ControlInputs`); parameters,
services, the diagnostics timer and the simulation clock are served by an executor in a
second thread, under ``self.lock``.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt32

import ric_msgs_py as contract
from ric_msgs_py.description import publish_robot_description
from ric_msgs_py.params import ParameterConfigError, declare, fill_defaults, resolve_joint_maps
from ric_msgs_py.process import ControlInputs, run_control_node
from ric_msgs_py.robot import joint_maps_of

from .core import ControllerCore, check_params, computed_defaults
from .node_diagnostics import ControllerReports, guard_event_messages
from .node_io import ControllerIO, InternalsWriter
from .node_params import (
    GRAVITY_COMPENSATION,
    arm_params,
    check_request,
    controller_params,
    model_from_params,
    request_values,
    shared_params,
    shared_values,
)
from .node_targets import ControllerTargets
from .setup_checks import setup_warnings

# Names other modules take from here (the in-process run, the tests).
__all__ = [
    "ControllerNode",
    "InternalsWriter",
    "controller_params",
    "main",
    "model_from_params",
    "shared_params",
]

# Wall-clock time a state waits for the wrench of its own stamp, while the sensor stamps
# its wrenches as the states (the simulator publishes a step's wrench just before its
# state: it is in flight). Generous, so that a loaded machine does not change a lockstep
# result; paid once when such a sensor stops (then it is no longer waited for: in realtime
# the simulator's watchdog brakes meanwhile). A sensor on its own clock is never waited for.
WRENCH_WAIT_S = 0.5


def _core_attribute(name: str, doc: str) -> property:
    """The node's view of its core's ``name``."""
    return property(
        lambda self: getattr(self.core, name),
        lambda self, value: setattr(self.core, name, value),
        doc=doc,
    )


class ControllerNode(ControllerIO, ControllerTargets, ControllerReports, Node):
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
        # weight: {joint1: ..} as the array, in the arm's order
        given = {k: v.value for k, v in self._parameter_overrides.items()}
        resolve_joint_maps(self, joint_maps_of(given))
        # the arm first: its robot folder gives the other shared parameters their defaults
        shared = shared_values(lambda specs: declare(self, specs))
        self.model = model_from_params(shared)
        self.specs = {s.name: s for s in arm_params(shared, self.model) if s.name not in shared}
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
        for warning in setup_warnings(self.model, params):
            self.get_logger().warning(warning)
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
        self.pub_guard = self.create_publisher(
            DiagnosticArray, rel(contract.GUARD_EVENTS), contract.GUARD_QOS
        )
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
        self._serve_targets()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)

        self.steps = 0
        self._pending_state = None  # (stamp_ns, q, dq)
        self._pending_since = 0.0  # monotonic time the pending state came
        self._init_io(command_order)
        self._init_reports()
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

    # -- the control path (the main thread) -------------------------------------------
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
        if self.core.guard.events:  # a trip (rare): its event (/diagnostics: next report)
            self._publish_guard_events()
        if out is None:
            return
        parts, target, limited = out.parts, out.target, out.tau
        # serialized in place (ric_msgs_py.cdr): no message object for rclpy to convert
        self.pub_cmd.publish(self._cmd_writer.write(stamp, effort=limited))
        compute_us = (time.perf_counter() - t0) * 1e6
        self._record_compute(compute_us)
        self.steps += 1
        self._last_valid_wall = time.monotonic()
        if self.params["publish_internals"]:
            self._publish_internals(stamp, parts, target, limited, compute_us)

    def _publish_guard_events(self) -> None:
        """The guard's new events on /ric_controller/guard, stamped with their state's
        stamp."""
        for msg in guard_event_messages(self.core.guard):
            self.pub_guard.publish(msg)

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
