"""The ric_controller node with another arm than the paper's (the KUKA iiwa of
pybullet_data) and the position and pose tasks: its torques and task state name what
they carry, and the live targets (~/target_pose, ~/target_wrench, ~/joint_posture) are
taken, or refused and counted with the last good one kept."""

import functools
import math
import time

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from node_harness import ControllerHarness, overrides
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_controller.node import ControllerNode
from ric_controller.trajectory import PoseMove
from ric_msgs_py.params import ParameterConfigError

IIWA = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
Q0_DEG = [0.0, 40.0, 0.0, -80.0, 0.0, 50.0, 0.0]
STEP_NS = 5_000_000
IIWA_PARAMS = {
    "urdf_path": "pybullet_data/kuka_iiwa/model.urdf",
    "ee_link": "lbr_iiwa_link_7",
    "initial_joint_angles_deg": Q0_DEG,
    "task": "pose",
    "trajectory__kind": "hold",
    "target__duration_s": 0.5,
}


class ArmHarness(ControllerHarness):
    """The controller node for the iiwa and a probe node that feeds it states (at the
    initial posture, at rest, zero wrench) and targets, and records what it publishes."""

    def __init__(self, context, **params):
        super().__init__(context, **{**IIWA_PARAMS, **params})
        t = contract.CONTROLLER_TOPICS
        self.task = self.record(JointState, t["task_state"])
        self.torques = self.record(JointState, t["torques"])
        self.commands = self.record(JointState, contract.EFFORT_COMMANDS)
        targets = contract.CONTROLLER_TARGETS
        self.pub_pose = self.publisher(PoseStamped, targets["target_pose"], 10)
        self.pub_fd = self.publisher(WrenchStamped, targets["target_wrench"], 10)
        self.pub_posture = self.publisher(JointState, targets["joint_posture"], 10)
        pubs = (self.pub_state, self.pub_wrench, self.pub_pose, self.pub_fd, self.pub_posture)
        assert self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs))
        self.k = 0
        self.q0 = np.deg2rad(Q0_DEG)

    def step(self):
        """The next state; returns its task_state message."""
        stamp = self.k * STEP_NS
        self.k += 1
        self.pub_wrench.publish(contract.wrench_msg(stamp, (0.0, 0.0, 0.0)))
        self.pub_state.publish(contract.joint_state_msg(stamp, IIWA, self.q0, [0.0] * 7, [0.0] * 7))
        assert self.spin_until(
            lambda: self.task and contract.stamp_to_ns(self.task[-1].header.stamp) == stamp
        )
        return self.task[-1]

    def x_d(self, msg):
        n = len(msg.name) // 3
        return np.array(msg.position[n : 2 * n])


@pytest.fixture
def arm(harnesses):
    return functools.partial(harnesses, ArmHarness)


def pose_msg(position, quat=(0.0, 0.0, 0.0, 1.0), frame="world", stamp_ns=0):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp = contract.ns_to_stamp(stamp_ns)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
    (
        msg.pose.orientation.x,
        msg.pose.orientation.y,
        msg.pose.orientation.z,
        msg.pose.orientation.w,
    ) = map(float, quat)
    return msg


@pytest.mark.parametrize(
    "task, labels", [("pose", ["x", "y", "z", "rx", "ry", "rz"]), ("position", ["x", "y", "z"])]
)
def test_task_state_and_torques_name_what_they_carry(arm, task, labels):
    h = arm(task=task)
    msg = h.step()
    assert list(msg.name) == [*labels, *(f"{n}_d" for n in labels), *(f"d{n}" for n in labels)]
    assert h.spin_until(lambda: h.torques and h.commands)
    assert list(h.torques[-1].name) == [
        f"{part}.{j}" for part in ("tau", "tau_effector", "tau_comp", "tau_joint") for j in IIWA
    ]
    assert list(h.commands[-1].name) == IIWA
    assert all(math.isfinite(v) for v in h.commands[-1].effort)
    # holding the initial pose at rest: no deviation, and the law holds the arm up
    np.testing.assert_allclose(msg.position[2 * len(labels) :], 0.0, atol=1e-9)
    assert abs(h.commands[-1].effort[1]) > 1.0


def test_a_target_pose_moves_x_d_there(arm):
    h = arm()
    x0 = h.x_d(h.step())
    goal = x0[:3] + [0.05, 0.0, -0.05]
    R1 = pin.exp3(np.array([0.0, 0.0, 0.3])) @ pin.exp3(x0[3:])
    q = pin.Quaternion(R1)
    h.pub_pose.publish(pose_msg(goal, (q.x, q.y, q.z, q.w)))
    assert h.spin_until(lambda: isinstance(h.ctl.trajectory, PoseMove))
    T = h.ctl.trajectory.T
    mid = h.x_d(h.step())
    assert 0.0 < np.linalg.norm(mid[:3] - x0[:3]) < 0.01  # it starts at rest, no jump
    h.k = int(math.ceil(T * 1e9 / STEP_NS)) + 1  # past the move's end
    end = h.x_d(h.step())
    np.testing.assert_allclose(end[:3], goal, atol=1e-12)
    np.testing.assert_allclose(pin.log3(pin.exp3(end[3:]) @ R1.T), 0.0, atol=1e-9)
    assert not h.ctl.rejected


def _goal(x0, dp):
    """A target pose dp (3,) [m] from X_d x0, its orientation x0's."""
    q = pin.Quaternion(pin.exp3(x0[3:]))
    return x0[:3] + dp, (q.x, q.y, q.z, q.w)


def test_a_target_pose_stamped_ahead_starts_its_move_exactly_at_its_stamp(arm):
    """X_d is held (the same bytes) at every state before the stamp; the move starts at
    the stamp (X_d still the start there, at rest) and moves from the next state on."""
    h = arm()
    x0 = h.x_d(h.step())
    at = 10 * STEP_NS
    h.pub_pose.publish(pose_msg(*_goal(x0, [0.05, 0.0, 0.0]), stamp_ns=at))
    assert h.spin_until(lambda: h.ctl.core.pending_target is not None)
    held = [h.x_d(h.step()) for _ in range(1, 10)]
    assert all(np.array_equal(x, x0) for x in held)
    assert not isinstance(h.ctl.trajectory, PoseMove)
    start = h.x_d(h.step())  # the state at the stamp
    assert h.k - 1 == 10 and isinstance(h.ctl.trajectory, PoseMove)
    assert h.ctl.trajectory.t0 == at * 1e-9 and h.ctl.core.pending_target is None
    np.testing.assert_allclose(start, x0, atol=1e-15)
    assert h.x_d(h.step())[0] > x0[0]
    assert not h.ctl.rejected


def test_a_later_target_pose_replaces_a_pending_one(arm):
    """The second, stamped between two states, starts at its stamp, taken by the state
    after it."""
    h = arm()
    x0 = h.x_d(h.step())
    h.pub_pose.publish(pose_msg(*_goal(x0, [0.05, 0.0, 0.0]), stamp_ns=5 * STEP_NS))
    assert h.spin_until(lambda: h.ctl.core.pending_target is not None)
    second = _goal(x0, [0.0, 0.0, -0.05])
    at = 20 * STEP_NS + STEP_NS // 2
    h.pub_pose.publish(pose_msg(*second, stamp_ns=at))
    assert h.spin_until(lambda: h.ctl.core.pending_target[0] == at)
    h.k = 19
    for _ in range(2):  # the first never started; the second not before its stamp
        np.testing.assert_array_equal(h.x_d(h.step()), x0)
    assert h.x_d(h.step())[2] < x0[2]
    move = h.ctl.trajectory
    assert isinstance(move, PoseMove) and move.t0 == at * 1e-9
    h.k = int(math.ceil((move.t0 + move.T) * 1e9 / STEP_NS)) + 1
    np.testing.assert_allclose(h.x_d(h.step())[:3], second[0], atol=1e-12)


def test_a_target_pose_stamped_absurdly_far_ahead_is_refused_and_counted(arm):
    """A wall-clock stamp (seconds since 1970) on simulation time: held for ever, were it
    taken."""
    h = arm()
    x0 = h.x_d(h.step())
    h.pub_pose.publish(pose_msg(*_goal(x0, [0.05, 0.0, 0.0]), stamp_ns=time.time_ns()))
    assert h.spin_until(lambda: h.ctl.rejected["target_pose_future_stamp"] == 1)
    assert h.ctl.core.pending_target is None and sum(h.ctl.rejected.values()) == 1
    h.k += 100
    np.testing.assert_array_equal(h.x_d(h.step()), x0)


def test_a_target_pose_stamped_0_starts_at_once_from_the_last_state(arm):
    """Stamp 0 (unset: ``ros2 topic pub`` sends it) or one already past: the move starts
    at the last state answered, not at the stamp (which would make X_d jump)."""
    h = arm()
    for _ in range(5):
        x0 = h.x_d(h.step())
    h.pub_pose.publish(pose_msg(*_goal(x0, [0.05, 0.0, 0.0])))
    assert h.spin_until(lambda: isinstance(h.ctl.trajectory, PoseMove))
    assert h.ctl.trajectory.t0 == 4 * STEP_NS * 1e-9 and h.ctl.core.pending_target is None
    x = h.x_d(h.step())
    assert 0.0 < x[0] - x0[0] < 1e-5  # one step into a move that starts at rest
    assert not h.ctl.rejected


@pytest.mark.parametrize(
    "msg, why",
    [
        (pose_msg((math.nan, 0.0, 0.8)), "target_pose_non_finite"),
        (pose_msg((0.2, 0.0, 0.8), frame="tool0"), "target_pose_frame"),
        (pose_msg((0.2, 0.0, 0.8), quat=(0.0, 0.0, 0.0, 0.9)), "target_pose_quaternion"),
        (pose_msg((2.0, 0.0, 0.8)), "target_pose_reach"),
    ],
)
def test_a_bad_target_pose_is_refused_and_counted(arm, msg, why):
    h = arm()
    x0 = h.x_d(h.step())
    h.pub_pose.publish(msg)
    assert h.spin_until(lambda: h.ctl.rejected[why] == 1), dict(h.ctl.rejected)
    h.k += 100
    np.testing.assert_allclose(h.x_d(h.step()), x0, atol=1e-12)  # still held
    assert sum(h.ctl.rejected.values()) == 1


def test_target_wrench_and_joint_posture_are_taken_or_refused(arm):
    h = arm(gain_blend_tau_s=0.0)
    h.step()
    fd = contract.wrench_msg(0, (0.0, 0.0, 5.0))
    h.pub_fd.publish(fd)
    assert h.spin_until(lambda: h.ctl.core.f_desired is not None)
    msg = h.step()
    n = len(msg.name) // 3
    # the task force the law took: the measured zero less F_d
    np.testing.assert_allclose(msg.effort[:n], [0.0, 0.0, -5.0, 0.0, 0.0, 0.0], atol=1e-12)
    bad = contract.wrench_msg(0, (0.0, 0.0, 1.0), frame="tool0")
    h.pub_fd.publish(bad)
    assert h.spin_until(lambda: h.ctl.rejected["target_wrench_frame"] == 1)
    np.testing.assert_array_equal(h.ctl.core.f_desired[:3], [0.0, 0.0, 5.0])
    h.pub_posture.publish(contract.joint_state_msg(0, ["lbr_iiwa_joint_3"], [0.3], [], []))
    assert h.spin_until(lambda: h.ctl.q_d[2] == 0.3)
    h.pub_posture.publish(contract.joint_state_msg(0, ["elbow"], [0.3], [], []))
    assert h.spin_until(lambda: h.ctl.rejected["joint_posture_names"] == 1)
    assert h.ctl.q_d[2] == 0.3


@pytest.mark.parametrize(
    "name", ["initial_joint_angles_deg", "weight", "K_j_des", "torque_limits", "q_d_deg"]
)
def test_per_joint_parameters_must_match_the_arms_joints(ros_context, name):
    """The planar arm's four values for the iiwa's seven joints: refused, naming them."""
    with pytest.raises(ParameterConfigError) as exc:
        ControllerNode(
            context=ros_context, parameter_overrides=overrides({**IIWA_PARAMS, name: [1.0] * 4})
        )
    assert exc.value.name == name, str(exc.value)
