"""The ``ric_controller`` node: RIC torques from the simulator's state, event-driven.

Subscribes /joint_states and /ft_sensor/wrench; for every state (paired with the wrench
of the same stamp when it comes) computes one torque with :func:`compute_torque` and
publishes /effort_commands stamped with the state it answers. Publishes what it computed
on /ric_controller/* and /diagnostics at 1 Hz (wall clock). Runs on simulation time: the
state's stamp is the time of the law and of the trajectory.

Parameters come from a ROS 2 params file and can be changed while running; every change is
validated as a whole before anything changes, and accepted gain, weight, θ_d and mode
changes reach the law through a first-order blend (time constant ``gain_blend_tau_s``)
so the torque has no jump.

Threads: the control path (state and wrench in, torque out) runs in the process's main
thread on its own wait set (:class:`~ric_msgs_py.process.ControlInputs`); parameters,
services, the diagnostics timer and the simulation clock are served by an executor in a
second thread, under ``self.lock``.
"""

from __future__ import annotations

import math
import threading
import time
from array import array
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_msgs_py import cdr
from ric_msgs_py.diagnostics import OK, WARN, DiagnosticsReport
from ric_msgs_py.fastnp import all_true, any_true
from ric_msgs_py.params import ParameterConfigError, ParamSpec, declare
from ric_msgs_py.process import ControlInputs, locked, run_control_node

from .law import MODES, ControlState, Gains, Target, compute_torque
from .model import RobotModel
from .task import PolarTask
from .trajectory import CrankTrajectory

# A state stamped further ahead than this of both /clock and the newest state accepted
# is refused (a fault or an attack). Both, because /clock comes at a lower rate than the
# states and through the executor thread, so on a loaded machine it can lag the states by
# many steps; and a margin of a second, because a controller that stalled finds the next
# state queued far ahead of the last one it took.
FUTURE_TOLERANCE_NS = 1_000_000_000
MAX_WRENCH_LAG_NS = 50_000_000
COMPUTE_WINDOW = 1000  # compute times behind /diagnostics' percentiles: the last steps
GAIN_PARAMS = ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des", "weight")
TORQUE_PARTS = ("tau", "tau_effector", "tau_comp", "tau_joint")


def shared_params():
    # Imported here so the controller does not depend on the simulator package at import.
    from ric_sim.node import SHARED_PARAMS

    return SHARED_PARAMS


def controller_params(m: int = 4) -> tuple[ParamSpec, ...]:
    """The controller's own parameters for an arm of m joints (task: polar, l = 2)."""
    return (
        ParamSpec("mode", "ric", "Control law: conventional (eq. 3-5), ric (eq. 6-7 with the "
                  "projector of eq. 16) or consistent (eq. 6-7 with the dynamically "
                  "consistent projector).", choices=MODES),
        ParamSpec("M_e", [2.25e-3, 0.1], "Target end-effector inertia, diagonal in polar "
                  "coordinates (phi [kg m^2], r [kg]).", length=2, low=0.0),
        ParamSpec("B_e", [0.45, 2.0], "Target end-effector damping, diagonal (phi [Nms/rad], "
                  "r [Ns/m]).", length=2, low=0.0),
        ParamSpec("K_e", [22.5, 10.0], "Target end-effector stiffness, diagonal (phi "
                  "[Nm/rad], r [N/m]).", length=2, low=0.0),
        ParamSpec("M_j_des", [0.001, 0.0001, 0.0001, 0.001][:m] + [0.0001] * (m - 4),
                  "Desired joint inertia M_j*, diagonal [kg m^2].", length=m, low=0.0),
        ParamSpec("B_j_des", [2.0, 0.2, 0.2, 2.0][:m] + [0.2] * (m - 4),
                  "Desired joint damping B_j*, diagonal [Nms/rad].", length=m, low=0.0),
        ParamSpec("K_j_des", [1000.0, 100.0, 100.0, 1000.0][:m] + [100.0] * (m - 4),
                  "Desired joint stiffness K_j*, diagonal [Nm/rad].", length=m, low=0.0),
        ParamSpec("weight", [50.0, 1.0, 1.0, 50.0][:m] + [1.0] * (m - 4),
                  "Weighting W of eq. (13), diagonal, > 0: a larger weight keeps more of that "
                  "joint's desired impedance.", length=m, low=0.0),
        ParamSpec("q_d_deg", [], "Desired joint posture theta_d [deg]. Unset: the initial "
                  "joint angles.", length=m, allow_empty=True),
        ParamSpec("trajectory.t_f", 2.0, "Duration of one crank turn, eq. (19) [s]; used "
                  "from the next turn on.", 0.05, 600.0),
        ParamSpec("trajectory.turns", 1.0, "Turns per trajectory (negative: clockwise); used "
                  "from the next turn on.", -100.0, 100.0),
        ParamSpec("trajectory.start_s", 0.0, "Simulation time at which the first turn "
                  "starts [s].", 0.0, 1e6, read_only=True),
        ParamSpec("force_filter_tau_s", 0.05, "Time constant of the first-order low-pass on "
                  "the measured force [s] (0: unfiltered; DESIGN.md explains why an "
                  "unfiltered force destabilises this loop).", 0.0, 10.0),
        ParamSpec("gain_blend_tau_s", 0.05, "Time constant of the blend from old to new gains "
                  "and mode after a parameter change [s] (0: immediate).", 0.0, 10.0),
        ParamSpec("singularity_damping", 1e-6, "Damped least squares: lambda^2 added to every "
                  "task-space matrix that is inverted.", 0.0, 1.0),
        ParamSpec("torque_limits", [], "Limit of each commanded torque [Nm]. Unset: the "
                  "URDF's effort limits.", length=m, allow_empty=True, low=0.0),
        ParamSpec("max_torque_step", 20.0, "Largest change of a commanded torque from one "
                  "control step to the next [Nm]; 0 turns the rate limit off.", 0.0, 1e4),
        ParamSpec("input_timeout_s", 0.1, "Wall-clock time without a valid state after which "
                  "the controller reports a stale state in /diagnostics [s].", 1e-3, 60.0),
        ParamSpec("max_state_lag_s", 0.001, "A state older than the newest simulation time "
                  "on /clock by more than this is skipped, not answered: in realtime a "
                  "controller that fell behind catches up instead of answering old states "
                  "[s].", 0.0, 10.0),
        ParamSpec("publish_internals", True, "Publish the computed quantities on "
                  "/ric_controller/* (task state, force, torque parts, compute time); a "
                  "topic nobody subscribes to is skipped."),
    )


def format_errors(errors: list[tuple[str, str]]) -> str:
    return "; ".join(r if n == "gains" else f"{n}: {r}" for n, r in errors)


@dataclass
class _Blend:
    """A first-order transition from ``old`` gains/mode and ``old_q_d`` to the live target."""

    old: Gains
    old_q_d: np.ndarray
    started_ns: int


class ControllerNode(Node):
    """RIC controller node (see module docstring)."""

    def __init__(self, **node_kwargs) -> None:
        overrides = node_kwargs.pop("parameter_overrides", None) or []
        if not any(p.name == "use_sim_time" for p in overrides):
            overrides = [*overrides, Parameter("use_sim_time", value=True)]
        super().__init__(contract.CONTROLLER_NODE, parameter_overrides=overrides,
                         **node_kwargs)
        shared = declare(self, shared_params())
        from ric_sim.node import package_urdf

        try:
            self.model = RobotModel(shared["urdf_path"] or package_urdf(), "ee",
                                    friction=shared["friction"])
        except (ValueError, RuntimeError) as exc:
            raise ParameterConfigError("urdf_path", str(exc)) from None
        m = self.model.m
        self.specs = {s.name: s for s in controller_params(m)}
        self.params = declare(self, self.specs.values())
        self.params.update(shared)
        self.arm_joints = list(self.model.joint_names)
        self.q0 = np.deg2rad(shared["initial_joint_angles_deg"])
        p0 = self.model.evaluate(self.q0, np.zeros(m)).p
        radius = shared["crank.radius"]
        centre = (np.array(shared["crank.centre"]) if shared["crank.centre"]
                  else p0[:2] + np.array([radius, 0.0]))
        self.task = PolarTask(centre)
        self.phi_initial = self.task.coordinates(p0, math.pi)[0]
        self.radius = radius
        self._x_previous = self._x_start()
        errors = self._check(self.params)
        if errors:
            raise ParameterConfigError(*errors[0])
        self.gains = self._gains_from(self.params)  # live target
        self.q_d = self._q_d_from(self.params)
        self.blend: _Blend | None = None
        self.limits = self._limits_from(self.params)
        self.trajectory = self._new_trajectory(self.phi_initial,
                                               self.params["trajectory.start_s"])
        self._max_lag_ns = round(self.params["max_state_lag_s"] * 1e9)
        # Held by the control path while it works, and by every executor callback.
        self.lock = threading.RLock()
        # Validation reads only; applying takes the lock for the swap alone.
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self.pub_cmd = self.create_publisher(JointState, contract.EFFORT_COMMANDS,
                                             contract.COMMAND_QOS)
        t = contract.CONTROLLER_TOPICS
        q = contract.STATE_PUB_QOS
        self.pub_task = self.create_publisher(JointState, t["task_state"], q)
        self.pub_force = self.create_publisher(WrenchStamped, t["force"], q)
        self.pub_torques = self.create_publisher(JointState, t["torques"], q)
        self.pub_compute = self.create_publisher(Float64, t["compute_time"], q)
        self.pub_diag = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, 10)
        self.inputs = ControlInputs(self, [
            (JointState, contract.JOINT_STATES, contract.CONTROL_QOS),
            (WrenchStamped, contract.WRENCH, contract.CONTROL_QOS)], raw=True)
        self.create_service(Trigger, "~/start_turn",
                            locked(self.lock, self._on_start_turn))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)

        self.rejected = contract.Rejections(self.get_logger(), "input")
        self.skipped_late_states = 0
        self.steps = 0
        self.non_finite_torques = 0
        self.clamped_torques = 0
        self.rate_limited_torques = 0
        self._last_tau = np.zeros(self.model.m)
        self._tau_before = self._last_tau
        self._pending_state = None  # (stamp_ns, q, dq)
        self._newest_state_ns = None  # stamp of the newest state accepted
        self._wrench = None  # (stamp_ns, force (3,))
        self._f_filtered = np.zeros(3)
        self._last_t_ns = None
        self._last_valid_wall = time.monotonic()
        self._compute_us = np.full(COMPUTE_WINDOW, np.nan)  # ring of the last steps' [µs]
        self._compute_n = 0
        self._rate_window = (time.monotonic(), 0)
        self.achieved_rate = 0.0
        self._part_names = [f"{part}.{j}" for part in TORQUE_PARTS for j in self.arm_joints]
        self._cmd_writer = cdr.JointStateWriter(self.arm_joints, counts=(0, 0, m))
        self._report = DiagnosticsReport(f"{contract.CONTROLLER_NODE}: loop", "ric")
        self.get_logger().info(
            f"mode {self.gains.mode}, crank centre {np.round(centre, 4).tolist()} m, "
            f"radius {radius} m, turn of {self.params['trajectory.t_f']} s from "
            f"t = {self.params['trajectory.start_s']} s")
        # Status at once instead of a second later; and the first report, several times
        # slower than the next ones (code run for the first time), is not paid in the loop.
        self._publish_diagnostics()

    # -- parameters --------------------------------------------------------------------
    def _gains_from(self, p: dict) -> Gains:
        return Gains.from_diagonals(p["M_e"], p["B_e"], p["K_e"], p["M_j_des"], p["B_j_des"],
                                    p["K_j_des"], p["weight"], mode=p["mode"],
                                    damping=p["singularity_damping"])

    def _q_d_from(self, p: dict) -> np.ndarray:
        return np.deg2rad(p["q_d_deg"]) if p["q_d_deg"] else self.q0.copy()

    def _limits_from(self, p: dict) -> np.ndarray:
        return (np.array(p["torque_limits"], float) if p["torque_limits"]
                else self.model.effort_limits.copy())

    def _check(self, p: dict) -> list[tuple[str, str]]:
        """Every (parameter, reason) that makes ``p`` unusable; ``gains`` stands for a
        reason that concerns the gains together (its text names the matrix)."""
        errors = [(name, reason) for name, spec in self.specs.items()
                  if (reason := spec.check(p[name]))]
        if not errors:
            try:
                self._gains_from(p)
            except ValueError as exc:
                errors += [("gains", e) for e in str(exc).split("; ")]
        return errors

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate the whole request (no side effects here)."""
        candidate = dict(self.params)
        for prm in params:
            if prm.name == "use_sim_time":
                continue
            if prm.name not in self.specs:
                if prm.name in candidate:  # shared, read-only by descriptor
                    return SetParametersResult(successful=False,
                                               reason=f"{prm.name}: read-only")
                continue
            value = prm.value
            if self.specs[prm.name].kind == "float[]" and value is not None:
                value = list(value)
            candidate[prm.name] = [] if value is None else value
        errors = self._check(candidate)
        if errors:
            return SetParametersResult(successful=False, reason=format_errors(errors))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted request: the law blends toward the new values. The new gains
        are built first; the control path waits only for the swap."""
        changed, new_params = set(), dict(self.params)
        for prm in params:
            if prm.name in self.specs:
                value = prm.value
                if self.specs[prm.name].kind == "float[]":
                    value = [] if value is None else list(value)
                new_params[prm.name] = value
                changed.add(prm.name)
        law_changed = bool(changed & {*GAIN_PARAMS, "mode", "singularity_damping", "q_d_deg"})
        gains = self._gains_from(new_params) if law_changed else None
        q_d = self._q_d_from(new_params) if law_changed else None
        limits = self._limits_from(new_params) if "torque_limits" in changed else None
        with self.lock:
            if law_changed:
                now = self._last_t_ns or 0
                # Start from where the law is now (possibly mid-way through a blend).
                self.blend = _Blend(old=self._blended_gains(now),
                                    old_q_d=self._blended_q_d(now), started_ns=now)
                self.gains, self.q_d = gains, q_d
            if limits is not None:
                self.limits = limits
            self.params = new_params
            self._max_lag_ns = round(self.params["max_state_lag_s"] * 1e9)
        self.get_logger().info("parameters changed: " + ", ".join(sorted(changed)))

    # -- blending ----------------------------------------------------------------------
    def _alpha(self, t_ns: int) -> float:
        """Blend weight of the new values, 0 → 1 (first order, rate independent)."""
        if self.blend is None:
            return 1.0
        tau = self.params["gain_blend_tau_s"]
        if tau <= 0:
            return 1.0
        a = 1.0 - math.exp(-max(0, t_ns - self.blend.started_ns) * 1e-9 / tau)
        return 1.0 if a > 0.9999 else a

    def _blended_gains(self, t_ns: int) -> Gains:
        a = self._alpha(t_ns)
        if a >= 1.0:
            return self.gains
        old, new = self.blend.old, self.gains
        return Gains.trusted(  # convex combinations of valid gains are valid
            **{k: (1 - a) * getattr(old, k) + a * getattr(new, k) for k in GAIN_PARAMS},
            mode=new.mode, damping=(1 - a) * old.damping + a * new.damping)

    def _blended_q_d(self, t_ns: int) -> np.ndarray:
        a = self._alpha(t_ns)
        if a >= 1.0 or self.blend is None:
            return self.q_d
        return (1 - a) * self.blend.old_q_d + a * self.q_d

    # -- trajectory --------------------------------------------------------------------
    def _new_trajectory(self, phi_0: float, t_start: float) -> CrankTrajectory:
        return CrankTrajectory(phi_0=phi_0, r_0=self.radius,
                               t_f=self.params["trajectory.t_f"],
                               turns=self.params["trajectory.turns"], t_start=t_start)

    def _on_start_turn(self, request, response):
        t = (self._last_t_ns or 0) * 1e-9
        x_d, _, _ = self.trajectory.sample(t)
        self.trajectory = self._new_trajectory(float(x_d[0]), t)
        response.success = True
        response.message = (f"turn of {self.trajectory.turns:g} in {self.trajectory.t_f:g} s "
                            f"from phi = {math.degrees(x_d[0]):.1f} deg at t = {t:.3f} s")
        self.get_logger().info(response.message)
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
        ready = self.inputs.wait(max_wait_s,
                                 (0,) if self._pending_state is None else (0, 1))
        with self.lock:
            if not ready:
                while self._take_wrench():
                    pass
            # States are drained to the newest; wrenches are taken until the one of the
            # newest state's stamp (a take that finds nothing costs as much as one that
            # finds a message, so no take beyond that). Not "until one at least as new":
            # a wrench stamped ahead (a refused state's, say) must not hide the right one.
            if 0 in ready:
                newest = None
                while (msg := self.inputs.take(0)) is not None:
                    if self._accept_state(msg):
                        if newest is not None and self._pending_state[0] != newest:
                            self.skipped_late_states += 1
                        newest = self._pending_state[0]
            while self._pending_state is not None and (
                    self._wrench is None or self._wrench[0] != self._pending_state[0]):
                if not self._take_wrench():
                    break
            self._try_step()

    def _take_wrench(self) -> bool:
        msg = self.inputs.take(1)
        if msg is None:
            return False
        self._on_wrench(msg)
        return True

    def _on_wrench(self, data: bytes) -> None:
        """One serialized wrench: validate, keep it or count why not."""
        try:
            stamp, force = contract.parse_wrench_cdr(data)
        except contract.ContractError as exc:
            self.rejected.add(f"wrench_{exc.kind}", str(exc))
            return
        self._wrench = (stamp, force)

    def _accept_state(self, data: bytes) -> bool:
        """Validate a serialized state; a good one becomes the pending state (True)."""
        try:
            stamp, q, dq, _ = contract.parse_joint_state_cdr(data, self.arm_joints)
        except contract.ContractError as exc:
            self.rejected.add(f"state_{exc.kind}", str(exc))
            return False
        now = self._sim_time_ns()
        known = max(now, self._newest_state_ns or 0)
        if known > 0 and stamp > known + FUTURE_TOLERANCE_NS:
            self.rejected.add("state_future_stamp", f"stamp {stamp * 1e-9:.3f} s is ahead of the "
                                               f"simulation clock ({now * 1e-9:.3f} s) and "
                                               "of the last state")
            return False
        if self._last_t_ns is not None and stamp < self._last_t_ns:
            if stamp != 0:
                self.rejected.add("state_past_stamp", f"stamp {stamp * 1e-9:.3f} s is older than "
                                                 f"the last state ({self._last_t_ns * 1e-9:.3f}"
                                                 " s)")
                return False
            self._restart(stamp)  # the simulator was reset to t = 0
        elif stamp < now - self._max_lag_ns:
            self.skipped_late_states += 1
            return False
        # A state the simulator re-sends (same stamp) is answered again: with dt = 0 the
        # step is the same computation and changes no state of the controller.
        # A state still waiting for its wrench is superseded by a newer one.
        self._pending_state = (stamp, q, dq)
        self._newest_state_ns = stamp
        return True

    def _sim_time_ns(self) -> int:
        """The node's clock (simulation time from /clock) [ns], as get_clock().now() reads
        it but without building a Time object: a cost paid for every state."""
        handle = self.get_clock().handle
        with handle:  # rclpy's guard against the clock being destroyed meanwhile
            return handle.get_now().nanoseconds

    def _try_step(self) -> None:
        """Answer the pending state with the wrench of the same stamp; do not wait for it
        if the newest wrench is more than MAX_WRENCH_LAG_NS older (a simulator without
        force sensing)."""
        if self._pending_state is None:
            return
        stamp = self._pending_state[0]
        if self._wrench is None or self._wrench[0] == stamp \
                or self._wrench[0] < stamp - MAX_WRENCH_LAG_NS:
            self._step(*self._pending_state)

    def _restart(self, stamp: int) -> None:
        """Simulation time went back (the simulator was reset): start over."""
        self.get_logger().info(f"simulation time went back to {stamp * 1e-9:.3f} s: "
                               "restarting filter and trajectory")
        self._f_filtered = np.zeros(3)
        self._last_t_ns = None
        self._wrench = None
        self.blend = None
        self._last_tau = np.zeros(self.model.m)
        self.trajectory = self._new_trajectory(self.phi_initial,
                                               self.params["trajectory.start_s"])
        self._x_previous = self._x_start()

    def _x_start(self) -> np.ndarray:
        """The measured X the first step continues from: the initial posture's."""
        return np.array((self.phi_initial, self.radius))

    # -- the control step --------------------------------------------------------------
    def _step(self, stamp: int, q: np.ndarray, dq: np.ndarray) -> None:
        t0 = time.perf_counter()
        self._pending_state = None
        force = self._wrench[1] if self._wrench is not None else np.zeros(3)
        dt = 0.0 if self._last_t_ns is None else (stamp - self._last_t_ns) * 1e-9
        tau_f = self.params["force_filter_tau_s"]
        if self._last_t_ns is None or tau_f <= 0:
            self._f_filtered = force.copy() if tau_f <= 0 else self._f_filtered
        else:
            self._f_filtered += (force - self._f_filtered) * (1.0 - math.exp(-dt / tau_f))
        t = stamp * 1e-9
        x_d, dx_d, ddx_d = self.trajectory.sample(t)
        m = self.model.m
        gains = self._blended_gains(stamp)
        target = Target(x_d, dx_d, ddx_d, self._blended_q_d(stamp), np.zeros(m), np.zeros(m))
        state = ControlState(q, dq, self._f_filtered)
        try:
            # φ continuous from the last measurement: a crank that fell more than π behind
            # its target is behind, not ahead (the branch nearest φ_d would say ahead).
            parts = compute_torque(state, target, gains, self.model, self.task,
                                   self._x_previous)
            a = self._alpha(stamp)
            if a < 1.0 and self.blend.old.mode != gains.mode:
                # Mode change: blend the torques of the two laws.
                old_law = Gains.trusted(**{k: getattr(gains, k) for k in GAIN_PARAMS},
                                        mode=self.blend.old.mode, damping=gains.damping)
                old_parts = compute_torque(state, target, old_law, self.model, self.task,
                                           self._x_previous)
                for name in TORQUE_PARTS:
                    setattr(parts, name, (1 - a) * getattr(old_parts, name)
                            + a * getattr(parts, name))
            elif a >= 1.0:
                self.blend = None
        except (ValueError, FloatingPointError) as exc:
            self.rejected.add("law", str(exc))
            return
        self._x_previous = parts.x
        tau = parts.tau
        if not all_true(np.isfinite(tau)):
            self.non_finite_torques += 1
            self.get_logger().error("the law produced a non-finite torque; nothing sent",
                                    throttle_duration_sec=1.0)
            return
        # np.minimum/maximum and any_true(a != b): the same as np.clip and np.array_equal
        # here, in a third of the time (no Python wrapper), which counts in the per-step path
        limited = np.minimum(np.maximum(tau, -self.limits), self.limits)
        if any_true(limited != tau):
            self.clamped_torques += 1
        step = self.params["max_torque_step"]
        if step > 0:
            # A re-sent state is answered from the same previous torque as the first time.
            prev = self._tau_before if stamp == self._last_t_ns else self._last_tau
            self._tau_before = prev
            moved = prev + np.minimum(np.maximum(limited - prev, -step), step)
            if any_true(moved != limited):
                self.rate_limited_torques += 1
            limited = moved
        self._last_tau = limited
        self._last_t_ns = stamp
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
            self.pub_force.publish(contract.wrench_msg(stamp, self._f_filtered))
        if self.pub_torques.get_subscription_count():
            values = np.concatenate([tau_sent, parts.tau_effector, parts.tau_comp,
                                     parts.tau_joint])
            msg = JointState()
            msg.header.stamp = contract.ns_to_stamp(stamp)
            msg.name = self._part_names
            msg.effort = array("d", values)
            self.pub_torques.publish(msg)
        if self.pub_compute.get_subscription_count():
            self.pub_compute.publish(Float64(data=compute_us))

    def _publish_task(self, stamp, parts, target, labels) -> None:
        self.pub_task.publish(contract.joint_state_msg(
            stamp, [*labels, *(f"{n}_d" for n in labels), *(f"d{n}" for n in labels)],
            [*parts.x, *target.x_d, *parts.dx],
            [*parts.xdot, *target.dx_d, *(parts.xdot - target.dx_d)],
            [*parts.f_task, *target.ddx_d, *np.zeros(len(labels))]))

    # -- diagnostics -------------------------------------------------------------------
    def diagnostics_values(self) -> dict:
        """What /diagnostics reports. Only the copies of what the control path changes in
        place are taken under the lock; the percentiles are computed while it goes on."""
        with self.lock:
            us = self._compute_us[:min(self._compute_n, COMPUTE_WINDOW)].copy()
            rejected = dict(self.rejected)
        # also with no step yet (0.0): the start-up report runs np.percentile's code for
        # the first time, ten times slower than later, before the loop instead of in it
        p50, p99 = np.percentile(us if us.size else np.zeros(1), [50, 99])
        stale = time.monotonic() - self._last_valid_wall
        return {
            "mode": self.gains.mode, "steps": self.steps,
            "achieved_rate_hz": f"{self.achieved_rate:.1f}",
            "compute_us_p50": f"{p50:.1f}", "compute_us_p99": f"{p99:.1f}",
            "rejected_inputs": sum(rejected.values()),
            **{f"rejected_{k}": v for k, v in sorted(rejected.items())},
            "skipped_late_states": self.skipped_late_states,
            "non_finite_torques": self.non_finite_torques,
            "clamped_torques": self.clamped_torques,
            "rate_limited_torques": self.rate_limited_torques,
            "state_age_s": f"{stale:.3f}",
            "stale_state": stale > self.params["input_timeout_s"],
            "blending": self.blend is not None,
        }

    def _publish_diagnostics(self) -> None:
        # Not under the lock as a whole (diagnostics_values takes it for its copies): on
        # cold caches a report takes up to a millisecond, longer than a control step.
        now = time.monotonic()
        t0, n0 = self._rate_window
        self.achieved_rate = (self.steps - n0) / max(now - t0, 1e-9)
        self._rate_window = (now, self.steps)
        values = self.diagnostics_values()
        level, message = OK, "running"
        if values["stale_state"]:
            level = WARN
            message = (f"no valid state for {values['state_age_s']} s: sending nothing "
                       "(the simulator's watchdog brakes the arm)")
        self.pub_diag.publish(self._report.fill(level, message, values,
                                                self.get_clock().now().to_msg()))

    def destroy_node(self):
        self.inputs.destroy()
        return super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run_control_node(ControllerNode, contract.CONTROLLER_NODE, argv)
