"""The ``ric_controller`` node's messages on the control path: what comes in checked,
what goes out serialized.

In: a serialized state, wrench or reset announcement is parsed and checked
(:mod:`ric_msgs_py.contract`); a bad one is refused and counted in ``rejected`` by kind
(``state_*``, ``wrench_*``, ``reset_*``), a state too old for realtime is skipped and
counted (``skipped_late_states``). Out: the command (/effort_commands, or a forward
command) and the step's quantities on /ric_controller/*, serialized in place
(:mod:`ric_msgs_py.cdr`).

:class:`ControllerIO` is a part of :class:`~ric_controller.node.ControllerNode` (a
mixin): it runs in the control path's thread, under the node's lock, on the node's
``inputs``, ``core``, ``rejected`` and publishers. Plain Python: no rclpy.
"""

from __future__ import annotations

import time

import numpy as np
from std_msgs.msg import Float64

import ric_msgs_py as contract
from ric_msgs_py import cdr

from .core import TORQUE_PARTS

# A state stamped further ahead than this of both /clock and the newest state accepted
# is refused (a fault or an attack). Both, because /clock comes at a lower rate than the
# states and through the executor thread, so on a loaded machine it can lag the states by
# many steps; and a margin of a second, because a controller that stalled finds the next
# state queued far ahead of the last one it took.
FUTURE_TOLERANCE_NS = 1_000_000_000


def part_names(joints: list[str]) -> list[str]:
    """The names of /ric_controller/torques' values: each part, each joint."""
    return [f"{part}.{j}" for part in TORQUE_PARTS for j in joints]


class InternalsWriter:
    """The step's quantities as /ric_controller/* publishes them, serialized in place
    (:mod:`ric_msgs_py.cdr`): the same bytes from the node and from an in-process run."""

    def __init__(self, joints: list[str], labels) -> None:
        self.task_names = [*labels, *(f"{n}_d" for n in labels), *(f"d{n}" for n in labels)]
        self.task_w = cdr.JointStateWriter(self.task_names)
        self._zeros = np.zeros(len(labels))
        self._force = cdr.WrenchWriter(contract.WORLD_FRAME)
        self.torque_names = part_names(joints)  # the names /ric_controller/torques carries
        self.torques_w = cdr.JointStateWriter(
            self.torque_names, counts=(0, 0, len(TORQUE_PARTS) * len(joints))
        )

    def task_state(self, stamp: int, parts, target) -> bytes:
        """/ric_controller/task_state: :meth:`task_values` serialized."""
        return self.task_w.write(stamp, *self.task_values(parts, target))

    def task_values(self, parts, target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions, velocities, efforts) of /ric_controller/task_state: X, X_d and dX
        per task coordinate, their rates, the task force and the target's acceleration
        (zero-padded), each (3 l,)."""
        return (
            np.concatenate([parts.x, target.x_d, parts.dx]),
            np.concatenate([parts.xdot, target.dx_d, parts.xdot - target.dx_d]),
            np.concatenate([parts.f_task, target.ddx_d, self._zeros]),
        )

    def force(self, stamp: int, f_filtered, m_filtered=(0.0, 0.0, 0.0)) -> bytes:
        """/ric_controller/force: the filtered force the law took, world frame, and the
        moment about the end-effector point (zero without ft.use_torque)."""
        return self._force.write(stamp, f_filtered, m_filtered)

    def torques(self, stamp: int, tau_sent, parts) -> bytes:
        """/ric_controller/torques: the torque sent, then the law's parts."""
        return self.torques_w.write(stamp, effort=self.torque_values(tau_sent, parts))

    @staticmethod
    def torque_values(tau_sent, parts) -> np.ndarray:
        """(4 m,) efforts of /ric_controller/torques: the torque sent, τ_effector, τ_comp,
        τ_joint."""
        return np.concatenate([tau_sent, parts.tau_effector, parts.tau_comp, parts.tau_joint])


class ForwardEffortWriter:
    """Serialized Float64MultiArray commands: the arm's torques in the effort controller's
    joint order. A forward command carries no stamp, so ``write`` drops it; same call as
    :class:`~ric_msgs_py.cdr.JointStateWriter`'s, so the control step does not tell them
    apart."""

    def __init__(self, order: np.ndarray) -> None:
        self._order = order
        self._writer = cdr.Float64ArrayWriter(len(order))

    def write(self, stamp_ns: int, effort) -> bytes:
        return self._writer.write(effort[self._order])


class ControllerIO:
    """The node's inputs checked and its outputs written (see module docstring)."""

    def _init_io(self, order: np.ndarray) -> None:
        """The state of the inputs and the writers of the outputs (``order``: the
        command's joint order)."""
        self.skipped_late_states = 0
        self._newest_state_ns = None  # stamp of the newest state accepted
        self._reset_announced = False  # the simulator announced a reset not yet acted on
        self._wrench_frames = self.model.link_names | {contract.WORLD_FRAME}
        self._internals = InternalsWriter(self.arm_joints, self.task.labels)
        self._cmd_writer = (
            ForwardEffortWriter(order)
            if self.params["command_interface"] == "forward_effort"
            else cdr.JointStateWriter(self.arm_joints, counts=(0, 0, self.model.m))
        )

    # -- in ----------------------------------------------------------------------------
    def _on_wrench(self, data: bytes) -> None:
        """One serialized wrench: validate, keep it or count why not."""
        try:
            stamp, frame, force, torque = contract.parse_wrench6_in_frame_cdr(
                data, self._wrench_frames
            )
        except contract.ContractError as exc:
            self.rejected.add(f"wrench_{exc.kind}", str(exc))
            if exc.stamp_ns is not None:  # a measurement at that time, but no usable one
                self.core.add_wrench(exc.stamp_ns, None, None)
            return
        self.core.add_wrench(stamp, frame, force, torque)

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

    # -- out ---------------------------------------------------------------------------
    def _publish_internals(self, stamp, parts, target, tau_sent, compute_us) -> None:
        """The step's quantities on /ric_controller/*; a topic nobody subscribes to is
        skipped (building its message would cost the loop time for no reader)."""
        labels = self.task.labels
        if self.pub_task.get_subscription_count():
            self._publish_task(stamp, parts, target, labels)
        if self.pub_force.get_subscription_count():
            self.pub_force.publish(
                self._internals.force(stamp, self._f_filtered, self.core.m_filtered)
            )
        if self.pub_torques.get_subscription_count():
            self.pub_torques.publish(self._internals.torques(stamp, tau_sent, parts))
        if self.pub_compute.get_subscription_count():
            self.pub_compute.publish(Float64(data=compute_us))

    def _publish_task(self, stamp, parts, target, labels) -> None:
        self.pub_task.publish(self._internals.task_state(stamp, parts, target))
