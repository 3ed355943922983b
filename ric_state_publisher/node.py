"""The ``ric_state_publisher`` node: robot_state_publisher's job for any URDF, in rclpy.

Publishes:
    /robot_description  std_msgs/String, the ``robot_description`` parameter (reliable,
                        transient local: a viewer that starts later gets it).
    /tf_static          tf2_msgs/TFMessage: every fixed joint (and the scene's fixed
                        frames), one message, reliable, transient local, depth 1; sent
                        again when ``robot_description`` changes.
    /tf                 tf2_msgs/TFMessage: every moving joint named in a /joint_states
                        message, stamped with that message's stamp (reliable, volatile,
                        depth 100: tf2's broadcaster QoS).
Subscribes:
    /joint_states       sensor_msgs/JointState (sensor-data QoS, as robot_state_publisher:
                        any publisher, reliable or not, e.g. ros2_control's
                        joint_state_broadcaster).

Parameters (robot_state_publisher's): ``robot_description`` (the URDF text; required),
``publish_frequency`` [Hz] (a joint's transform is sent again only once its last one is
1/publish_frequency older than the new state's stamp), ``ignore_timestamp`` (send every
state), ``frame_prefix`` (put before every frame name: ``left/`` gives ``left/base_link``).
Ours: ``world_frame`` (a fixed identity world_frame → root link; "" for none),
``crank_circle`` ([x, y, z, radius] of a crank in the world frame, or []: a fixed frame
``crank`` at its centre and a moving ``crank_handle`` from ``crank_joint``'s position) and
``extra_static`` (more fixed frames: flat list of name, parent, x, y, z, qx, qy, qz, qw as
strings, e.g. the F/T sensor's or a wall's).

A /joint_states message is handled as robot_state_publisher handles it: one whose name and
position lists differ in length is ignored (logged); names that are no moving joint of the
URDF are passed over; a moving joint the message does not name gets no transform from it,
so its child link (and everything below) has no transform until a message names it. The
node says that once per joint (a warning naming the joint and the link). When states go
back in time (a bag played again, a simulator reset) the next state is published at once.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ric_msgs_py import contract

from .core import SceneFrames, Transform, UrdfTree, frames_from_values

NODE_NAME = "ric_state_publisher"
TF, TF_STATIC = "/tf", "/tf_static"
# tf2_ros's broadcasters: /tf reliable, volatile, 100 deep; /tf_static reliable, transient
# local, 1 deep (one message holds every fixed frame, so a late listener gets them all).
TF_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
TF_STATIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
WARN_MISSING = (
    "joint {joint!r} is in no /joint_states message so far: link {link!r} and the links "
    "below it have no transform on /tf until one names it"
)
WARN_INVALID = "ignored a JointState message: {n} names but {p} positions"
WARN_BACKWARDS = "joint states moved back in time: publishing transforms again from now"


def _descriptor(text: str, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=read_only)


class StatePublisherNode(Node):
    """The node (see the module's text); its transforms come from :class:`SceneFrames`."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.declare_parameter(
            "robot_description", "", _descriptor("the robot's URDF (text); required")
        )
        self.declare_parameter(
            "publish_frequency",
            20.0,
            _descriptor("at most this many transforms of a joint per second of stamps [Hz]"),
        )
        self.declare_parameter(
            "ignore_timestamp", False, _descriptor("publish every state, whatever its stamp")
        )
        self.declare_parameter("frame_prefix", "", _descriptor("put before every frame name"))
        self.declare_parameter(
            "world_frame", "", _descriptor("fixed identity from this frame to the root link")
        )
        self.declare_parameter(
            "crank_circle",
            Parameter.Type.DOUBLE_ARRAY,
            _descriptor("[x, y, z, radius] of a crank in the world frame [m], or []"),
        )
        self.declare_parameter(
            "extra_static",
            Parameter.Type.STRING_ARRAY,
            _descriptor("fixed frames: name, parent, x, y, z, qx, qy, qz, qw, ..."),
        )
        self.declare_parameter(
            "task_state_topic",
            "",
            _descriptor(
                "a controller's task state (JointState with <label>_d targets, as "
                "/ric_controller/task_state): its target as the frame 'target' under 'task'; "
                "'' for none",
                read_only=True,
            ),
        )
        self.values = {
            name: self.get_parameter_or(name, Parameter(name, value=None)).value
            for name in (
                "robot_description",
                "publish_frequency",
                "ignore_timestamp",
                "frame_prefix",
                "world_frame",
                "crank_circle",
                "extra_static",
            )
        }
        self.frames = self._frames(self.values)
        self.last_callback_ns = -1
        self.warned_missing: set[str] = set()
        self.invalid_messages = 0
        self.states_seen = 0  # /joint_states messages received
        self._names_published: tuple[str, ...] = ()  # the names of the last state published
        from tf2_msgs.msg import TFMessage

        self._TFMessage = TFMessage
        self.pub_description = self.create_publisher(
            String, contract.relative(contract.ROBOT_DESCRIPTION), contract.DESCRIPTION_QOS
        )
        self.pub_tf = self.create_publisher(TFMessage, contract.relative(TF), TF_QOS)
        self.pub_static = self.create_publisher(
            TFMessage, contract.relative(TF_STATIC), TF_STATIC_QOS
        )
        # raw: a state that is not due (most of them at 1 kHz) costs its stamp's 8 bytes
        # read, not a deserialization
        self.create_subscription(
            JointState,
            contract.relative(contract.JOINT_STATES),
            self.on_joint_state_cdr,
            qos_profile_sensor_data,
            raw=True,
        )
        topic = str(self.get_parameter("task_state_topic").value)
        if topic:
            self.create_subscription(
                JointState, contract.relative(topic), self.on_task_state_cdr, 10, raw=True
            )
        self.add_on_set_parameters_callback(self._check)
        self.add_post_set_parameters_callback(self._apply)
        self.pub_description.publish(String(data=self.values["robot_description"]))
        self.publish_static()
        tree = self.frames.tree
        self.get_logger().info(
            f"robot initialized: root {tree.root!r}, {len(tree.moving)} moving, "
            f"{len(tree.fixed)} fixed joints"
            + (f", {len(tree.skipped)} floating left out" if tree.skipped else "")
        )

    @property
    def tree(self) -> UrdfTree:
        return self.frames.tree

    @staticmethod
    def _frames(v: dict) -> SceneFrames:
        """The frames of parameter values ``v``; ValueError naming what is wrong."""
        return frames_from_values({k: x for k, x in v.items() if x is not None})

    # -- parameters: check in the on-set callback, apply after ---------------------
    def _check(self, params) -> SetParametersResult:
        try:
            self._frames({**self.values, **{p.name: p.value for p in params}})
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, params) -> None:
        changed = {p.name: p.value for p in params if p.name in self.values}
        if not changed:
            return
        self.values.update(changed)
        self.frames = self._frames(self.values)
        self._names_published = ()
        if "robot_description" in changed:
            self.pub_description.publish(String(data=self.values["robot_description"]))
            self.warned_missing.clear()
        self.publish_static()

    # -- transforms --------------------------------------------------------------------
    def static_transforms(self) -> list[Transform]:
        return self.frames.static()

    def publish_static(self) -> None:
        stamp = self.get_clock().now().to_msg()
        self.pub_static.publish(self._message(self.frames.static(), stamp))

    def _message(self, transforms: list[Transform], stamp):
        from geometry_msgs.msg import TransformStamped

        msg = self._TFMessage()
        for t in transforms:
            ts = TransformStamped()
            ts.header.stamp = stamp
            ts.header.frame_id = t.parent
            ts.child_frame_id = t.child
            tr, r = ts.transform.translation, ts.transform.rotation
            tr.x, tr.y, tr.z = (float(v) for v in t.translation)
            r.x, r.y, r.z, r.w = (float(v) for v in t.rotation)
            msg.transforms.append(ts)
        return msg

    def on_joint_state_cdr(self, data: bytes) -> None:
        """A serialized JointState: its stamp (the first field, after the 4-byte CDR
        header) decides whether it is due before it is deserialized."""
        self.states_seen += 1
        self._check_time()
        if len(data) >= 12 and self._names_published:
            if not self.frames.due(_cdr_stamp_ns(data), self._names_published):
                return
        from rclpy.serialization import deserialize_message

        try:
            msg = deserialize_message(data, JointState)
        except Exception:  # noqa: BLE001 - a malformed message is counted, not fatal
            self.invalid_messages += 1
            return
        self.on_joint_state(msg)

    def _check_time(self) -> None:
        """The node's clock went back (a bag played again, a simulator reset): publish
        from the next state on, as robot_state_publisher does."""
        now = self.get_clock().now().nanoseconds
        if self.last_callback_ns > now:
            self.get_logger().warning(WARN_BACKWARDS)
            self.frames.forget()
        self.last_callback_ns = now

    def on_joint_state(self, msg: JointState) -> None:
        names, positions = list(msg.name), list(msg.position)
        if len(names) != len(positions):
            self.invalid_messages += 1
            self.get_logger().warning(
                WARN_INVALID.format(n=len(names), p=len(positions)),
                throttle_duration_sec=5.0,
            )
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        transforms = self.frames.joint_state(stamp_ns, names, positions)
        if transforms is None:
            return
        self._names_published = tuple(names)
        for name in self.frames.missing():
            if name not in self.warned_missing:
                self.warned_missing.add(name)
                link = self.tree.moving[name].child
                self.get_logger().warning(WARN_MISSING.format(joint=name, link=link))
        self.pub_tf.publish(self._message(transforms, msg.header.stamp))

    def on_task_state_cdr(self, data: bytes) -> None:
        """A serialized task state: its target (``<label>_d`` positions) as ``task`` →
        ``target`` on /tf, at most publish_frequency per second of stamps."""
        if len(data) < 12:
            return
        stamp_ns = _cdr_stamp_ns(data)
        last = self.frames.target_published_ns
        if last is not None and not self.frames.ignore_timestamp:
            if last <= stamp_ns < last + int(1e9 / self.frames.frequency):
                return  # not due: not deserialized
        from rclpy.serialization import deserialize_message

        try:
            msg = deserialize_message(data, JointState)
        except Exception:  # noqa: BLE001 - a malformed message is counted, not fatal
            self.invalid_messages += 1
            return
        t = self.frames.task_state(stamp_ns, dict(zip(msg.name, msg.position)))
        if t is not None:
            self.pub_tf.publish(self._message([t], msg.header.stamp))


def _cdr_stamp_ns(data: bytes) -> int:
    """The header stamp [ns] of a serialized stamped message (sec, nanosec after the
    4-byte CDR encapsulation header)."""
    sec = int.from_bytes(data[4:8], "little", signed=True)
    return sec * 1_000_000_000 + int.from_bytes(data[8:12], "little")


USAGE = (
    "usage: ric state-publisher [--urdf FILE] [--ros-args -p publish_frequency:=50.0 ...]\n"
    "  --urdf FILE  the robot description from a file (or -p robot_description:=... /\n"
    "               a params file; a URDF with comments or colons is best given so)"
)


def _own_args(argv: list[str]) -> tuple[list[str], str | None]:
    """(argv without ``--urdf FILE``, FILE or None); ``--urdf`` outside ``--ros-args``."""
    out, urdf, ros, k = [], None, False, 0
    while k < len(argv):
        arg = argv[k]
        if arg == "--ros-args":
            ros = True
        elif arg == "--" and ros:
            ros = False
        elif not ros and arg == "--urdf" and k + 1 < len(argv):
            urdf = argv[k + 1]
            k += 2
            continue
        out.append(arg)
        k += 1
    return out, urdf


def main(argv: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; a robot description or parameter it cannot use
    ends it with status 2 and the reason."""
    import os
    import sys
    from pathlib import Path

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ric_msgs_py.dds import use_project_profile
    from ric_msgs_py.process import StopFlag, exit_with_parent, make_executor, wants_help

    argv = sys.argv if argv is None else argv
    if wants_help(argv):
        print(f"{USAGE}\n\n{__doc__}")
        return 0
    argv, urdf = _own_args(list(argv))
    overrides = []
    if urdf is not None:
        try:
            overrides = [Parameter("robot_description", value=Path(urdf).read_text())]
        except OSError as exc:
            print(f"{NODE_NAME}: --urdf {urdf}: {exc.strerror}", file=sys.stderr)
            return 2
    stop = StopFlag()
    exit_with_parent()
    use_project_profile(os.environ)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            node = StatePublisherNode(parameter_overrides=overrides)
        except ValueError as exc:
            print(f"{NODE_NAME}: {exc}", file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        try:
            while not stop and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0
