"""Topic names, QoS profiles, joint names and message <-> numpy conversions.

Time: every stamp is simulation time. The simulator counts steps and derives stamps from
the integer step count (``step * step_ns``), so stamps are exact and a command's stamp
can be compared with a state's stamp for equality.
"""

from __future__ import annotations

from array import array
from collections import Counter

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from .errors import ContractError
from .fastnp import all_true

__all__ = [
    "MAX_ABS_POSITION",
    "MAX_ABS_VELOCITY",
    "MAX_ABS_EFFORT",
    "MAX_ABS_FORCE",
    "MAX_ABS_TORQUE",
    "CLOCK",
    "JOINT_STATES",
    "WRENCH",
    "EFFORT_COMMANDS",
    "DIAGNOSTICS",
    "CONTROLLER_NS",
    "CONTROLLER_TOPICS",
    "CONTROLLER_TARGETS",
    "GUARD_EVENTS",
    "GUARD_QOS",
    "GUARD_STATUS",
    "SIM_NODE",
    "CONTROLLER_NODE",
    "CRANK_JOINT",
    "WORLD_FRAME",
    "CONTROL_QOS",
    "STATE_PUB_QOS",
    "COMMAND_QOS",
    "RECORD_QOS",
    "ContractError",
    "SIM_RESETS",
    "RESET_QOS",
    "ROBOT_DESCRIPTION",
    "DESCRIPTION_QOS",
    "Rejections",
    "stamp_to_ns",
    "ns_to_stamp",
    "set_stamp",
    "joint_state_msg",
    "parse_joint_state",
    "effort_command_msg",
    "parse_effort_command",
    "wrench_msg",
    "parse_wrench",
    "parse_joint_state_cdr",
    "parse_effort_command_cdr",
    "parse_wrench6_in_frame_cdr",
    "parse_wrench_in_frame_cdr",
    "parse_forward_effort_cdr",
    "command_order",
    "COMMAND_INTERFACES",
    "FORWARD_COMMANDS",
    "relative",
]

# Topics, as tools see them in the root namespace. The nodes create them relative
# (:func:`relative`), so ``--ros-args -r __ns:=/left`` moves a node set to
# /left/joint_states, /left/ric_controller/... (``ric run --namespace left``).
CLOCK = "/clock"
JOINT_STATES = "/joint_states"
WRENCH = "/ft_sensor/wrench"
EFFORT_COMMANDS = "/effort_commands"
DIAGNOSTICS = "/diagnostics"
CONTROLLER_NS = "/ric_controller"
# What the controller computed, for tools and recording (name: meaning).
CONTROLLER_TOPICS = {
    "task_state": f"{CONTROLLER_NS}/task_state",  # JointState: x, x_d, dx per task coordinate
    "force": f"{CONTROLLER_NS}/force",  # WrenchStamped: the filtered F_ext the law used
    "torques": f"{CONTROLLER_NS}/torques",  # JointState per part: tau, effector, comp, joint
    "compute_time": f"{CONTROLLER_NS}/compute_time",  # std_msgs/Float64 [µs]
}
# The controller's guard (ric_controller.guard): diagnostic_msgs/DiagnosticArray, one
# status named GUARD_STATUS per event, header.stamp the state's stamp at it, level ERROR
# for a trip (message: its cause; values: event, cause, value, limit, trips, t_s) and OK
# for a recovery. A standard type, so any ROS 2 tool echoes and records it.
GUARD_EVENTS = f"{CONTROLLER_NS}/guard"
GUARD_STATUS = "ric_controller: guard"
# The controller's live targets (it subscribes): geometry_msgs/PoseStamped (frame world or
# the URDF's root link), geometry_msgs/WrenchStamped (a desired contact wrench F_d, same
# frames), sensor_msgs/JointState (θ_d of the joints it names, positions [rad]).
CONTROLLER_TARGETS = {
    "target_pose": f"{CONTROLLER_NS}/target_pose",
    "target_wrench": f"{CONTROLLER_NS}/target_wrench",
    "joint_posture": f"{CONTROLLER_NS}/joint_posture",
}

# The controller's command interfaces: our own (JointState on /effort_commands, stamped
# with the state it answers, matched by name) or ros2_control's forward command
# controllers' (std_msgs/Float64MultiArray, one value per joint in a configured order).
COMMAND_INTERFACES = ("joint_state", "forward_effort")
# The topic of a JointGroupEffortController named effort_controller (relative: it moves
# with the node's namespace, as the controller manager's does).
FORWARD_COMMANDS = "effort_controller/commands"


def relative(name: str) -> str:
    """A topic name of this module as a node creates it: relative, so that the node's
    namespace (``--ros-args -r __ns:=/left``) moves it; in the root namespace it is the
    name itself."""
    return name.lstrip("/")


SIM_NODE = "ric_sim"
# std_msgs/UInt32, the number of resets so far: the simulator publishes it on every
# ~/reset, just before the state at t = 0. The controller restarts (filter, trajectory) on
# a state that goes back in time only after this announcement, and only while the
# simulator node is the topic's one publisher; a state that goes back without it is refused
# (``state_unannounced_reset``): one forged state on /joint_states cannot reset it.
SIM_RESETS = f"/{SIM_NODE}/resets"
CONTROLLER_NODE = "ric_controller"
CRANK_JOINT = "crank_joint"
WORLD_FRAME = "world"


def _reliable(depth: int) -> QoSProfile:
    """RELIABLE, VOLATILE (a late joiner must not act on old data), KEEP_LAST ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


# Subscribing to state and wrench for control: RELIABLE so that lockstep never loses a
# step; a queue of 100 so that every sample is seen and a bad one counted even in a
# burst (the controller itself skips states that fell behind the clock, so a backlog in
# realtime adds no latency).
CONTROL_QOS = _reliable(100)
# Publishing state, wrench and the controller's quantities: the same, but the writer keeps
# the last 10000 samples (10 s at 1 kHz, a few MB), so a reliable recorder that falls
# behind on a loaded machine still receives every one (a short writer history overwrites
# samples a slow reader has not acknowledged yet, and the recording would have holes).
STATE_PUB_QOS = _reliable(10000)
# Effort commands: the same depth, so the simulator sees (and counts) every command even
# when a burst arrives between two of its turns, and the recorder gets every one;
# handling one is cheap and only the newest valid one is applied.
COMMAND_QOS = _reliable(10000)
# Recorders and test probes: reliable with a deep queue, so no sample is dropped.
RECORD_QOS = _reliable(20000)
# Guard events: reliable and transient local, a few deep, as a latched status: a tool
# that starts after a trip still learns of it (a recorder's volatile reader matches it).
GUARD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# Reset announcements: reliable and volatile (a controller that starts later has nothing
# to restart); a few deep, so that resets in quick succession are each seen.
RESET_QOS = _reliable(10)
# The arm's URDF (std_msgs/String), as robot_state_publisher offers it: reliable and
# transient local, so a viewer that connects later still gets it.
ROBOT_DESCRIPTION = "/robot_description"
DESCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


# Values no real arm produces: beyond them a message is refused as a fault, not clamped.
MAX_ABS_POSITION = 1e3  # rad
MAX_ABS_VELOCITY = 1e4  # rad/s
MAX_ABS_EFFORT = 1e5  # Nm
MAX_ABS_FORCE = 1e6  # N
MAX_ABS_TORQUE = 1e6  # Nm


class Rejections(Counter):
    """Refused inputs counted per kind; :meth:`add` also logs a throttled warning."""

    def __init__(self, logger, what: str) -> None:
        super().__init__()
        self._logger, self._what = logger, what

    def add(self, kind: str, why: str) -> None:
        self[kind] += 1
        self._logger.warning(
            f"rejected {self._what} ({kind}): {why}; {sum(self.values())} rejected so far",
            throttle_duration_sec=1.0,
        )


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def joint_state_msg(stamp_ns: int, names, position, velocity, effort) -> JointState:
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.position = array("d", position)
    msg.velocity = array("d", velocity)
    msg.effort = array("d", effort)
    return msg


def set_stamp(header, stamp_ns: int) -> None:
    """Write ``stamp_ns`` into an existing header (cheaper than a new Time)."""
    header.stamp.sec = int(stamp_ns // 1_000_000_000)
    header.stamp.nanosec = int(stamp_ns % 1_000_000_000)


_last_index: dict = {}


def _index(msg_names, names, what: str) -> list[int]:
    """Positions of ``names`` in ``msg_names``; the last answer per caller's ``names`` is
    kept, since a publisher sends the same names in every message."""
    key = (tuple(names), what)
    got = list(msg_names)
    cached = _last_index.get(key)
    if cached is not None and cached[0] == got:
        return cached[1]
    if len(set(got)) != len(got):
        raise ContractError("names", f"{what}: duplicate joint names {got}")
    missing = [n for n in names if n not in got]
    if missing:
        raise ContractError("names", f"{what}: missing joints {missing} (got {got})")
    idx = [got.index(n) for n in names]
    _last_index[key] = (got, idx)
    return idx


def _check_range(values: np.ndarray, limit: float, what: str, kind_of_limit: str) -> None:
    """NaN/inf -> ``non_finite``; beyond ``limit`` -> ``out_of_range``."""
    peak = np.abs(values).max() if values.size else 0.0
    if peak <= limit:  # False for NaN as well
        return
    if not np.isfinite(values).all():
        raise ContractError("non_finite", f"{what}: non-finite {kind_of_limit}")
    raise ContractError("out_of_range", f"{what}: {kind_of_limit} beyond {limit:g}")


def _joint_state_values(msg_names, position, velocity, effort, names):
    idx = _index(msg_names, names, "joint state")
    n = len(msg_names)
    if len(position) != n or len(velocity) != n:
        raise ContractError(
            "length",
            f"joint state: {n} names but {len(position)} positions and {len(velocity)} velocities",
        )
    q = np.asarray(position, dtype=float)[idx]
    dq = np.asarray(velocity, dtype=float)[idx]
    eff = np.asarray(effort, dtype=float)[idx] if len(effort) == n else np.zeros(len(idx))
    _check_range(q, MAX_ABS_POSITION, "joint state", "position [rad]")
    _check_range(dq, MAX_ABS_VELOCITY, "joint state", "velocity [rad/s]")
    return q, dq, eff


def parse_joint_state(msg: JointState, names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq, effort) of the joints ``names``, matched by name; other joints (the crank)
    are allowed. Raises :class:`ContractError` for missing names, short arrays, NaN/inf."""
    return _joint_state_values(msg.name, msg.position, msg.velocity, msg.effort, names)


# (what, names), or "wrench" -> (layout of the last message parsed in full, positions of
# the wanted values among the layout's doubles): the next messages of that publisher are
# read with one view (see cdr.MessageLayout) instead of a parse.
_layouts: dict = {}


def _learn_layout(key, data: bytes, msg_names, names, fields) -> None:
    """Remember the layout of ``data``, just parsed and accepted in full; ``fields``:
    the blocks (0 position, 1 velocity, 2 effort) whose values a fast read returns."""
    layout = _cdr.MessageLayout.of_joint_state(data, key[0])
    if layout is None:
        return
    idx = _index(msg_names, names, key[0])
    select = [layout.blocks[f][1] + i for f in fields for i in idx]
    _layouts[key] = (layout, np.array(select, dtype=np.intp))


def _fast_values(key, data: bytes):
    """(stamp_ns, the wanted values) of a message laid out as the last one of ``key``,
    else None."""
    known = _layouts.get(key)
    if known is None:
        return None
    got = known[0].values(data)
    return None if got is None else (got[0], got[1][known[1]])


def parse_joint_state_cdr(data: bytes, names):
    """(stamp_ns, q, dq, effort) of a serialized JointState, checked as
    :func:`parse_joint_state` does (and ``malformed`` for bytes that are no JointState)."""
    key = ("joint state", tuple(names))
    fast = _fast_values(key, data)
    if fast is not None:
        m = len(names)
        values = fast[1]
        # One test for both ranges (False for NaN too); a value out of range takes the
        # full parse below, which says which one.
        if all_true(np.abs(values[: 2 * m]) <= _state_limits(m)):
            effort = values[2 * m :] if len(values) > 2 * m else np.zeros(m)
            return fast[0], values[:m], values[m : 2 * m], effort
    stamp, _, msg_names, position, velocity, effort = _cdr.joint_state_fields(data)
    q, dq, eff = _joint_state_values(msg_names, position, velocity, effort, names)
    _learn_layout(
        key, data, msg_names, names, (0, 1, 2) if len(effort) == len(msg_names) else (0, 1)
    )
    return stamp, q, dq, eff


_limits: dict = {}


def _state_limits(m: int) -> np.ndarray:
    """|q| and |dq| limits of a state of m joints, (2m,)."""
    lim = _limits.get(m)
    if lim is None:
        lim = _limits[m] = np.r_[np.full(m, MAX_ABS_POSITION), np.full(m, MAX_ABS_VELOCITY)]
    return lim


def effort_command_msg(stamp_ns: int, names, effort) -> JointState:
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.effort = array("d", effort)
    return msg


def _effort_values(got, effort, names) -> np.ndarray:
    # A name list seen before passed these checks (only then does _index keep it).
    seen = _last_index.get((tuple(names), "effort command"))
    if (seen is None or seen[0] != list(got)) and (
        len(got) != len(names) or set(got) != set(names)
    ):
        unknown = sorted(set(got) - set(names))
        missing = sorted(set(names) - set(got))
        raise ContractError(
            "names",
            f"effort command: unknown joints {unknown}, missing {missing} (expected {list(names)})",
        )
    if len(effort) != len(got):
        raise ContractError("length", f"effort command: {len(got)} names but {len(effort)} efforts")
    idx = _index(got, names, "effort command")
    tau = np.asarray(effort, dtype=float)[idx]
    _check_range(tau, MAX_ABS_EFFORT, "effort command", "effort [Nm]")
    return tau


def parse_effort_command(msg: JointState, names) -> np.ndarray:
    """Efforts (m,) ordered as ``names``. The command must name exactly the arm joints,
    once each, with one finite effort per name."""
    return _effort_values(msg.name, msg.effort, names)


def parse_effort_command_cdr(data: bytes, names) -> tuple[int, np.ndarray]:
    """(stamp_ns, efforts) of a serialized effort command, checked as
    :func:`parse_effort_command` does (and ``malformed`` for bytes that are no
    JointState)."""
    key = ("effort command", tuple(names))
    fast = _fast_values(key, data)
    if fast is not None and all_true(np.abs(fast[1]) <= MAX_ABS_EFFORT):
        return fast
    stamp, _, got, _, _, effort = _cdr.joint_state_fields(data, "effort command")
    tau = _effort_values(got, effort, names)
    _learn_layout(key, data, got, names, (2,))
    return stamp, tau


def parse_forward_effort_cdr(data: bytes, count: int) -> np.ndarray:
    """Efforts (count,) of a serialized std_msgs/Float64MultiArray, in the order of the
    receiver's command joints, with a forward command controller's rule: exactly one value
    per joint (else ``length``); beyond that, as an effort command (``non_finite``,
    ``out_of_range``, ``malformed``)."""
    tau = _cdr.float64_array_fields(data, "forward effort command")
    if len(tau) != count:
        raise ContractError(
            "length",
            f"forward effort command: {len(tau)} values, expected {count} (one per command joint)",
        )
    _check_range(tau, MAX_ABS_EFFORT, "forward effort command", "effort [Nm]")
    return np.array(tau, dtype=float)


def command_order(command_joints, names) -> np.ndarray:
    """Positions in ``names`` (the arm's joints) of ``command_joints``, the joint order of
    a forward effort command: ``tau[order]`` is a command's values. Raises ValueError
    unless ``command_joints`` names each of ``names`` exactly once."""
    got, want = list(command_joints), list(names)
    if len(got) != len(want) or set(got) != set(want):
        raise ValueError(f"must name each controlled joint {want} exactly once, got {got}")
    return np.array([want.index(n) for n in got], dtype=np.intp)


def wrench_msg(stamp_ns: int, force, torque=(0.0, 0.0, 0.0), frame: str = WORLD_FRAME):
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame
    f = msg.wrench.force
    f.x, f.y, f.z = (float(v) for v in force)
    t = msg.wrench.torque
    t.x, t.y, t.z = (float(v) for v in torque)
    return msg


WORLD_ONLY = frozenset({WORLD_FRAME})


def parse_wrench(msg: WrenchStamped, frames=WORLD_ONLY) -> np.ndarray:
    """The force (3,) [N] of a wrench, in its own frame, one of ``frames``."""
    f = msg.wrench.force
    return _force_values(msg.header.frame_id, np.array([f.x, f.y, f.z]), frames)


def _force_values(frame: str, force: np.ndarray, frames=WORLD_ONLY) -> np.ndarray:
    if frame not in frames:
        expected = (
            repr(WORLD_FRAME)
            if frames == WORLD_ONLY
            else f"one of the arm's frames or {WORLD_FRAME!r}"
        )
        raise ContractError("frame", f"wrench: frame {frame!r}, expected {expected}")
    force = np.array(force, dtype=float)
    _check_range(force, MAX_ABS_FORCE, "wrench", "force [N]")
    return force


def parse_wrench_in_frame_cdr(data: bytes, frames: frozenset) -> tuple[int, str, np.ndarray]:
    """(stamp_ns, frame_id, force (3,) in that frame) of a serialized WrenchStamped whose
    frame is one of ``frames``, checked as :func:`parse_wrench6_in_frame_cdr` does."""
    stamp, frame, force, _ = parse_wrench6_in_frame_cdr(data, frames)
    return stamp, frame, force


def parse_wrench6_in_frame_cdr(
    data: bytes, frames: frozenset
) -> tuple[int, str, np.ndarray, np.ndarray]:
    """(stamp_ns, frame_id, force (3,) [N], torque (3,) [Nm], both in that frame) of a
    serialized WrenchStamped whose frame is one of ``frames``: a wrench in another frame
    is refused (``frame``), a non-finite force or torque (``non_finite``) or one beyond
    :data:`MAX_ABS_FORCE` / :data:`MAX_ABS_TORQUE` (``out_of_range``), bytes that are no
    WrenchStamped (``malformed``). A refusal of a message whose stamp could be read
    carries it (``ContractError.stamp_ns``)."""
    key = ("wrench", frames)
    known = _layouts.get(key)
    if known is not None:
        got = known[0].values(data)
        # same bytes but stamp and values: same frame as the message the layout was
        # learned from, so the frame needs no reading
        if got is not None and all_true(np.abs(got[1]) <= _WRENCH_LIMITS):
            return got[0], known[2], got[1][:3].copy(), got[1][3:].copy()  # NaN: full parse
    stamp, frame, force, torque = _cdr.wrench_fields(data)
    try:
        force = _force_values(frame, force, frames)
        torque = np.array(torque, dtype=float)
        _check_range(torque, MAX_ABS_TORQUE, "wrench", "torque [Nm]")
    except ContractError as exc:
        exc.stamp_ns = stamp
        raise
    # accepted in full: a message laid out as this one (frame and all) needs no parse
    layout = _cdr.MessageLayout.of_wrench(data)
    if layout is not None:
        _layouts[key] = (layout, None, frame)
    return stamp, frame, force, torque


_WRENCH_LIMITS = np.array([MAX_ABS_FORCE] * 3 + [MAX_ABS_TORQUE] * 3)


# At the end: cdr raises this module's ContractError.
from . import cdr as _cdr  # noqa: E402  (cdr needs only .errors: no circle)
