"""The state publisher alone, as a ROS user runs robot_state_publisher: a URDF the system
never runs (a branched tree with fixed, revolute, continuous, prismatic and mimic joints),
fed a recorded /joint_states as ros2_control's joint_state_broadcaster sends it (names in
its own order, velocity and effort too). Every link gets its transform, checked against
forward kinematics computed here with rotation matrices; a joint missing from the messages
gets none, as robot_state_publisher does, and the node says so."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from ric_bringup.record.live_tf import tf_available


@pytest.fixture(autouse=True)
def _tf2_msgs_built():
    """make venv builds tf2_msgs (interfaces/build.sh): without it these tests fail, they
    are not skipped, so that an install that lost it cannot pass."""
    assert tf_available(), "tf2_msgs is not installed: make venv builds it (interfaces/build.sh)"


# base ─┬─ torso_yaw (revolute z) ── torso ─┬─ left_pitch (revolute y) ── left_arm
#       │                                    │      └─ left_tool (fixed) ── left_hand
#       │                                    └─ right_slide (prismatic x) ── right_arm
#       │                                           └─ right_spin (continuous, axis 1 1 0)
#       │                                                  ── right_hand
#       │                                                  └─ finger (mimic left_pitch)
#       └─ camera_mount (fixed, rpy) ── camera
TREE_URDF = """<?xml version="1.0"?>
<robot name="branched">
  <link name="base"/><link name="torso"/><link name="left_arm"/><link name="left_hand"/>
  <link name="right_arm"/><link name="right_hand"/><link name="finger"/><link name="camera"/>
  <joint name="torso_yaw" type="revolute">
    <parent link="base"/><child link="torso"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/>
  </joint>
  <joint name="left_pitch" type="revolute">
    <parent link="torso"/><child link="left_arm"/>
    <origin xyz="0 0.2 0.1" rpy="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/>
  </joint>
  <joint name="left_tool" type="fixed">
    <parent link="left_arm"/><child link="left_hand"/><origin xyz="0.25 0 0" rpy="0 0 0.5"/>
  </joint>
  <joint name="right_slide" type="prismatic">
    <parent link="torso"/><child link="right_arm"/>
    <origin xyz="0 -0.2 0.1" rpy="0 0.2 -0.4"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.3" effort="10" velocity="1"/>
  </joint>
  <joint name="right_spin" type="continuous">
    <parent link="right_arm"/><child link="right_hand"/>
    <origin xyz="0.1 0 0" rpy="0.1 0.2 0.3"/><axis xyz="1 1 0"/>
  </joint>
  <joint name="finger_joint" type="revolute">
    <parent link="right_hand"/><child link="finger"/><origin xyz="0.05 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/>
    <mimic joint="left_pitch" multiplier="-0.5" offset="0.1"/>
  </joint>
  <joint name="camera_mount" type="fixed">
    <parent link="base"/><child link="camera"/>
    <origin xyz="0.1 0 0.5" rpy="-1.5707963 0 -1.5707963"/>
  </joint>
</robot>
"""
# (joint, parent, child, xyz, rpy, kind, axis, mimic (leader, multiplier, offset))
JOINTS = [
    ("torso_yaw", "base", "torso", (0, 0, 0.3), (0, 0, 0), "revolute", (0, 0, 1), None),
    ("left_pitch", "torso", "left_arm", (0, 0.2, 0.1), (0.3, 0, 0), "revolute", (0, 1, 0), None),
    ("left_tool", "left_arm", "left_hand", (0.25, 0, 0), (0, 0, 0.5), "fixed", None, None),
    ("right_slide", "torso", "right_arm", (0, -0.2, 0.1), (0, 0.2, -0.4), "prismatic", (1, 0, 0),
     None),
    ("right_spin", "right_arm", "right_hand", (0.1, 0, 0), (0.1, 0.2, 0.3), "continuous",
     (1, 1, 0), None),
    ("finger_joint", "right_hand", "finger", (0.05, 0, 0), (0, 0, 0), "revolute", (0, 0, 1),
     ("left_pitch", -0.5, 0.1)),
    ("camera_mount", "base", "camera", (0.1, 0, 0.5), (-1.5707963, 0, -1.5707963), "fixed", None,
     None),
]  # fmt: skip
MOVING = ["torso_yaw", "left_pitch", "right_slide", "right_spin"]  # as the broadcaster names


def _rot(axis, angle) -> np.ndarray:
    """Rodrigues' rotation matrix about the unit ``axis`` by ``angle``."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _expected(positions: dict) -> dict[str, np.ndarray]:
    """4x4 pose of every link in ``base`` at ``positions``, by homogeneous matrices."""
    pose = {"base": np.eye(4)}
    for name, parent, child, xyz, rpy, kind, axis, mimic in JOINTS:
        origin = np.eye(4)
        origin[:3, :3] = _rot((0, 0, 1), rpy[2]) @ _rot((0, 1, 0), rpy[1]) @ _rot((1, 0, 0), rpy[0])
        origin[:3, 3] = xyz
        motion = np.eye(4)
        q = positions.get(name)
        if mimic is not None and mimic[0] in positions:
            q = mimic[1] * positions[mimic[0]] + mimic[2]
        if q is None and kind != "fixed":
            continue  # no state: no pose
        if kind in ("revolute", "continuous"):
            motion[:3, :3] = _rot(axis, q)
        elif kind == "prismatic":
            motion[:3, 3] = np.asarray(axis, float) * q
        if parent in pose:
            pose[child] = pose[parent] @ origin @ motion
    return pose


class Harness:
    """The node under test and a player node in one private Context."""

    def __init__(self, context, **params) -> None:
        import rclpy
        from rcl_interfaces.msg import Log
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState
        from tf2_msgs.msg import TFMessage

        from ric_state_publisher.node import TF_QOS, TF_STATIC_QOS, StatePublisherNode

        overrides = [Parameter(k, value=v) for k, v in {"robot_description": TREE_URDF,
                                                         **params}.items()]  # fmt: skip
        self.node = StatePublisherNode(context=context, parameter_overrides=overrides)
        self.player = rclpy.create_node("joint_state_broadcaster", context=context)
        self.pub = self.player.create_publisher(JointState, "joint_states", 10)
        self.tf, self.static, self.log = [], [], []
        self.player.create_subscription(TFMessage, "/tf", self.tf.append, TF_QOS)
        self.player.create_subscription(TFMessage, "/tf_static", self.static.append, TF_STATIC_QOS)
        self.player.create_subscription(Log, "/rosout", self.log.append, 100)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.player)
        self.spin_until(lambda: self.static and self.pub.get_subscription_count() > 0)

    def spin_until(self, done, timeout: float = 10.0) -> None:
        end = time.monotonic() + timeout
        while not done() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
        assert done(), "timed out"

    def play(self, stamp_ns: int, names, positions) -> None:
        """Send one state and wait until the node has taken it (and, if due, its /tf)."""
        from sensor_msgs.msg import JointState

        msg = JointState(name=list(names), position=[float(p) for p in positions])
        msg.velocity = [0.0] * len(msg.position)
        msg.effort = [0.0] * len(msg.position)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        seen = self.node.states_seen
        self.pub.publish(msg)
        self.spin_until(lambda: self.node.states_seen > seen)
        for _ in range(5):  # the node's /tf, if it sent one
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.player.destroy_node()


@pytest.fixture
def harness(ros_context):
    made = []

    def make(**params):
        made.append(Harness(ros_context, **params))
        return made[-1]

    yield make
    for h in made:
        h.close()


def _poses(static, moving, prefix: str = "") -> dict[str, np.ndarray]:
    from ric_state_publisher.core import Transform, chain

    tree = []
    for ts in [*static, *moving]:
        t, r = ts.transform.translation, ts.transform.rotation
        tree.append(Transform(ts.header.frame_id, ts.child_frame_id, np.array([t.x, t.y, t.z]),
                              np.array([r.x, r.y, r.z, r.w])))  # fmt: skip
    out = {}
    for link in {t.child for t in tree}:
        try:
            p, q = chain(tree, link, prefix + "base")
        except KeyError:
            continue
        x, y, z, w = q
        M = np.eye(4)
        M[:3, :3] = [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
        M[:3, 3] = p
        out[link.removeprefix(prefix)] = M
    return out


def test_a_recorded_joint_state_stream_places_every_link_of_a_branched_tree(harness):
    h = harness(publish_frequency=20.0, frame_prefix="r1/")
    fixed = h.static[-1].transforms
    assert {(t.header.frame_id, t.child_frame_id) for t in fixed} == {
        ("r1/left_arm", "r1/left_hand"),
        ("r1/base", "r1/camera"),
    }
    rng = np.random.default_rng(7)
    # 0.3 s of a 100 Hz recording, names in the broadcaster's (sorted) order
    recording = [(k * 10_000_000, rng.uniform(-1.5, 1.5, 4) * [1, 1, 0.1, 2]) for k in range(31)]
    names = sorted(MOVING)
    for stamp, q in recording:
        h.play(stamp, names, [q[MOVING.index(n)] for n in names])
    # publish_frequency 20 Hz: a state every 50 ms of stamps is sent, stamped as it came
    stamps = [m.transforms[0].header.stamp.nanosec for m in h.tf]
    assert stamps == [k * 50_000_000 for k in range(7)]
    worst = 0.0
    for msg in h.tf:
        stamp = msg.transforms[0].header.stamp.nanosec
        q = dict(zip(MOVING, dict(recording)[stamp]))
        got = _poses(fixed, msg.transforms, "r1/")
        want = _expected(q)
        assert set(got) == set(want) - {"base"} == {
            "torso", "left_arm", "left_hand", "right_arm", "right_hand", "finger", "camera"
        }  # fmt: skip
        worst = max(worst, max(float(np.abs(got[k] - want[k]).max()) for k in got))
    assert worst < 1e-12


def test_a_joint_missing_from_the_states_gets_no_transform_and_the_node_says_so(harness):
    h = harness(ignore_timestamp=True)
    names = ["torso_yaw", "left_pitch", "right_spin"]  # right_slide never comes
    h.play(0, names, [0.1, 0.2, 0.3])
    h.play(5_000_000, names, [0.2, 0.3, 0.4])
    assert len(h.tf) == 2  # ignore_timestamp: every state
    for msg in h.tf:
        children = {t.child_frame_id for t in msg.transforms}
        # as robot_state_publisher: the named joints (and the mimic of one) only
        assert children == {"torso", "left_arm", "right_hand", "finger"}
    # right_arm has no transform, so right_hand and finger hang from nothing the tree knows
    got = _poses(h.static[-1].transforms, h.tf[-1].transforms)
    assert "right_arm" not in got and "right_hand" not in got and "left_hand" in got
    h.spin_until(lambda: any("right_slide" in m.msg for m in h.log))
    (said,) = [m.msg for m in h.log if "right_slide" in m.msg]
    assert "'right_arm'" in said and "no transform" in said  # said once, naming the link
    # the state that names it at last places it
    h.play(10_000_000, [*names, "right_slide"], [0.2, 0.3, 0.4, 0.05])
    assert "right_arm" in {t.child_frame_id for t in h.tf[-1].transforms}


def test_a_state_whose_names_and_positions_differ_is_ignored_and_counted(harness):
    h = harness(ignore_timestamp=True)
    h.play(0, ["torso_yaw", "left_pitch"], [0.1])
    assert h.tf == [] and h.node.invalid_messages == 1
    h.play(1_000_000, ["torso_yaw", "no_such_joint"], [0.1, 7.0])  # unknown names: passed over
    assert {t.child_frame_id for t in h.tf[-1].transforms} == {"torso"}


def test_a_robot_description_it_cannot_use_is_refused_with_the_reason(ros_context):
    from rclpy.parameter import Parameter

    from ric_state_publisher.node import StatePublisherNode

    for text, why in [
        ("", "must not be empty"),
        ("<robot name='x'><link name='a'/><link name='b'/></robot>", "2 root links"),
        ("not xml", "is no URDF"),
    ]:
        with pytest.raises(ValueError, match=why):
            StatePublisherNode(
                context=ros_context,
                parameter_overrides=[Parameter("robot_description", value=text)],
            )


def test_quat_rotate_turns_a_vector_as_the_rotation_matrix_of_its_quaternion():
    """quat_rotate (x, y, z, w) against the rotation matrix of the same unit quaternion,
    written here from its components."""
    from ric_state_publisher.core import quat_rotate

    rng = np.random.default_rng(7)
    for _ in range(50):
        x, y, z, w = rng.normal(size=4)
        n = math.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / n, y / n, z / n, w / n
        R = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        v = rng.normal(size=3)
        np.testing.assert_allclose(quat_rotate(np.array([x, y, z, w]), v), R @ v, atol=1e-12)
