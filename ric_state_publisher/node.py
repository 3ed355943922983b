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

import math

import numpy as np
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

from ric_bringup.transforms import CRANK_FRAME, HANDLE_FRAME
from ric_msgs_py import contract

from .core import Transform, UrdfTree

NODE_NAME = "ric_state_publisher"
TF, TF_STATIC = "/tf", "/tf_static"
CRANK_JOINT = contract.CRANK_JOINT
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
ERR_FREQUENCY = "publish_frequency must be above 0 and at most 1000 Hz"
ERR_EMPTY = "robot_description must not be empty"
ERR_CRANK = "crank_circle must be [] or [x, y, z, radius] (finite, radius > 0)"
ERR_EXTRA = "extra_static must be groups of 9: name, parent, x, y, z, qx, qy, qz, qw"
WARN_MISSING = (
    "joint {joint!r} is in no /joint_states message so far: link {link!r} and the links "
    "below it have no transform on /tf until one names it"
)
WARN_INVALID = "ignored a JointState message: {n} names but {p} positions"
WARN_BACKWARDS = "joint states moved back in time: publishing transforms again from now"


TASK_FRAME, TARGET_FRAME = "task", "target"


def target_transform(values: dict[str, float], prefix: str = "") -> Transform | None:
    """``task`` → ``target`` of a task state's targets {name: value}: polar (``phi_d``,
    ``r_d``: the point at angle phi_d [rad] and distance r_d [m] about the task frame's
    origin, its x axis turned by phi_d about z), position (``x_d``, ``y_d``[, ``z_d``] [m])
    or pose (and ``rx_d``, ``ry_d``, ``rz_d``: the rotation vector [rad] of the target
    orientation); None for a state without targets or with a non-finite one."""
    if "phi_d" in values and "r_d" in values:
        phi, r = values["phi_d"], values["r_d"]
        p = np.array([r * math.cos(phi), r * math.sin(phi), 0.0])
        q = np.array([0.0, 0.0, math.sin(phi / 2), math.cos(phi / 2)])
    elif "x_d" in values and "y_d" in values:
        p = np.array([values["x_d"], values["y_d"], values.get("z_d", 0.0)])
        rv = np.array([values.get(k, 0.0) for k in ("rx_d", "ry_d", "rz_d")])
        angle = float(np.linalg.norm(rv))
        q = np.array([0.0, 0.0, 0.0, 1.0])
        if angle > 0.0:
            q = np.array([*(rv / angle * math.sin(angle / 2)), math.cos(angle / 2)])
    else:
        return None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        return None
    return Transform(prefix + TASK_FRAME, prefix + TARGET_FRAME, p, q)


def _descriptor(text: str, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, read_only=read_only)


def _extra(values: list[str]) -> list[Transform]:
    if len(values) % 9:
        raise ValueError(ERR_EXTRA)
    out = []
    for k in range(0, len(values), 9):
        name, parent, *numbers = values[k : k + 9]
        try:
            v = np.array([float(x) for x in numbers])
        except ValueError:
            raise ValueError(ERR_EXTRA) from None
        if not np.all(np.isfinite(v)) or np.linalg.norm(v[3:]) == 0.0:
            raise ValueError(ERR_EXTRA)
        out.append(Transform(parent, name, v[:3], v[3:] / np.linalg.norm(v[3:])))
    return out


def _crank(values) -> tuple[np.ndarray, float] | None:
    values = list(values)
    if not values:
        return None
    if len(values) != 4 or not all(math.isfinite(v) for v in values) or values[3] <= 0:
        raise ValueError(ERR_CRANK)
    return np.array(values[:3], float), float(values[3])


class StatePublisherNode(Node):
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
        text = self.get_parameter("robot_description").value
        if not text:
            raise ValueError(ERR_EMPTY)
        frequency = float(self.get_parameter("publish_frequency").value)
        if not 0.0 < frequency <= 1000.0:
            raise ValueError(ERR_FREQUENCY)
        self.tree = UrdfTree(text)
        self.frequency = frequency
        self.ignore_timestamp = bool(self.get_parameter("ignore_timestamp").value)
        self.prefix = str(self.get_parameter("frame_prefix").value)
        self.world_frame = str(self.get_parameter("world_frame").value)
        circle = self.get_parameter_or("crank_circle", Parameter("c", value=[])).value
        self.crank = _crank(circle or [])
        self.extra = _extra(
            list(self.get_parameter_or("extra_static", Parameter("e", value=[])).value or [])
        )
        self.last_published_ns: dict[str, int] = {}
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
        self.target_published_ns: int | None = None
        if topic:
            self.create_subscription(
                JointState, contract.relative(topic), self.on_task_state_cdr, 10, raw=True
            )
        self.add_on_set_parameters_callback(self._check)
        self.add_post_set_parameters_callback(self._apply)
        self.pub_description.publish(String(data=text))
        self.publish_static()
        self.get_logger().info(
            f"robot initialized: root {self.tree.root!r}, {len(self.tree.moving)} moving, "
            f"{len(self.tree.fixed)} fixed joints"
            + (f", {len(self.tree.skipped)} floating left out" if self.tree.skipped else "")
        )

    # -- parameters: check in the on-set callback, apply after ---------------------
    def _check(self, params) -> SetParametersResult:
        for p in params:
            try:
                if p.name == "robot_description":
                    if not p.value:
                        raise ValueError(ERR_EMPTY)
                    UrdfTree(p.value)
                elif p.name == "publish_frequency" and not 0.0 < float(p.value) <= 1000.0:
                    raise ValueError(ERR_FREQUENCY)
                elif p.name == "crank_circle":
                    _crank(p.value or [])
                elif p.name == "extra_static":
                    _extra(list(p.value or []))
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, params) -> None:
        static = False
        for p in params:
            if p.name == "robot_description":
                self.tree = UrdfTree(p.value)
                self.pub_description.publish(String(data=p.value))
                self.last_published_ns.clear()
                self.warned_missing.clear()
                static = True
            elif p.name == "publish_frequency":
                self.frequency = float(p.value)
            elif p.name == "ignore_timestamp":
                self.ignore_timestamp = bool(p.value)
            elif p.name == "frame_prefix":
                self.prefix = str(p.value)
                static = True
            elif p.name == "world_frame":
                self.world_frame = str(p.value)
                static = True
            elif p.name == "crank_circle":
                self.crank = _crank(p.value or [])
                static = True
            elif p.name == "extra_static":
                self.extra = _extra(list(p.value or []))
                static = True
        if static:
            self.publish_static()

    # -- transforms --------------------------------------------------------------------
    def static_transforms(self) -> list[Transform]:
        """Every fixed frame: the URDF's fixed joints, world → root, the crank's centre and
        ``extra_static``, frame names with the prefix."""
        out = self.tree.static(self.prefix)
        ident = np.array([0.0, 0.0, 0.0, 1.0])
        if self.world_frame and self.world_frame != self.tree.root:
            out.append(
                Transform(self.prefix + self.world_frame, self.prefix + self.tree.root,
                          np.zeros(3), ident)
            )  # fmt: skip
        if self.crank is not None and self.world_frame:
            out.append(
                Transform(self.prefix + self.world_frame, self.prefix + CRANK_FRAME,
                          self.crank[0].copy(), ident)
            )  # fmt: skip
        for t in self.extra:
            out.append(
                Transform(self.prefix + t.parent, self.prefix + t.child, t.translation, t.rotation)
            )
        return out

    def publish_static(self) -> None:
        stamp = self.get_clock().now().to_msg()
        self.pub_static.publish(self._message(self.static_transforms(), stamp))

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
        if len(data) >= 12 and self._names_published:
            sec = int.from_bytes(data[4:8], "little", signed=True)
            stamp_ns = sec * 1_000_000_000 + int.from_bytes(data[8:12], "little")
            if not self._due(stamp_ns, self._names_published) and not self._went_back():
                return
        from rclpy.serialization import deserialize_message

        try:
            msg = deserialize_message(data, JointState)
        except Exception:  # noqa: BLE001 - a malformed message is counted, not fatal
            self.invalid_messages += 1
            return
        self.on_joint_state(msg)

    def _went_back(self) -> bool:
        return self.last_callback_ns > self.get_clock().now().nanoseconds

    def _due(self, stamp_ns: int, names) -> bool:
        """Whether a state of ``names`` stamped ``stamp_ns`` is to be published: its least
        recently published joint's last transform is 1/publish_frequency older (a joint
        never published: due), or the stamp went back (a new run of stamps)."""
        if self.ignore_timestamp:
            return True
        oldest = min((self.last_published_ns.get(n, -(2**62)) for n in names), default=0)
        return stamp_ns >= oldest + int(1e9 / self.frequency) or stamp_ns < oldest

    def on_joint_state(self, msg: JointState) -> None:
        names, positions = list(msg.name), list(msg.position)
        if len(names) != len(positions):
            self.invalid_messages += 1
            self.get_logger().warning(
                WARN_INVALID.format(n=len(names), p=len(positions)),
                throttle_duration_sec=5.0,
            )
            return
        now = self.get_clock().now().nanoseconds
        if self.last_callback_ns > now:
            self.get_logger().warning(WARN_BACKWARDS)
            self.last_published_ns.clear()
        self.last_callback_ns = now
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if not self._due(stamp_ns, names):
            return
        positions_by_name = dict(zip(names, positions))
        transforms = self.tree.moving_transforms(positions_by_name, self.prefix)
        if self.crank is not None and CRANK_JOINT in positions_by_name:
            transforms.append(self._handle(positions_by_name[CRANK_JOINT]))
        self._say_missing(positions_by_name)
        self.pub_tf.publish(self._message(transforms, msg.header.stamp))
        for n in names:
            self.last_published_ns[n] = stamp_ns
        self._names_published = tuple(names)

    def on_task_state_cdr(self, data: bytes) -> None:
        """A serialized task state: its target (``<label>_d`` positions) as ``task`` →
        ``target`` on /tf, at most publish_frequency per second of stamps."""
        if len(data) < 12:
            return
        stamp_ns = int.from_bytes(data[4:8], "little", signed=True) * 1_000_000_000
        stamp_ns += int.from_bytes(data[8:12], "little")
        last = self.target_published_ns
        period = int(1e9 / self.frequency)
        if last is not None and last <= stamp_ns < last + period and not self.ignore_timestamp:
            return
        from rclpy.serialization import deserialize_message

        try:
            msg = deserialize_message(data, JointState)
        except Exception:  # noqa: BLE001 - a malformed message is counted, not fatal
            self.invalid_messages += 1
            return
        t = target_transform(dict(zip(msg.name, msg.position)), self.prefix)
        if t is None:
            return
        self.target_published_ns = stamp_ns
        self.pub_tf.publish(self._message([t], msg.header.stamp))

    def _handle(self, angle: float) -> Transform:
        """crank → crank_handle: on the circle at ``angle`` [rad], turned with it."""
        assert self.crank is not None
        radius = self.crank[1]
        return Transform(
            self.prefix + CRANK_FRAME,
            self.prefix + HANDLE_FRAME,
            np.array([radius * math.cos(angle), radius * math.sin(angle), 0.0]),
            np.array([0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]),
        )

    def _say_missing(self, positions: dict) -> None:
        named = self.tree.with_mimics(positions)
        for name, j in self.tree.moving.items():
            if name not in named and name not in self.warned_missing:
                self.warned_missing.add(name)
                self.get_logger().warning(WARN_MISSING.format(joint=name, link=j.child))


def main(argv: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; a robot description or parameter it cannot use
    ends it with status 2 and the reason."""
    import os
    import sys

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ric_msgs_py.dds import use_project_profile
    from ric_msgs_py.process import StopFlag, exit_with_parent, make_executor, wants_help

    argv = sys.argv if argv is None else argv
    if wants_help(argv):
        print(f"usage: ric state-publisher --ros-args -p robot_description:=<URDF>\n\n{__doc__}")
        return 0
    stop = StopFlag()
    exit_with_parent()
    use_project_profile(os.environ)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            node = StatePublisherNode()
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
