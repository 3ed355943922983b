"""The ``ric_sim`` node: steps the pybullet world of an arm and speaks the topic contract.

Publishes /clock, /joint_states (the controlled joints, then the held joints, then the
crank joint in the crank environment; effort = the torque the motors applied),
/ft_sensor/wrench (with a probe: what the flange exerts on the probe, frame ``ric_probe``;
else in the crank the force the end-effector exerts on it, else zero, frame ``world``),
~/disturbance (with ``disturbance.link``: the force pushing it, frame ``world``) and
/diagnostics; subscribes /effort_commands; serves ~/reset (std_srvs/Trigger).

Modes:
    lockstep  publish the state of step k, wait for the command whose stamp is that of
              step k, then step. Until a controller has answered once (after start or
              reset) the node waits and re-publishes the state; after that, a command that
              does not come within ``deadline_s`` (wall clock) is a missed deadline and the
              step applies ``fallback``.
    realtime  step on a wall-clock schedule at ``rate_hz`` with the newest valid command
              (zero-order hold); a command older than ``watchdog_s`` (simulation time since
              the state it answers) is dropped and zero torque applied: friction brakes. A
              step whose state's answer has not come by the next tick is a missed deadline
              (the arm keeps the previous command for one more period, as a real drive does);
              a tick that starts more than a fifth of a period late is a late tick (the
              schedule starts again from it, so the controller always has a whole period).

Commands: ``command_interface: joint_state`` (above) or ``forward_effort``, as a ros2_control
JointGroupEffortController takes them (std_msgs/Float64MultiArray on ``command_topic``, in
the order of ``command_joints``; realtime only): a message of the wrong size or with a
non-finite value is dropped and counted, and zero torque is applied once no command came
for ``command_timeout_s`` (wall clock) instead of the ``watchdog_s`` rule. A forward
command has no stamp: which state it answered comes from the controller's stamped records
of what it sent (``ric_controller/torques``, taken while it publishes them), and a step
that applied a late answer is a missed deadline (:class:`~ric_sim.node_io.LateAnswers`).
Every topic name is relative, so the node's namespace moves them; ``publish_clock:
false`` leaves /clock out.

Threads: the control path (commands in, stepping, states out) runs in the process's main
thread on its own wait set (:class:`~ric_msgs_py.process.ControlInputs`); parameters,
services and the diagnostics timer are served by an executor in a second thread, under
``self.lock``.

The node is this module and its parts, one concern each (mixins of :class:`SimNode`):
this module wires it (parameters, publishers, subscriptions, services) and steps the
world (lockstep or realtime, ~/start, ~/reset); :mod:`ric_sim.node_io` publishes the
state and checks the commands that come in (a bad one dropped and counted);
:mod:`ric_sim.node_diagnostics` keeps the latencies and missed deadlines, publishes
/diagnostics and writes ``timing_log``. The parameter table, the world built from it
and the check of a change are in :mod:`ric_sim.node_params`.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, UInt32
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_msgs_py.description import publish_robot_description
from ric_msgs_py.params import declare, fill_defaults, resolve_joint_maps
from ric_msgs_py.process import ControlInputs, locked, run_control_node
from ric_msgs_py.robot import joint_maps_of

from .core import SimCore, clock_every
from .node_diagnostics import SimReports
from .node_io import SimIO, state_bytes, state_names
from .node_params import (
    SIM_PARAMS,
    check_request,
    command_order,
    describe_world,
    friction_warning,
    sim_values,
    world_from_params,
)

# Names other modules take from here (the in-process run, the tests).
__all__ = ["SimNode", "main", "state_bytes", "state_names"]


def _core_attribute(name: str, doc: str) -> property:
    """The node's view of its core's ``name``."""
    return property(
        lambda self: getattr(self.core, name),
        lambda self, value: setattr(self.core, name, value),
        doc=doc,
    )


# Realtime: a tick later than this fraction of a period restarts the schedule.
LATE_TICK_FRACTION = 0.2


class SimNode(SimIO, SimReports, Node):
    """pybullet crank world behind the topic contract (see module docstring). The
    per-step computation is its :class:`~ric_sim.core.SimCore` (``self.core``); the
    attributes below are the core's."""

    k = _core_attribute("k", "index of the published state; its stamp is k * step_ns")
    clamped_commands = _core_attribute("clamped_commands", "commands beyond a limit")

    def __init__(self, **node_kwargs) -> None:
        super().__init__(contract.SIM_NODE, **node_kwargs)
        # effort_limits: {joint1: ..} as the array, in the arm's order
        given = {k: v.value for k, v in self._parameter_overrides.items()}
        resolve_joint_maps(self, joint_maps_of(given))
        p = self.params = sim_values(lambda specs: declare(self, specs))
        self.world = world_from_params(p)
        self.core = SimCore(self.world, p["rate_hz"], p["substeps"], p["perturb.delay_steps"])
        centre = self.world.crank_centre
        fill_defaults(
            self,
            SIM_PARAMS,
            p,
            {
                "crank.centre": [] if centre is None else centre,
                "controlled_joints": list(self.world.joint_names),
                "effort_limits": self.world.effort_limits,
                "command_joints": self.world.joint_names,
            },
        )
        self.forward = p["command_interface"] == "forward_effort"
        self._command_order = command_order(p, self.world.joint_names)
        # forward_effort: a command's values -> arm order (tau[inverse] = values)
        self._command_inverse = np.argsort(self._command_order)
        self.mode = p["mode"]
        self.substeps = p["substeps"]
        self.step_ns = self.core.step_ns
        # /clock every clock_every-th step (and whenever the state is re-sent or reset).
        self.clock_every = clock_every(p["rate_hz"], p["clock_rate_hz"])
        self.arm_joints = list(self.world.joint_names)
        self.state_names = state_names(self.world)
        self._crank = self.world.crank is not None
        # Held by the control path while it works, and by every executor callback.
        self.lock = threading.RLock()
        self.add_on_set_parameters_callback(locked(self.lock, self._on_set_parameters))

        # Reliable with a deep history: best-effort subscribers such as rclpy's time source
        # still match, and a recorder gets every tick.
        # Every name relative: --ros-args -r __ns:=/left moves them.
        rel = contract.relative
        self.pub_clock = (
            self.create_publisher(Clock, rel(contract.CLOCK), contract.STATE_PUB_QOS)
            if p["publish_clock"]
            else None
        )
        self.pub_state = self.create_publisher(
            JointState, rel(contract.JOINT_STATES), contract.STATE_PUB_QOS
        )
        self.pub_wrench = self.create_publisher(
            WrenchStamped, rel(contract.WRENCH), contract.STATE_PUB_QOS
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, rel(contract.DIAGNOSTICS), 10)
        # with every state while a disturbance is configured (none: the topic stays quiet)
        self.pub_disturbance = self.create_publisher(
            WrenchStamped, "~/disturbance", contract.STATE_PUB_QOS
        )
        # the URDF the world loaded: the probe included
        self.pub_description = publish_robot_description(
            self, self.world.config.urdf_path, text=self.world.config.urdf_text or None
        )
        self.pub_resets = self.create_publisher(
            UInt32, rel(contract.SIM_RESETS), contract.RESET_QOS
        )
        self.resets = 0
        # Over forward_effort, the controller's stamped torques records too (input 1):
        # what a stampless command answered (node_io.LateAnswers).
        self.inputs = ControlInputs(
            self,
            [
                (Float64MultiArray, p["command_topic"], contract.COMMAND_QOS),
                (JointState, rel(contract.CONTROLLER_TOPICS["torques"]), contract.STATE_PUB_QOS),
            ]
            if self.forward
            else [(JointState, rel(contract.EFFORT_COMMANDS), contract.COMMAND_QOS)],
            raw=True,
        )
        self.create_service(Trigger, "~/reset", locked(self.lock, self._on_reset))
        self.create_service(Trigger, "~/start", locked(self.lock, self._on_start))
        self.started = not p["wait_for_start"]

        self.rejected = contract.Rejections(self.get_logger(), "effort command")
        self._init_io()
        self._init_reports()
        self.watchdog_trips = 0
        self.watchdog_active = False
        self.watchdog_steps = 0  # realtime steps with zero torque from the watchdog
        self._answer = None  # lockstep: efforts answering state k
        self._newest = None  # realtime: (stamp_ns, efforts)
        self._newest_wall = 0.0  # forward_effort: monotonic time the newest command came
        self._engaged = False
        self.missed_ticks = 0
        self.period_s = 1.0 / p["rate_hz"]
        self._next_tick = None  # realtime: wall-clock time of the next step
        self._answered = True  # realtime: the current state's command has come
        self._stamp_before_reset = -1  # the last state's stamp before the last ~/reset
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(describe_world(self.world, p))
        warning = friction_warning(self.world, p)
        if warning is not None:
            self.get_logger().warning(warning)
        self.publish_state()
        # Status at once instead of a second later; and the first report, several times
        # slower than the next ones (code run for the first time), is not paid in the loop.
        self._publish_diagnostics()

    # -- parameters (node_params: the table, the checks) -------------------------------
    def _on_set_parameters(self, params):
        result = check_request(params)
        if result.successful:
            for prm in params:
                if prm.name in self.params:
                    self.params[prm.name] = prm.value
        return result

    @property
    def stamp_ns(self) -> int:
        return self.core.stamp_ns

    @property
    def finished(self) -> bool:
        stop = self.params["stop_at_s"]
        return stop > 0 and self.stamp_ns >= round(stop * 1e9)

    # -- the control path (the main thread) --------------------------------------------
    def control_turn(self, max_wait_s: float = 0.01) -> None:
        """Wait for commands (at most ``max_wait_s``, less when a realtime step is due),
        handle every one that came, and step when it is time."""
        if self.mode == "realtime":
            # What the executor thread changes (started, the schedule, the step: ~/start,
            # ~/reset, stop_at_s) is read under the lock; the wait is outside it.
            with self.lock:
                due_in = self._realtime_turn()
            if due_in is None:
                return
            max_wait_s = min(max_wait_s, due_in)
        # One command per turn: if more are queued, the next wait returns at once (in
        # lockstep one command comes per step, and a take that finds nothing costs as
        # much as one that finds a message).
        if self.inputs.wait(max_wait_s, topics=(0,)):  # the records are taken per tick
            msg = self.inputs.take(0)
            if msg is not None:
                with self.lock:
                    self._on_command(msg)
        if self.mode == "lockstep":
            with self.lock:
                self.lockstep_poll()

    def _realtime_turn(self) -> float | None:
        """Realtime, under ``self.lock``: step if a tick is due (None), else the time until
        the next tick [s] (inf: none scheduled: not started, or finished)."""
        now = time.monotonic()
        if not self.started or self.finished:
            self._next_tick = None
            if not self.started:
                self._hold()
            return math.inf
        if self._next_tick is None:  # the first tick, or the first after a reset
            self._next_tick = now
        if now < self._next_tick:
            return self._next_tick - now
        # a command that came while this thread was busy made its deadline
        while (msg := self.inputs.take(0)) is not None:
            self._on_command(msg)
        if self.forward:
            while (msg := self.inputs.take(1)) is not None:
                self._on_torques(msg)
        self._realtime_tick(now)
        return None

    # -- stepping ----------------------------------------------------------------------
    def lockstep_poll(self) -> None:
        """Lockstep: step if the answer to the current state has come, else watch the
        deadline (called on every answer and by a wall-clock timer)."""
        if self.finished:
            self._answer = None
            return
        if not self.started:
            self._answer = None
            self._hold()
            return
        if self._answer is not None:
            tau, self._answer = self._answer, None
            if not self._engaged:
                self.get_logger().info(
                    f"controller answered at t = {self.stamp_ns * 1e-9:.3f} s: stepping"
                )
            self._engaged = True
            self._advance(tau, answer=True)
            if self.finished:
                self.get_logger().info(
                    f"reached stop_at_s: holding at t = {self.stamp_ns * 1e-9:.3f} s"
                )
            return
        waited = time.monotonic() - self._published_at
        if not self._engaged:
            if waited > 0.05:  # reach a controller whose subscription matched late
                self.publish_state()
            return
        if waited > self.params["deadline_s"]:
            self._missed_deadline(time.monotonic())
            self.get_logger().warning(
                f"no command within {self.params['deadline_s']} s for t = "
                f"{self.stamp_ns * 1e-9:.3f} s: applying '{self.params['fallback']}' "
                f"({self.missed_deadlines} missed)",
                throttle_duration_sec=1.0,
            )
            self._advance(self.core.fallback(self.params["fallback"]))

    def _realtime_tick(self, now: float) -> None:
        """One realtime step, due at ``self._next_tick`` (``now`` >= it)."""
        # A fixed schedule, so the rate does not drift with the work per step; jitter up
        # to LATE_TICK_FRACTION of a period is absorbed by it. A tick later than that is
        # a late tick (counted): the schedule starts again from now, so the controller
        # still has a whole period for its answer, as a real drive would give it.
        late = now - self._next_tick
        if late > LATE_TICK_FRACTION * self.period_s:
            self.missed_ticks += 1
            self._next_tick = now + self.period_s
        else:
            self._next_tick += self.period_s
        if not self._answered and self._engaged:
            self._missed_deadline(now)
        elif self.forward and self._engaged:
            # a command came, but a forward command may answer an older state: its
            # record decides (now or at a later tick)
            for at in self._late_answers.step(self.stamp_ns, self._newest_sent, now):
                self._missed_deadline(at)
        self._engaged = self._engaged or self._newest is not None
        tau = np.zeros(self.world.m)
        if self._command_fresh(now):
            tau = self._newest[1]
            self.watchdog_active = False
        elif self._newest is not None:
            if not self.watchdog_active:
                self.watchdog_trips += 1
            self.watchdog_active = True
            self.watchdog_steps += 1
            self.get_logger().warning(
                f"no command for {now - self._newest_wall:.3f} s (command_timeout_s "
                f"{self.params['command_timeout_s']} s): applying zero torque"
                if self.forward
                else f"newest command answers t = {self._newest[0] * 1e-9:.3f} s, older than the "
                f"{self.params['watchdog_s']} s watchdog: applying zero torque",
                throttle_duration_sec=1.0,
            )
        self._answered = False
        self._advance(tau)

    def _advance(self, tau: np.ndarray, answer: bool = False) -> None:
        """One step with ``tau`` (``answer``: the command that answered the state)."""
        now = time.monotonic()
        if self._run_started is None:
            self._run_started = (now, self.k)
        if answer:
            self.core.answer(tau)
        else:
            self.core.advance(tau)
        t0, n0 = self._rate_window
        if now - t0 >= 1.0:
            self.achieved_rate = (self.k - n0) / (now - t0)
            self._rate_window = (now, self.k)
        self.publish_state(resend=False)
        if self.finished and self._run_wall is None:
            w0, k0 = self._run_started
            self._run_wall = (time.monotonic() - w0, self.k - k0)

    def _hold(self) -> None:
        """Not started yet: keep the initial state visible to late subscribers."""
        if time.monotonic() - self._published_at > 0.05:
            self.publish_state()

    # -- services (the executor thread) ------------------------------------------------
    def _on_start(self, request, response):
        response.success = not self.started
        response.message = "started" if not self.started else "already running"
        self.started = True
        return response

    def _on_reset(self, request, response):
        self._stamp_before_reset = self.stamp_ns
        self.core.reset()
        self._answer, self._newest, self._engaged = None, None, False
        self._next_tick, self._answered = None, True
        self._late_answers.reset()
        self._publish_wall.clear()
        self._restart_timing()
        self.watchdog_active = False
        self._announce_reset()
        self.publish_state()
        response.success = True
        response.message = "world reset to the initial posture at t = 0"
        return response

    def _announce_reset(self) -> None:
        """Tell the controller that time goes back to 0, before the state at t = 0 goes
        out: only an announced return in time restarts it (contract.SIM_RESETS)."""
        self.resets += 1
        self.pub_resets.publish(UInt32(data=self.resets))

    def destroy_node(self):
        self._write_timing_log()
        self.inputs.destroy()
        self.world.close()
        return super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run_control_node(
        SimNode, contract.SIM_NODE, argv, lambda: SIM_PARAMS, __doc__.split("\n\n")[0]
    )
