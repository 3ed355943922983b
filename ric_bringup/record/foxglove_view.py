"""The running system in the Foxglove app: a WebSocket server (foxglove-sdk) fed by the
orchestrator's recorder.

What a client sees:
- every recorded ROS topic as it is (CDR with its ``ros2msg`` schema), so Foxglove's plot,
  raw-message and diagnostics panels work on the real messages;
- ``/robot_description`` (std_msgs/String, the URDF) once a second, for the 3-D panel's
  URDF layer, and the URDF's mesh files through the server's asset handler;
- ``/tf`` (foxglove.FrameTransforms): every frame of the run's /tf and /tf_static (the
  state publisher's: the links, the crank, the task and its target), as they come;
- ``/ric/scene`` (foxglove.SceneUpdate): the end-effector's target, its path and the
  measured force as an arrow;
- ``/ric/impedance`` (JSON): the task coordinates, their targets and errors, and each
  joint's torque and its parts, under names a plot panel can pick.

The server binds to 127.0.0.1 unless told otherwise: a run's data is not offered to the
network by accident.
"""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path

import numpy as np

from .transforms import TransformTree

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
SCENE_RATE_HZ = 20.0  # scene and impedance updates per simulated second
PATH_POINTS = 400  # end-effector path kept in the scene
DESCRIPTION_PERIOD_S = 1.0  # the URDF is sent again this often (wall clock), for late joiners

TOPIC_TF, TOPIC_SCENE, TOPIC_IMPEDANCE = "/tf", "/ric/scene", "/ric/impedance"
TOPIC_DESCRIPTION = "/robot_description"


class FoxgloveView:
    """A recorder-like sink (``add_topic``/``write``/``maybe_flush``/``close``) that
    serves what it is given to Foxglove clients.

    Args:
        tree: the run's frames (:class:`~ric_bringup.record.transforms.TransformTree`).
        urdf_path: the URDF sent on /robot_description, a file's path or the URDF text
            itself; the mesh files it names (and a path's folder) are served as assets.
        host, port: where the WebSocket server listens (port 0: any free port).
        frame_prefix: what the run's state publisher puts before every frame name (a
            namespaced run's ``left/``).
    """

    def __init__(
        self,
        tree: TransformTree,
        urdf_path: str,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        frame_prefix: str = "",
    ) -> None:
        import foxglove
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

        from .bag import typestore

        self._fg = foxglove
        self._store = typestore()
        self.counts: dict[str, int] = {}
        self._context = foxglove.Context()  # channels of this view only
        text = urdf_path if urdf_path.lstrip().startswith("<") else Path(urdf_path).read_text()
        self._urdf_dir = (
            None if urdf_path.lstrip().startswith("<") else Path(urdf_path).resolve().parent
        )
        # the files the URDF names by absolute path (robot_text makes mesh paths absolute)
        self._named = {Path(f).resolve() for f in re.findall(r'filename\s*=\s*"(/[^"]+)"', text)}
        self.server = foxglove.start_server(
            name="ric", host=host, port=port, context=self._context, asset_handler=self._asset
        )
        self.host, self.port = host, self.server.port
        self._channels: dict[str, object] = {}
        self._tf = FrameTransformsChannel(TOPIC_TF, context=self._context)
        self._scene = SceneUpdateChannel(TOPIC_SCENE, context=self._context)
        self._impedance = foxglove.Channel(
            TOPIC_IMPEDANCE, message_encoding="json", context=self._context
        )
        self._description = self._raw_channel(TOPIC_DESCRIPTION, "std_msgs/msg/String")
        self._urdf_cdr = bytes(
            self._store.serialize_cdr(
                self._store.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String"
            )
        )
        self._sent_description = -math.inf
        self._tree = tree
        self._prefix = frame_prefix
        self._static: dict[str, object] = {}  # child frame -> its fixed transform
        self._moving: dict[str, object] = {}  # child frame -> its newest transform
        self._path: list[list[float]] = []
        self._force = np.zeros(3)
        self._force_frame = tree.world_frame
        self._wrench_frames = frozenset(tree.frame_names) | {tree.world_frame}
        self._target: np.ndarray | None = None
        self._next_scene_ns = 0
        import ric_msgs_py as contract

        self._contract = contract
        self._tf_topics = ("/tf", "/tf_static")
        self._wrench_topic = contract.WRENCH
        self._task_topic = contract.CONTROLLER_TOPICS["task_state"]
        self._torque_topic = contract.CONTROLLER_TOPICS["torques"]
        self._last_task: dict | None = None
        self._last_torques: dict | None = None

    # -- the recorder interface -------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, *args) -> None:
        if topic in self._tf_topics:  # served as foxglove FrameTransforms on /tf
            self.counts.setdefault(topic, 0)
            return
        if topic not in self._channels:
            self._channels[topic] = self._raw_channel(topic, type_name)
        self.counts.setdefault(topic, 0)

    def write(self, topic: str, data: bytes, log_time_ns: int, *args) -> None:
        channel = self._channels.get(topic)
        if channel is not None:
            channel.log(data, log_time=log_time_ns)
            self.counts[topic] += 1
        if topic in self._tf_topics:
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self._on_tf(data, log_time_ns, static=topic == "/tf_static")
        elif topic == self._wrench_topic:
            self._on_wrench(data)
        elif topic == self._task_topic:
            self._last_task = self._joint_state_dict(data, "position")
        elif topic == self._torque_topic:
            self._last_torques = self._joint_state_dict(data, "effort")

    def maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self._sent_description >= DESCRIPTION_PERIOD_S:
            self._description.log(self._urdf_cdr, log_time=time.time_ns())
            self._sent_description = now

    def close(self) -> None:
        self.server.stop()

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # -- what a client sees -----------------------------------------------------------
    def _raw_channel(self, topic: str, type_name: str):
        msgdef, _ = self._store.generate_msgdef(type_name, ros_version=2)
        schema = self._fg.Schema(name=type_name, encoding="ros2msg", data=msgdef.encode())
        return self._fg.Channel(topic, message_encoding="cdr", schema=schema, context=self._context)

    def _asset(self, uri: str) -> bytes | None:
        """A mesh the URDF names: a file it names by absolute path, or one from the URDF's
        folder (nothing else)."""
        path_part = uri.split("://", 1)[-1]
        try:
            named = Path("/" + path_part.lstrip("/")).resolve()
        except OSError:
            named = None
        if named in self._named and named.is_file():
            return named.read_bytes()
        if self._urdf_dir is None:
            return None
        rel = path_part.lstrip("/")
        for candidate in (self._urdf_dir / rel, self._urdf_dir / Path(rel).name):
            try:
                path = candidate.resolve()
            except OSError:
                continue
            if path.is_file() and self._urdf_dir in path.parents:
                return path.read_bytes()
        return None

    def _joint_state_dict(self, data: bytes, field: str) -> dict | None:
        try:
            msg = self._store.deserialize_cdr(data, "sensor_msgs/msg/JointState")
        except Exception:  # a malformed message is the nodes' to refuse; it is not drawn
            return None
        return dict(zip(msg.name, np.asarray(getattr(msg, field), float).tolist()))

    def _on_wrench(self, data: bytes) -> None:
        try:
            _, frame, force = self._contract.parse_wrench_in_frame_cdr(data, self._wrench_frames)
        except self._contract.ContractError:
            return
        self._force = np.asarray(force, float)
        self._force_frame = frame

    def _on_tf(self, data: bytes, log_time_ns: int, static: bool) -> None:
        """A TFMessage of the run (the state publisher's): kept as a tf2 buffer keeps
        them (the newest per child frame) and served with every fixed frame; a message
        that moves the arm also updates the scene (the end-effector's path)."""
        from ric_state_publisher.core import Transform

        try:
            msg = self._store.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
        except Exception:  # a malformed message is not drawn
            return
        if not msg.transforms:
            return
        got = {}
        for t in msg.transforms:
            tr, r = t.transform.translation, t.transform.rotation
            got[t.child_frame_id] = Transform(
                t.header.frame_id,
                t.child_frame_id,
                np.array([tr.x, tr.y, tr.z]),
                np.array([r.x, r.y, r.z, r.w]),
            )
        (self._static if static else self._moving).update(got)
        if static:
            return
        head = msg.transforms[0].header.stamp
        stamp = head.sec * 1_000_000_000 + head.nanosec
        moving = list(got.values())
        static_list = list(self._static.values())
        m = self._fg.messages
        ts = m.Timestamp(sec=stamp // 1_000_000_000, nsec=stamp % 1_000_000_000)
        static = self._tree.static()
        self._tf.log(
            m.FrameTransforms(
                transforms=[
                    m.FrameTransform(
                        timestamp=ts,
                        parent_frame_id=t.parent,
                        child_frame_id=t.child,
                        translation=m.Vector3(
                            x=float(t.translation[0]),
                            y=float(t.translation[1]),
                            z=float(t.translation[2]),
                        ),
                        rotation=m.Quaternion(
                            x=float(t.rotation[0]),
                            y=float(t.rotation[1]),
                            z=float(t.rotation[2]),
                            w=float(t.rotation[3]),
                        ),
                    )
                    for t in static_list + moving
                ]
            ),
            log_time=log_time_ns,
        )
        if set(got) <= {self._prefix + "target"}:
            return  # the target alone: the arm has not moved
        if stamp < self._next_scene_ns - 1e9 / SCENE_RATE_HZ:
            self._path.clear()  # time went back: a reset
        if stamp >= self._next_scene_ns or not self._path:
            self._next_scene_ns = stamp + int(1e9 / SCENE_RATE_HZ)
            tree = [*self._static.values(), *self._moving.values()]
            self._publish_scene(tree, ts, log_time_ns)

    def _publish_scene(self, transforms, ts, log_time_ns: int) -> None:
        from .transforms import compose

        m = self._fg.messages
        world = self._prefix + self._tree.world_frame
        try:
            ee, _ = compose(transforms, self._prefix + self._tree.ee_frame, world)
        except KeyError:  # a link the transforms do not reach yet
            return
        self._path = (self._path + [ee.tolist()])[-PATH_POINTS:]
        identity = m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        entities = [
            m.SceneEntity(
                timestamp=ts,
                frame_id=world,
                id="ee_path",
                lines=[
                    m.LinePrimitive(
                        type=m.LinePrimitiveLineType.LineStrip,
                        thickness=0.004,
                        scale_invariant=False,
                        pose=m.Pose(position=m.Vector3(x=0.0, y=0.0, z=0.0), orientation=identity),
                        points=[m.Point3(x=p[0], y=p[1], z=p[2]) for p in self._path],
                        color=m.Color(r=0.85, g=0.2, b=0.2, a=1.0),
                    )
                ],
            )
        ]
        norm = float(np.linalg.norm(self._force))
        # the arrow starts at the sensor frame's origin, in that frame (the world frame's
        # force at the end-effector)
        origin = ee if self._force_frame == self._tree.world_frame else np.zeros(3)
        if norm > 1e-9:
            d = self._force / norm
            # the rotation taking +x onto the force's direction
            axis = np.cross([1.0, 0.0, 0.0], d)
            s, c = float(np.linalg.norm(axis)), float(d[0])
            half = math.atan2(s, c) / 2
            axis = axis / s if s > 1e-12 else np.array([0.0, 0.0, 1.0])
            q = m.Quaternion(
                x=float(axis[0] * math.sin(half)),
                y=float(axis[1] * math.sin(half)),
                z=float(axis[2] * math.sin(half)),
                w=math.cos(half),
            )
            entities.append(
                m.SceneEntity(
                    timestamp=ts,
                    frame_id=self._force_frame,
                    id="force",
                    arrows=[
                        m.ArrowPrimitive(
                            pose=m.Pose(
                                position=m.Vector3(
                                    x=float(origin[0]), y=float(origin[1]), z=float(origin[2])
                                ),
                                orientation=q,
                            ),
                            shaft_length=min(0.3, 0.01 * norm),
                            shaft_diameter=0.006,
                            head_length=0.02,
                            head_diameter=0.015,
                            color=m.Color(r=0.1, g=0.4, b=0.9, a=1.0),
                        )
                    ],
                )
            )
        task = self._last_task
        p = None
        if task and self._tree.crank is not None and "phi_d" in task:
            centre, radius = self._tree.crank
            phi_d, r_d = task["phi_d"], task.get("r_d", radius)
            p = centre + np.array([r_d * math.cos(phi_d), r_d * math.sin(phi_d), 0.0])
        elif task and all(k in task for k in ("x_d", "y_d", "z_d")):
            p = np.array([task["x_d"], task["y_d"], task["z_d"]])  # position and pose tasks
        if p is not None:
            entities.append(
                m.SceneEntity(
                    timestamp=ts,
                    frame_id=world,
                    id="target",
                    spheres=[
                        m.SpherePrimitive(
                            pose=m.Pose(
                                position=m.Vector3(x=p[0], y=p[1], z=p[2]), orientation=identity
                            ),
                            size=m.Vector3(x=0.02, y=0.02, z=0.02),
                            color=m.Color(r=0.1, g=0.7, b=0.2, a=0.9),
                        )
                    ],
                )
            )
        self._scene.log(m.SceneUpdate(entities=entities), log_time=log_time_ns)
        values = {
            "t": ts.sec + ts.nsec * 1e-9,
            "task": task or {},
            "torques": self._last_torques or {},
            "force": dict(zip("xyz", self._force.tolist())),
        }
        self._impedance.log(json.dumps(values).encode(), log_time=log_time_ns)
