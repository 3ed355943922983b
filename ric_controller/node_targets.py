"""The ``ric_controller`` node's requests: live targets and its services.

~/target_pose (geometry_msgs/PoseStamped: X_d moves there, from its header.stamp on, or
at once for a stamp not ahead of the last state), ~/target_wrench
(geometry_msgs/WrenchStamped: a desired contact wrench F_d, fed forward) and
~/joint_posture (sensor_msgs/JointState: θ_d by joint name) are handed to the core, which
refuses and counts a bad one (core.ControllerCore.target_pose etc.); ~/start_turn starts
a crank turn, ~/tare takes the F/T sensor's offset, ~/recover leaves the guard's
reaction (:mod:`ric_controller.guard`).

:class:`ControllerTargets` is a part of :class:`~ric_controller.node.ControllerNode` (a
mixin): its callbacks run in the executor thread, under the node's lock but ~/tare's
(which waits for the control path). Plain Python: no rclpy.
"""

from __future__ import annotations

import math
import threading

from geometry_msgs.msg import PoseStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_msgs_py.process import locked

# Wall-clock time ~/tare waits for its window's states, beyond the window itself.
TARE_WAIT_S = 5.0
# The live targets (~/target_pose ...): the last one counts; a few kept for a burst.
TARGET_QOS = 10


def give_target_pose(core, msg: PoseStamped) -> bool:
    """Hand the target pose ``msg`` to the controller's ``core`` as ~/target_pose does:
    its frame, position [m], orientation (x, y, z, w) and header.stamp [ns] (when the move
    starts; 0: at once). The core's answer (core.ControllerCore.target_pose): False for
    one it refused and counted. Also what an in-process run gives its core."""
    p, o = msg.pose.position, msg.pose.orientation
    return core.target_pose(
        msg.header.frame_id,
        (p.x, p.y, p.z),
        (o.x, o.y, o.z, o.w),
        stamp_ns=contract.stamp_to_ns(msg.header.stamp),
    )


class ControllerTargets:
    """The node's live targets and services (see module docstring)."""

    def _serve_targets(self) -> None:
        """Subscribe the live targets and serve ~/start_turn and ~/tare."""
        self.create_service(Trigger, "~/start_turn", locked(self.lock, self._on_start_turn))
        self.create_service(Trigger, "~/recover", locked(self.lock, self._on_recover))
        targets = contract.CONTROLLER_TARGETS
        for kind, name in (
            (PoseStamped, "target_pose"),
            (WrenchStamped, "target_wrench"),
            (JointState, "joint_posture"),
        ):
            self.create_subscription(
                kind,
                contract.relative(targets[name]),
                locked(self.lock, getattr(self, f"_on_{name}")),
                TARGET_QOS,
            )
        # not locked: it waits (in this thread) for the control path to collect the window
        self._tare_done = threading.Event()
        self.create_service(Trigger, "~/tare", self._on_tare)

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

    def _on_recover(self, request, response):
        """Leave the guard's reaction; refused with the reason while the arm moves or the
        trip's cause is still there (core.ControllerCore.recover)."""
        response.success, response.message = self.core.recover()
        if response.success:
            self.get_logger().info(f"recover: {response.message}")
            self._publish_guard_events()
        else:
            self.get_logger().warning(f"recover refused: {response.message}")
        return response

    def _on_target_pose(self, msg: PoseStamped) -> None:
        """header.stamp says when the move starts (0: at once; core.ControllerCore
        .target_pose)."""
        if not give_target_pose(self.core, msg):
            return
        p, stamp = msg.pose.position, contract.stamp_to_ns(msg.header.stamp)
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
