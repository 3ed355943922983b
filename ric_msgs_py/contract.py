"""Topic names, QoS profiles, joint names and message <-> numpy conversions.

Time: every stamp is simulation time. The simulator counts steps and derives stamps from
the integer step count (``step * step_ns``), so stamps are exact and a command's stamp
can be compared with a state's stamp for equality.
"""

from __future__ import annotations


from collections import Counter

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

__all__ = [
    "MAX_ABS_POSITION", "MAX_ABS_VELOCITY", "MAX_ABS_EFFORT", "MAX_ABS_FORCE",
    "CLOCK", "JOINT_STATES", "WRENCH", "EFFORT_COMMANDS", "DIAGNOSTICS", "CONTROLLER_NS",
    "CONTROLLER_TOPICS", "SIM_NODE", "CONTROLLER_NODE", "CRANK_JOINT", "WORLD_FRAME",
    "CONTROL_QOS", "STATE_PUB_QOS", "COMMAND_QOS", "RECORD_QOS", "ContractError", "Rejections", "stamp_to_ns", "ns_to_stamp",
    "joint_state_msg", "parse_joint_state", "effort_command_msg", "parse_effort_command",
    "wrench_msg", "parse_wrench",
]

# Topics (absolute names, so a node's namespace never changes the contract).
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

SIM_NODE = "ric_sim"
CONTROLLER_NODE = "ric_controller"
CRANK_JOINT = "crank_joint"
WORLD_FRAME = "world"


def _reliable(depth: int) -> QoSProfile:
    """RELIABLE, VOLATILE (a late joiner must not act on old data), KEEP_LAST ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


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


# Values no real arm produces: beyond them a message is refused as a fault, not clamped.
MAX_ABS_POSITION = 1e3  # rad
MAX_ABS_VELOCITY = 1e4  # rad/s
MAX_ABS_EFFORT = 1e5  # Nm
MAX_ABS_FORCE = 1e6  # N


class ContractError(ValueError):
    """A message that breaks the contract. ``kind`` is a short counter key
    (``names``, ``length``, ``non_finite``, ``frame``); the message says what is wrong."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class Rejections(Counter):
    """Refused inputs counted per kind; :meth:`add` also logs a throttled warning."""

    def __init__(self, logger, what: str) -> None:
        super().__init__()
        self._logger, self._what = logger, what

    def add(self, kind: str, why: str) -> None:
        self[kind] += 1
        self._logger.warning(f"rejected {self._what} ({kind}): {why}; "
                             f"{sum(self.values())} rejected so far",
                             throttle_duration_sec=1.0)


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def joint_state_msg(stamp_ns: int, names, position, velocity, effort) -> JointState:
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def _index(msg_names, names, what: str) -> list[int]:
    got = list(msg_names)
    if len(set(got)) != len(got):
        raise ContractError("names", f"{what}: duplicate joint names {got}")
    missing = [n for n in names if n not in got]
    if missing:
        raise ContractError("names", f"{what}: missing joints {missing} (got {got})")
    return [got.index(n) for n in names]


def parse_joint_state(msg: JointState, names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq, effort) of the joints ``names``, matched by name; other joints (the crank)
    are allowed. Raises :class:`ContractError` for missing names, short arrays, NaN/inf."""
    idx = _index(msg.name, names, "joint state")
    n = len(msg.name)
    if len(msg.position) != n or len(msg.velocity) != n:
        raise ContractError("length", f"joint state: {n} names but {len(msg.position)} "
                                      f"positions and {len(msg.velocity)} velocities")
    q = np.array([msg.position[i] for i in idx])
    dq = np.array([msg.velocity[i] for i in idx])
    eff = np.array([msg.effort[i] for i in idx]) if len(msg.effort) == n else np.zeros(len(idx))
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise ContractError("non_finite", "joint state: non-finite position or velocity")
    if np.abs(q).max() > MAX_ABS_POSITION or np.abs(dq).max() > MAX_ABS_VELOCITY:
        raise ContractError("out_of_range", "joint state: position or velocity beyond "
                                            f"{MAX_ABS_POSITION:g} rad / {MAX_ABS_VELOCITY:g} "
                                            "rad/s")
    return q, dq, eff


def effort_command_msg(stamp_ns: int, names, effort) -> JointState:
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.effort = [float(v) for v in effort]
    return msg


def parse_effort_command(msg: JointState, names) -> np.ndarray:
    """Efforts (m,) ordered as ``names``. The command must name exactly the arm joints,
    once each, with one finite effort per name."""
    got = list(msg.name)
    if len(got) != len(names) or set(got) != set(names):
        unknown = sorted(set(got) - set(names))
        missing = sorted(set(names) - set(got))
        raise ContractError("names", f"effort command: unknown joints {unknown}, missing "
                                     f"{missing} (expected {list(names)})")
    if len(msg.effort) != len(got):
        raise ContractError("length", f"effort command: {len(got)} names but "
                                      f"{len(msg.effort)} efforts")
    idx = _index(got, names, "effort command")
    tau = np.array([msg.effort[i] for i in idx])
    if not np.all(np.isfinite(tau)):
        raise ContractError("non_finite", "effort command: non-finite effort")
    if np.abs(tau).max() > MAX_ABS_EFFORT:
        raise ContractError("out_of_range", f"effort command: effort beyond "
                                            f"{MAX_ABS_EFFORT:g} Nm")
    return tau


def wrench_msg(stamp_ns: int, force, torque=(0.0, 0.0, 0.0), frame: str = WORLD_FRAME):
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame
    f = msg.wrench.force
    f.x, f.y, f.z = (float(v) for v in force)
    t = msg.wrench.torque
    t.x, t.y, t.z = (float(v) for v in torque)
    return msg


def parse_wrench(msg: WrenchStamped) -> np.ndarray:
    """The force (3,) [N] of a wrench in the world frame."""
    if msg.header.frame_id != WORLD_FRAME:
        raise ContractError("frame", f"wrench: frame {msg.header.frame_id!r}, expected "
                                     f"{WORLD_FRAME!r}")
    f = msg.wrench.force
    force = np.array([f.x, f.y, f.z])
    if not np.all(np.isfinite(force)):
        raise ContractError("non_finite", "wrench: non-finite force")
    if np.abs(force).max() > MAX_ABS_FORCE:
        raise ContractError("out_of_range", f"wrench: force beyond {MAX_ABS_FORCE:g} N")
    return force


