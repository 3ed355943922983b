"""The arm's link frames and the task's frames as tf2 transforms, for bags and views.

The transforms a run records come from its state publisher (:mod:`ric_state_publisher`):
live in a ROS run (the monitor records its /tf and /tf_static), and through its own code
(:class:`TransformRecorder`) in an in-process run. :func:`tf_message_cdr` serializes a
``tf2_msgs/msg/TFMessage`` with rosbags' Jazzy type store (no rclpy needed).

:class:`TransformTree` (the controller's model,
:class:`ric_controller.model.RobotModel`, from the same URDF) places the run's crank from its
resolved configuration (:func:`tree_from_params`) and gives the live view its frame names;
its joint transforms are the tests' independent check of the state publisher's.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any

import numpy as np

# one parent → child transform type for the recording's and the state publisher's frames
from ric_state_publisher.core import Transform

ERR_NO_LINK = "URDF {path}: joint {joint!r} names link {link!r}, which the model does not have"
CRANK_FRAME = "crank"
HANDLE_FRAME = "crank_handle"


def _urdf_root(urdf: str):
    """The parsed URDF of ``urdf``: a file's path, or the URDF text itself."""
    if urdf.lstrip().startswith("<"):
        return ET.fromstring(urdf)
    return ET.parse(urdf).getroot()


def _urdf_joints(urdf: str) -> list[tuple[str, str, str, str]]:
    """(name, type, parent link, child link) of every joint of a URDF (path or text), in
    file order."""
    root = _urdf_root(urdf)
    return [
        (j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"))
        for j in root.findall("joint")
    ]


def _quaternion(R: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    q = pin.Quaternion(np.asarray(R, float))
    return np.array([q.x, q.y, q.z, q.w])


def _relative(parent, child) -> tuple[np.ndarray, np.ndarray]:
    rel = parent.actInv(child)
    return rel.translation.copy(), _quaternion(rel.rotation)


class TransformTree:
    """Transforms of one arm (URDF) and, optionally, a crank.

    Args:
        urdf_path: the arm's URDF: a file's path, or the URDF text itself (as
            :func:`ric_msgs_py.robot.robot_text` gives it, the probe included).
        world_frame: the fixed frame of the world (the wrench's frame); a static identity
            transform joins it to the URDF's root link when they differ.
        crank: (centre (2,), radius, height z) of a crank in the world frame, or None.
        ee_frame: the end-effector's link.
    """

    def __init__(
        self, urdf_path: str, world_frame: str = "world", crank=None, ee_frame: str = "ee"
    ) -> None:
        import pinocchio as pin

        from ric_controller.model import RobotModel

        self._pin = pin
        urdf = str(urdf_path)
        joints = _urdf_joints(urdf)
        # the controller's model, every movable joint kept (friction and gravity do not
        # enter the kinematics); its end-effector frame the root link when the URDF has no
        # ``ee_frame`` (a tree that only draws the arm needs none)
        named = {n for j in joints for n in (j[0], j[2], j[3])}
        root = next(iter(sorted({j[2] for j in joints} - {j[3] for j in joints})), None)
        model_ee = ee_frame if ee_frame in named else (root or "universe")
        self.robot = RobotModel(urdf, ee_frame=model_ee, friction=0.0)
        self.model, self.data = self.robot.model, self.robot.data
        self.world_frame = world_frame
        self.ee_frame = ee_frame
        self.joint_names = [self.model.names[i] for i in range(1, self.model.njoints)]
        # every frame of the URDF by name: the frames a wrench may be given in
        self.frame_names = [f.name for f in self.model.frames]
        self._joints = []
        for name, kind, parent, child in joints:
            ids = []
            for link in (parent, child):
                if not self.model.existFrame(link, pin.FrameType.BODY):
                    raise ValueError(ERR_NO_LINK.format(path=urdf_path, joint=name, link=link))
                ids.append(self.model.getFrameId(link, pin.FrameType.BODY))
            self._joints.append((kind != "fixed", parent, child, *ids))
        self.root = root if root is not None else self.model.frames[0].name
        self.crank = None
        if crank is not None:
            centre, radius, z = crank
            self.crank = (np.array([centre[0], centre[1], z], float), float(radius))

    def configuration(self, angles: dict[str, float]) -> np.ndarray:
        """The model's joint vector (every movable joint, in the model's order) with
        ``angles`` {joint name: angle [rad]}; any other joint at 0 clipped into its limits
        (where the simulator holds a joint nobody controls)."""
        from ric_controller.model import configuration_of

        return configuration_of(self.model, angles)

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Position (3,) of ``frame`` in the world at the joint vector ``q`` [m]."""
        self._placements(q)
        return self.data.oMf[self.model.getFrameId(frame)].translation.copy()

    def _placements(self, q: np.ndarray) -> None:
        """Every frame's placement at ``q``: Pinocchio's configuration (nq,), or one angle
        per joint in the model's order (a continuous joint's is turned into its
        (cos, sin))."""
        q = np.asarray(q, float)
        if len(q) != self.model.nq:
            q = self.robot.configuration(q)
        self._pin.framesForwardKinematics(self.model, self.data, q)

    def static(self) -> list[Transform]:
        """The transforms that never change: fixed joints, world → root, world → crank."""
        out = []
        if self.root != self.world_frame:
            out.append(
                Transform(self.world_frame, self.root, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
            )
        self._placements(self._pin.neutral(self.model))
        for moving, parent, child, pid, cid in self._joints:
            if not moving:
                out.append(
                    Transform(parent, child, *_relative(self.data.oMf[pid], self.data.oMf[cid]))
                )
        if self.crank is not None:
            out.append(
                Transform(
                    self.world_frame,
                    CRANK_FRAME,
                    self.crank[0].copy(),
                    np.array([0.0, 0.0, 0.0, 1.0]),
                )
            )
        return out

    def moving(self, q: np.ndarray, crank_angle: float | None = None) -> list[Transform]:
        """The transforms of the moving joints at joint angles ``q`` (m,) [rad], and the
        crank handle at ``crank_angle`` [rad] if there is a crank."""
        self._placements(q)
        out = [
            Transform(parent, child, *_relative(self.data.oMf[pid], self.data.oMf[cid]))
            for moving, parent, child, pid, cid in self._joints
            if moving
        ]
        if self.crank is not None and crank_angle is not None:
            c, s = math.cos(crank_angle), math.sin(crank_angle)
            out.append(
                Transform(
                    CRANK_FRAME,
                    HANDLE_FRAME,
                    np.array([self.crank[1] * c, self.crank[1] * s, 0.0]),
                    np.array([0.0, 0.0, math.sin(crank_angle / 2), math.cos(crank_angle / 2)]),
                )
            )
        return out


def compose(transforms: list[Transform], frame: str, root: str) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and rotation matrix (3, 3) of ``frame`` in ``root`` by chaining the
    parent → child transforms of ``transforms`` (as a tf2 buffer would)."""
    import pinocchio as pin

    by_child = {t.child: t for t in transforms}
    M = pin.SE3.Identity()
    while frame != root:
        t = by_child[frame]
        x, y, z, w = t.rotation
        step = pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), t.translation)
        M = step * M
        frame = t.parent
    return M.translation.copy(), M.rotation.copy()


def tf_message_cdr(transforms: list[Transform], stamp_ns: int, store=None) -> bytes:
    """A ``tf2_msgs/msg/TFMessage`` of ``transforms``, all stamped ``stamp_ns``, as CDR."""
    if store is None:
        from .bag import typestore

        store = typestore()
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vector3, Quaternion = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Tf, Ts = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/TransformStamped"]
    stamp = Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
    msg = T["tf2_msgs/msg/TFMessage"](
        transforms=[
            Ts(
                header=Header(stamp=stamp, frame_id=t.parent),
                child_frame_id=t.child,
                transform=Tf(
                    translation=Vector3(
                        x=float(t.translation[0]),
                        y=float(t.translation[1]),
                        z=float(t.translation[2]),
                    ),
                    rotation=Quaternion(
                        x=float(t.rotation[0]),
                        y=float(t.rotation[1]),
                        z=float(t.rotation[2]),
                        w=float(t.rotation[3]),
                    ),
                ),
            )
            for t in transforms
        ]
    )
    return bytes(store.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))


def tree_from_params(sim: Mapping[str, Any], world_frame: str = "world") -> TransformTree:
    """The transforms of a run from the simulator's parameters ``sim`` (every one, as the
    run resolved them: :attr:`ric_bringup.running.run_config.RunConfig.sim`), as the
    simulator builds its world: the URDF of :func:`ric_msgs_py.robot.robot_text` (the probe
    included), the end-effector link, and the crank in an environment of kind ``crank``
    (:func:`ric_sim.environment.environment_kind`), at ``crank.centre`` (the run's
    configuration computes it where the files gave none: the initial end-effector
    position + (radius, 0)) and the initial end-effector's height."""
    from ric_msgs_py import robot
    from ric_sim.environment import environment_kind

    p = _shared(sim)
    text = robot.robot_text(p)
    ee = sim["ee_link"]
    tree = TransformTree(text, world_frame, ee_frame=ee)
    if environment_kind(sim["environment"]) != "crank":
        return tree
    names = robot.controlled_joints(text, p["controlled_joints"])
    q0 = tree.configuration(dict(zip(names, np.deg2rad(p["initial_joint_angles_deg"]))))
    p0 = tree.frame_position(q0, ee)
    radius = float(sim["crank.radius"])
    centre = list(sim["crank.centre"]) or (p0[:2] + np.array([radius, 0.0])).tolist()
    tree.crank = (np.array([centre[0], centre[1], p0[2]], float), radius)
    return tree


def _shared(sim: Mapping[str, Any]) -> dict:
    """The shared parameters (:data:`ric_msgs_py.robot.SHARED_PARAMS`: the arm, its probe)
    of the node values ``sim``, arrays as lists."""
    from ric_msgs_py import robot

    return {
        s.name: list(sim[s.name]) if isinstance(sim[s.name], tuple) else sim[s.name]
        for s in robot.SHARED_PARAMS
    }


def scene_from_params(sim: Mapping[str, Any]) -> tuple[str, tuple | None]:
    """(URDF text, crank (centre (2,), radius, z) or None) of a run from the simulator's
    parameters ``sim`` (every one), as :func:`tree_from_params` builds them."""
    from ric_msgs_py import robot

    tree = tree_from_params(sim)
    text = robot.robot_text(_shared(sim))
    if tree.crank is None:
        return text, None
    return text, (tree.crank[0][:2].copy(), tree.crank[1], float(tree.crank[0][2]))


TF_RATE_HZ = 50.0  # transforms per simulated second in a recording and a live view


class TransformRecorder:
    """A recorder (``add_topic``/``write``/``maybe_flush``/``close``, as
    :class:`~ric_bringup.record.bag.BagRecorder`) that also writes ``/tf`` and, once, ``/tf_static``
    (tf2_msgs/msg/TFMessage), for a run without a live state publisher (in-process): the
    transforms come from the state publisher's own code
    (:class:`ric_state_publisher.core.SceneFrames`) fed the states and task states written,
    so they are what the live node publishes in a ROS run."""

    TF, TF_STATIC = "/tf", "/tf_static"

    def __init__(self, inner, frames) -> None:
        import ric_msgs_py as contract

        from .bag import typestore

        self.inner = inner
        self.counts = inner.counts
        self._store = typestore()
        self._frames = frames
        self._state_topic = contract.JOINT_STATES
        self._task_topic = contract.CONTROLLER_TOPICS["task_state"]
        self._parse = contract.parse_joint_state_cdr
        self._static = tf_message_cdr(frames.static(), 0, self._store)
        inner.add_topic(self.TF, "tf2_msgs/msg/TFMessage")
        inner.add_topic(self.TF_STATIC, "tf2_msgs/msg/TFMessage")
        self._static_written = False
        self._last_stamp: int | None = None
        self._names: list[str] = []  # the joints of the last state sent

    def add_topic(self, topic: str, type_name: str, *args) -> None:
        self.inner.add_topic(topic, type_name, *args)

    def _joint_state(self, data: bytes) -> tuple[int, list, list] | None:
        try:
            msg = self._store.deserialize_cdr(data, "sensor_msgs/msg/JointState")
        except Exception:  # a malformed state is the nodes' to refuse; it is not drawn
            return None
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return stamp, list(msg.name), [float(p) for p in msg.position]

    def write(self, topic: str, data: bytes, log_time_ns: int, *args) -> None:
        self.inner.write(topic, data, log_time_ns, *args)
        if topic == self._state_topic:
            if not self._static_written:
                self.inner.write(self.TF_STATIC, self._static, log_time_ns)
                self._static_written = True
            if self._names and len(data) >= 12:  # not due: not deserialized (most states)
                stamp = int.from_bytes(data[4:8], "little", signed=True) * 1_000_000_000
                stamp += int.from_bytes(data[8:12], "little")
                went_back = self._last_stamp is not None and stamp < self._last_stamp
                if not went_back and not self._frames.due(stamp, self._names):
                    self._last_stamp = stamp
                    return
            state = self._joint_state(data)
            if state is None or len(state[1]) != len(state[2]):
                return
            stamp, names, positions = state
            if self._last_stamp is not None and stamp < self._last_stamp:
                self._frames.forget()  # a reset: as the live node, publish again from now
            self._last_stamp = stamp
            moving = self._frames.joint_state(stamp, names, positions)
            if moving is not None:
                self._names = names
                self.inner.write(self.TF, tf_message_cdr(moving, stamp, self._store), log_time_ns)
        elif topic == self._task_topic:
            state = self._joint_state(data)
            if state is None:
                return
            stamp, names, positions = state
            target = self._frames.task_state(stamp, dict(zip(names, positions)))
            if target is not None:
                self.inner.write(self.TF, tf_message_cdr([target], stamp, self._store), log_time_ns)

    def maybe_flush(self) -> None:
        self.inner.maybe_flush()

    def close(self) -> None:
        self.inner.close()
