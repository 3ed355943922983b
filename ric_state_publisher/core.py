"""The link frames of a URDF tree, joint by joint, as robot_state_publisher computes them
(no rclpy here: the node and the tests call it alike).

Each URDF joint joins its parent link to its child link by one transform: the joint's
``origin`` (xyz, then roll-pitch-yaw about the fixed axes x, y, z), then its motion at
position ``q``: a rotation by ``q`` [rad] about ``axis`` (revolute, continuous) or a
translation by ``q`` [m] along it (prismatic), ``axis`` given in the joint frame. A fixed
joint's transform never changes (``/tf_static``); a moving joint's is published from the
positions of a /joint_states message (``/tf``). A mimic joint follows its leader:
``q = multiplier * q_leader + offset``.

As robot_state_publisher (KDL) does: a floating joint is left out (no transform), a planar
or unknown joint is taken as fixed. Any tree works (a link may have several child joints);
the URDF must have one root link.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

MOVING = ("revolute", "continuous", "prismatic")
SKIPPED = ("floating",)

ERR_NOT_URDF = "robot_description is no URDF: {why}"
ERR_NO_JOINT_PART = "URDF joint {joint!r} has no {part}"
ERR_ROOTS = "URDF has {count} root links ({roots}); a robot description is one tree"
ERR_TWO_PARENTS = "URDF link {link!r} is the child of two joints ({a!r}, {b!r})"
ERR_MIMIC = "URDF joint {joint!r} mimics {leader!r}, which is no moving joint of the URDF"
ERR_AXIS = "URDF joint {joint!r}: axis {axis} has no direction"
ERR_NUMBER = "URDF joint {joint!r}: {what} {text!r} is not {count} finite numbers"


@dataclass(frozen=True)
class Transform:
    """parent → child: ``translation`` (3,) [m] and ``rotation`` (4,) quaternion x, y, z, w
    of the child frame in the parent frame."""

    parent: str
    child: str
    translation: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class Joint:
    """One URDF joint: ``kind`` as the URDF names it; ``xyz`` (3,) [m] and ``rpy_quat`` (4,)
    x, y, z, w its origin in the parent link; ``axis`` (3,) unit, in the joint frame;
    ``mimic``: (leader joint, multiplier, offset) or None."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy_quat: np.ndarray
    axis: np.ndarray
    mimic: tuple[str, float, float] | None

    @property
    def moving(self) -> bool:
        return self.kind in MOVING


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of quaternions (4,) x, y, z, w: rotation b, then a."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The vector v (3,) turned by the unit quaternion q (4,) x, y, z, w."""
    # v + w t + u × t with t = 2 u × v, written out: np.cross costs tens of µs on (3,)
    x, y, z, w = (float(c) for c in q)
    a, b, c = (float(c) for c in v)
    tx, ty, tz = 2.0 * (y * c - z * b), 2.0 * (z * a - x * c), 2.0 * (x * b - y * a)
    return np.array(
        [
            a + w * tx + y * tz - z * ty,
            b + w * ty + z * tx - x * tz,
            c + w * tz + x * ty - y * tx,
        ]
    )


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The quaternion x, y, z, w of R = Rz(yaw) Ry(pitch) Rx(roll) (URDF's ``rpy``)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def _numbers(element, attr: str, default: str, joint: str, what: str) -> np.ndarray:
    text = default if element is None else element.get(attr, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.array([])
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(ERR_NUMBER.format(joint=joint, what=what, text=text, count=3))
    return values


def parse_joints(urdf: str) -> list[Joint]:
    """Every joint of the URDF text ``urdf``, in file order. Raises ValueError naming what
    is wrong (not XML, a joint without parent or child, a zero axis, bad numbers)."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ValueError(ERR_NOT_URDF.format(why=exc)) from None
    if root.tag != "robot":
        raise ValueError(ERR_NOT_URDF.format(why=f"its root element is <{root.tag}>, not <robot>"))
    joints = []
    for j in root.findall("joint"):
        name, kind = j.get("name", ""), j.get("type", "fixed")
        links: list[str] = []
        for part in ("parent", "child"):
            el = j.find(part)
            link = None if el is None else el.get("link")
            if not link:
                raise ValueError(ERR_NO_JOINT_PART.format(joint=name, part=part))
            links.append(link)
        origin = j.find("origin")
        xyz = _numbers(origin, "xyz", "0 0 0", name, "origin xyz")
        rpy = _numbers(origin, "rpy", "0 0 0", name, "origin rpy")
        axis = _numbers(j.find("axis"), "xyz", "1 0 0", name, "axis")
        norm = float(np.linalg.norm(axis))
        if kind in MOVING and norm == 0.0:
            raise ValueError(ERR_AXIS.format(joint=name, axis=axis.tolist()))
        m = j.find("mimic")
        mimic = None
        if m is not None:
            mimic = (
                m.get("joint", ""),
                float(m.get("multiplier", "1")),
                float(m.get("offset", "0")),
            )
        joints.append(
            Joint(
                name, kind, links[0], links[1], xyz, quat_from_rpy(*rpy),
                axis / norm if norm else axis, mimic,
            )
        )  # fmt: skip
    return joints


class UrdfTree:
    """The transforms of a URDF (text): its fixed joints once, its moving joints from
    positions.

    Attributes:
        root: the root link (the one that is no joint's child).
        links: every link that a joint names, the root first.
        moving: the moving joints by name (revolute, continuous, prismatic).
        fixed: the fixed joints (planar and unknown kinds included, as KDL takes them).
        skipped: the joints left out (floating): their child has no transform.
    """

    def __init__(self, urdf: str) -> None:
        joints = parse_joints(urdf)
        parent_of: dict[str, str] = {}
        for j in joints:
            if j.child in parent_of:
                raise ValueError(
                    ERR_TWO_PARENTS.format(link=j.child, a=parent_of[j.child], b=j.name)
                )
            parent_of[j.child] = j.name
        try:
            declared = [link.get("name") for link in ET.fromstring(urdf).findall("link")]
        except ET.ParseError:  # pragma: no cover - parse_joints raised already
            declared = []
        named = list(dict.fromkeys([*(d for d in declared if d), *(j.parent for j in joints)]))
        roots = [link for link in named if link not in parent_of]
        if len(roots) != 1:
            raise ValueError(ERR_ROOTS.format(count=len(roots), roots=roots))
        self.root: str = roots[0]
        self.links = [self.root, *(j.child for j in joints)]
        self.moving = {j.name: j for j in joints if j.moving}
        self.fixed = [j for j in joints if not j.moving and j.kind not in SKIPPED]
        self.skipped = [j for j in joints if j.kind in SKIPPED]
        for j in self.moving.values():
            if j.mimic is not None and j.mimic[0] not in self.moving:
                raise ValueError(ERR_MIMIC.format(joint=j.name, leader=j.mimic[0]))

    @staticmethod
    def joint_transform(j: Joint, q: float = 0.0, prefix: str = "") -> Transform:
        """parent → child of joint ``j`` at position ``q`` (ignored for a fixed joint)."""
        translation, rotation = j.xyz.copy(), j.rpy_quat.copy()
        if j.kind in ("revolute", "continuous"):
            s = math.sin(q / 2)
            rotation = quat_multiply(j.rpy_quat, np.array([*(j.axis * s), math.cos(q / 2)]))
        elif j.kind == "prismatic":
            translation = j.xyz + quat_rotate(j.rpy_quat, j.axis * q)
        return Transform(prefix + j.parent, prefix + j.child, translation, rotation)

    def static(self, prefix: str = "") -> list[Transform]:
        """The fixed joints' transforms, frame names with ``prefix``."""
        return [self.joint_transform(j, 0.0, prefix) for j in self.fixed]

    def with_mimics(self, positions: dict[str, float]) -> dict[str, float]:
        """``positions`` {joint: q} and, for each mimic joint whose leader is in it and that
        is not itself, q = multiplier * q_leader + offset."""
        out = dict(positions)
        for j in self.moving.values():
            if j.mimic is not None and j.mimic[0] in positions and j.name not in positions:
                leader, multiplier, offset = j.mimic
                out[j.name] = multiplier * positions[leader] + offset
        return out

    def moving_transforms(self, positions: dict[str, float], prefix: str = "") -> list[Transform]:
        """The transforms of the moving joints named in ``positions`` {joint: q} (and their
        mimics); a name that is no moving joint of the URDF is passed over, as
        robot_state_publisher does; a moving joint not in ``positions`` gets none."""
        return [
            self.joint_transform(self.moving[name], q, prefix)
            for name, q in self.with_mimics(positions).items()
            if name in self.moving
        ]


def chain(transforms: list[Transform], frame: str, root: str) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and quaternion (4,) x, y, z, w of ``frame`` in ``root``, chaining the
    parent → child ``transforms`` (as a tf2 buffer does). KeyError: no path to ``root``."""
    by_child = {t.child: t for t in transforms}
    p, q = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    while frame != root:
        t = by_child[frame]
        p = t.translation + quat_rotate(t.rotation, p)
        q = quat_multiply(t.rotation, q)
        frame = t.parent
    return p, q


CRANK_FRAME, HANDLE_FRAME = "crank", "crank_handle"
TASK_FRAME, TARGET_FRAME = "task", "target"
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
NEVER = -(2**62)  # the last publication of a joint never published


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
        q = IDENTITY.copy()
        if angle > 0.0:
            q = np.array([*(rv / angle * math.sin(angle / 2)), math.cos(angle / 2)])
    else:
        return None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        return None
    return Transform(prefix + TASK_FRAME, prefix + TARGET_FRAME, p, q)


class SceneFrames:
    """What the state publisher sends, message by message, without ROS: the node and an
    in-process run (its recording) call it alike, so a run has one source of transforms.

    Args:
        tree: the robot's :class:`UrdfTree`.
        frequency: publish_frequency [Hz]: a state is due once the least recently sent of
            its joints was sent 1/frequency earlier (by stamps), or when stamps go back.
        ignore_timestamp: every state is due.
        prefix: frame_prefix, before every frame name.
        world_frame: "" or the frame joined to the root link by an identity.
        crank: (centre (3,) in the world frame [m], radius [m]) or None.
        extra: more fixed transforms (their names get the prefix too).
    """

    def __init__(
        self,
        tree: UrdfTree,
        frequency: float = 20.0,
        ignore_timestamp: bool = False,
        prefix: str = "",
        world_frame: str = "",
        crank: tuple[np.ndarray, float] | None = None,
        extra: list[Transform] | tuple = (),
    ) -> None:
        self.tree, self.frequency, self.ignore_timestamp = tree, frequency, ignore_timestamp
        self.prefix, self.world_frame, self.crank = prefix, world_frame, crank
        self.extra = list(extra)
        self.last_published_ns: dict[str, int] = {}
        self.target_published_ns: int | None = None
        self.seen: set[str] = set()  # the moving joints some state has named

    def static(self) -> list[Transform]:
        """Every fixed frame: the URDF's fixed joints, world → root, world → crank centre
        and ``extra``."""
        pre = self.prefix
        out = self.tree.static(pre)
        if self.world_frame and self.world_frame != self.tree.root:
            out.append(
                Transform(pre + self.world_frame, pre + self.tree.root, np.zeros(3), IDENTITY)
            )
        if self.crank is not None and self.world_frame:
            out.append(
                Transform(pre + self.world_frame, pre + CRANK_FRAME, self.crank[0].copy(), IDENTITY)
            )
        out += [
            Transform(pre + t.parent, pre + t.child, t.translation, t.rotation) for t in self.extra
        ]
        return out

    def forget(self) -> None:
        """Time went back (a bag played again, a reset): the next states are due."""
        self.last_published_ns.clear()
        self.target_published_ns = None

    def due(self, stamp_ns: int, names) -> bool:
        """Whether a state of ``names`` stamped ``stamp_ns`` is to be sent."""
        if self.ignore_timestamp:
            return True
        oldest = min((self.last_published_ns.get(n, NEVER) for n in names), default=0)
        return stamp_ns >= oldest + int(1e9 / self.frequency) or stamp_ns < oldest

    def joint_state(self, stamp_ns: int, names, positions) -> list[Transform] | None:
        """The moving transforms of a state (names and positions of one length), or None
        when it is not due. ``crank_joint`` places the crank handle when there is a crank."""
        names = list(names)
        if not self.due(stamp_ns, names):
            return None
        by_name = dict(zip(names, (float(p) for p in positions)))
        out = self.tree.moving_transforms(by_name, self.prefix)
        if self.crank is not None and CRANK_JOINT in by_name:
            angle, radius = by_name[CRANK_JOINT], self.crank[1]
            out.append(
                Transform(
                    self.prefix + CRANK_FRAME,
                    self.prefix + HANDLE_FRAME,
                    np.array([radius * math.cos(angle), radius * math.sin(angle), 0.0]),
                    np.array([0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]),
                )
            )
        self.seen.update(self.tree.with_mimics(by_name))
        for n in names:
            self.last_published_ns[n] = stamp_ns
        return out

    def missing(self) -> list[str]:
        """The moving joints no state has named so far (their child links have none)."""
        return [n for n in self.tree.moving if n not in self.seen]

    def task_state(self, stamp_ns: int, values: dict[str, float]) -> Transform | None:
        """task → target of a task state {name: value} when due (at most ``frequency``
        per second of stamps), else None."""
        last = self.target_published_ns
        period = int(1e9 / self.frequency)
        if last is not None and last <= stamp_ns < last + period and not self.ignore_timestamp:
            return None
        t = target_transform(values, self.prefix)
        if t is not None:
            self.target_published_ns = stamp_ns
        return t


CRANK_JOINT = "crank_joint"


ERR_FREQUENCY = "publish_frequency must be above 0 and at most 1000 Hz"
ERR_EMPTY = "robot_description must not be empty"
ERR_CRANK = "crank_circle must be [] or [x, y, z, radius] (finite, radius > 0)"
ERR_EXTRA = "extra_static must be groups of 9: name, parent, x, y, z, qx, qy, qz, qw"


def extra_transforms(values) -> list[Transform]:
    """Fixed transforms of a flat list of strings: name, parent, x, y, z, qx, qy, qz, qw,
    ... (the quaternion normalized). ValueError: not groups of 9, or bad numbers."""
    values = list(values or [])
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


def crank_circle(values) -> tuple[np.ndarray, float] | None:
    """(centre (3,), radius) of [x, y, z, radius], or None for []."""
    values = list(values or [])
    if not values:
        return None
    if len(values) != 4 or not all(math.isfinite(v) for v in values) or values[3] <= 0:
        raise ValueError(ERR_CRANK)
    return np.array(values[:3], float), float(values[3])


def frames_from_values(v: dict) -> SceneFrames:
    """The :class:`SceneFrames` of the state publisher's parameter values ``v`` (name:
    value, as the node declares them; a missing one takes the node's default). ValueError
    naming what is wrong."""
    text = v.get("robot_description") or ""
    if not text:
        raise ValueError(ERR_EMPTY)
    frequency = float(v.get("publish_frequency", 20.0))
    if not 0.0 < frequency <= 1000.0:
        raise ValueError(ERR_FREQUENCY)
    return SceneFrames(
        UrdfTree(text),
        frequency,
        bool(v.get("ignore_timestamp", False)),
        str(v.get("frame_prefix", "") or ""),
        str(v.get("world_frame", "") or ""),
        crank_circle(v.get("crank_circle")),
        extra_transforms(v.get("extra_static")),
    )
