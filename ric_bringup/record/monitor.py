"""The orchestrator's own node: watches the graph and collects what the nodes publish."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_msgs_py.process import make_executor


def recorded_topics():
    """(topic, message class, subscription QoS) of everything a run records."""
    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.msg import Log, ParameterEvent
    from rclpy.qos import (
        DurabilityPolicy,
        QoSProfile,
        ReliabilityPolicy,
        qos_profile_parameter_events,
    )
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, String, UInt32

    t, q = contract.CONTROLLER_TOPICS, contract.RECORD_QOS
    return (
        (contract.CLOCK, Clock, q),
        (contract.JOINT_STATES, JointState, q),
        (contract.WRENCH, WrenchStamped, q),
        (contract.EFFORT_COMMANDS, JointState, q),
        (t["task_state"], JointState, q),
        (t["torques"], JointState, q),
        (t["force"], WrenchStamped, q),
        (t["compute_time"], Float64, q),
        (contract.DIAGNOSTICS, DiagnosticArray, q),
        (contract.GUARD_EVENTS, DiagnosticArray, q),
        (contract.SIM_RESETS, UInt32, q),
        (DISTURBANCE, WrenchStamped, q),
        (TARGET_POSE, PoseStamped, q),
        (contract.ROBOT_DESCRIPTION, String, contract.DESCRIPTION_QOS),
        ("/parameter_events", ParameterEvent, qos_profile_parameter_events),
        # /rosout keeps its last 1000 lines for late joiners: take them (the nodes' start-up
        # messages come before the recorder has matched).
        (
            "/rosout",
            Log,
            QoSProfile(
                depth=1000,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL,
            ),
        ),
    )


# The simulator's applied disturbance (its ~/disturbance: frame world, zero outside the
# window), recorded beside the step topics but not waited for (a world without one may
# not publish it).
DISTURBANCE = f"/{contract.SIM_NODE}/disturbance"
# The controller's live target (geometry_msgs/PoseStamped), which a scenario's ric_run
# section may send during the run; recorded, so the recording says when it came.
TARGET_POSE = f"{contract.CONTROLLER_NS}/target_pose"


def target_pose_message(
    stamp_ns: int, position, orientation_xyzw, frame: str = contract.WORLD_FRAME
):
    """The geometry_msgs/PoseStamped of a target pose (position [m], unit quaternion (x,
    y, z, w)), as a run sends it to the controller's ~/target_pose."""
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.stamp = contract.ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in orientation_xyzw)
    return msg


# Topics that carry a stamp and one message per control step.
STEP_TOPICS = (
    contract.JOINT_STATES,
    contract.WRENCH,
    contract.EFFORT_COMMANDS,
    contract.CONTROLLER_TOPICS["task_state"],
    contract.CONTROLLER_TOPICS["torques"],
    contract.CONTROLLER_TOPICS["force"],
)


class Monitor:
    """A node in a private Context on ``domain_id`` that records the run.

    Subscriptions are raw (serialized CDR bytes, no conversion in the callback), so the
    monitor keeps up with every topic at 1 kHz on a loaded machine. Every message goes to
    ``recorder`` (an MCAP file) if one is given and, with ``keep``, to ``raw`` in memory.
    """

    def __init__(
        self,
        domain_id: int,
        recorder=None,
        keep: bool = True,
        topics=None,
        namespace: str = "",
        command_topic: str | None = None,
        live_tf: bool = False,
    ) -> None:
        """``topics``: the topics to subscribe to (default: every recorded topic); a
        benchmark that must not load the machine watches /diagnostics alone.
        ``namespace``: the nodes' namespace ("" or "/left"): the contract's topics are
        watched there (and kept and recorded under their root names, so readers need not
        know it). ``command_topic``: the controller's forward_effort topic (relative to the
        namespace), None for the JointState commands on /effort_commands; its
        Float64MultiArray commands are recorded in its place (a relative name under its
        root name, as the contract's topics), with no stamp: by the time they came.
        ``live_tf``: the run's state publisher runs: its /tf and /tf_static are recorded
        too (with every other topic), and it is one more subscriber of /joint_states."""
        from .recording import type_name_of

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(
            context=self.context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self.node = rclpy.create_node("ric_monitor", context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.recorder = recorder
        self.ns = namespace.rstrip("/")
        self._names = {}  # recorded name -> the topic's name on the graph, where they differ
        self.command_topic = (
            self.name(contract.EFFORT_COMMANDS)
            if not command_topic
            else command_topic
            if command_topic.startswith("/")
            else f"{self.ns}/{command_topic}"
        )
        self.live_tf = live_tf
        everything = topics is None
        topics = [t for t in recorded_topics() if topics is None or t[0] in topics]
        if live_tf and everything:
            from tf2_msgs.msg import TFMessage

            from ric_state_publisher.node import TF, TF_QOS, TF_STATIC, TF_STATIC_QOS

            topics += [(TF, TFMessage, TF_QOS), (TF_STATIC, TFMessage, TF_STATIC_QOS)]
        self._command_watched = any(t[0] == contract.EFFORT_COMMANDS for t in topics)
        if command_topic and self._command_watched:  # the forward commands in their place
            from std_msgs.msg import Float64MultiArray

            recorded = "/" + command_topic.lstrip("/")
            self._names[recorded] = self.command_topic
            topics = [t for t in topics if t[0] != contract.EFFORT_COMMANDS] + [
                (recorded, Float64MultiArray, contract.RECORD_QOS)
            ]
        self.watched = {t[0] for t in topics}
        self.types = {topic: cls for topic, cls, _ in topics}
        self.raw: dict[str, list] = {topic: [] for topic, _, _ in topics}
        self.last: dict[str, bytes | None] = {topic: None for topic, _, _ in topics}
        self.count: dict[str, int] = {topic: 0 for topic, _, _ in topics}
        self._keep = keep
        for topic, cls, qos in topics:
            if recorder is not None:
                recorder.add_topic(topic, type_name_of(cls))
            self.node.create_subscription(
                cls, self.name(topic), self._recorder(topic), qos, raw=True
            )
        self.diagnostics: dict[str, dict] = {}
        self._diag_seen: dict[str, float] = {}
        self.sim_time = 0.0
        self._phi0 = None
        self._target_pub = None
        self._last_state_wall = time.monotonic()

    def name(self, topic: str) -> str:
        """Where the nodes' ``topic`` (a root name of the contract) is in the namespace;
        /rosout and /parameter_events stay where every node has them."""
        if topic in self._names:
            return self._names[topic]
        return topic if topic in ("/rosout", "/parameter_events") else self.ns + topic

    def _recorder(self, topic: str):
        rows, last, count, rec = self.raw[topic], self.last, self.count, self.recorder
        keep = self._keep
        is_state = topic == contract.JOINT_STATES
        is_diag = topic == contract.DIAGNOSTICS

        def record(data):
            now = time.time_ns()
            last[topic] = data
            count[topic] += 1
            if keep:
                rows.append((now, data))
            if rec is not None:
                rec.write(topic, data, now)
            if is_state:
                self._last_state_wall = time.monotonic()
            elif is_diag:
                self._on_diag(data)
                if contract.JOINT_STATES not in self.watched:
                    self._last_state_wall = time.monotonic()

        return record

    def messages(self, topic: str):
        """(received wall ns, message) of everything kept in memory for ``topic``."""
        from rclpy.serialization import deserialize_message

        t = self.types[topic]
        return [(r, deserialize_message(d, t)) for r, d in self.raw[topic]]

    def _last(self, topic: str):
        from rclpy.serialization import deserialize_message

        data = self.last[topic]
        return None if data is None else deserialize_message(data, self.types[topic])

    def _on_diag(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, DiagnosticArray)
        for st in msg.status:
            self.diagnostics[st.name] = diag_values(st)
            self._diag_seen[st.name] = time.monotonic()

    # -- driving -------------------------------------------------------------------------
    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.01, end - time.monotonic())))
            if self.recorder is not None:
                self.recorder.maybe_flush()
            if time.monotonic() >= end:
                return

    def graph_ready(self) -> bool:
        n = self.node
        names = set(n.get_node_names_and_namespaces())
        mine = lambda topic: int(topic in self.watched)  # noqa: E731
        ns = self.ns or "/"
        cmd = self.command_topic
        task = contract.CONTROLLER_TOPICS["task_state"]
        return (
            (contract.SIM_NODE, ns) in names
            and (contract.CONTROLLER_NODE, ns) in names
            and n.count_subscribers(self.name(contract.JOINT_STATES))
            >= 1 + mine(contract.JOINT_STATES) + int(self.live_tf)
            # the state publisher's second input: without it matched before the start, a
            # run's first target frames on /tf are lost (0.2-0.5 s of them were, under load)
            and n.count_subscribers(self.name(task)) >= mine(task) + int(self.live_tf)
            and n.count_publishers(cmd) >= 1
            and n.count_subscribers(cmd) >= 1 + int(self._command_watched)
        )

    def data_flows(self) -> bool:
        """Every per-step topic the monitor watches has reached it at least once."""
        return all(self.count[t] > 0 for t in STEP_TOPICS if t in self.watched)

    def start_simulation(self, timeout: float = 10.0) -> None:
        """Call the simulator's ~/start service."""
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, f"{self.ns}/{contract.SIM_NODE}/start")
        # The handshake traffic (the state at t = 0, re-sent until the run starts, and its
        # answers) stays in the recording; readers merge messages by stamp.
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise RuntimeError("the simulator's ~/start service did not appear")
            future = client.call_async(Trigger.Request())
            end = time.monotonic() + timeout
            while not future.done() and time.monotonic() < end:
                self.executor.spin_once(timeout_sec=0.01)
            if not future.done():
                raise RuntimeError("the simulator did not answer ~/start")
        finally:
            self.node.destroy_client(client)

    def send_target_pose(
        self,
        stamp_ns: int,
        position,
        orientation_xyzw,
        frame: str = contract.WORLD_FRAME,
        timeout: float = 10.0,
    ) -> None:
        """Publish a target pose (position [m], unit quaternion (x, y, z, w)) to the
        controller's ~/target_pose, stamped ``stamp_ns`` (when its move starts: a run
        sends a scenario's target early, stamped at its time). Reliable and
        transient-local: it matches a subscription of either durability, and one that
        joins late; published once the controller's subscription has matched (a volatile
        one would not get a message sent before), RuntimeError if it does not within
        ``timeout`` wall seconds."""
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        topic = self.ns + TARGET_POSE
        if self._target_pub is None:
            self._target_pub = self.node.create_publisher(
                PoseStamped,
                topic,
                QoSProfile(
                    depth=1,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL,
                ),
            )

        def matched() -> bool:  # every subscription known (the controller's among them)
            subs = self.node.get_subscriptions_info_by_topic(topic)
            return any(
                s.node_name == contract.CONTROLLER_NODE for s in subs
            ) and self._target_pub.get_subscription_count() >= len(subs)

        end = time.monotonic() + timeout
        while not matched():
            if time.monotonic() > end:
                raise RuntimeError(f"the controller's {topic} did not match within {timeout:g} s")
            self.executor.spin_once(timeout_sec=0.01)
        self._target_pub.publish(target_pose_message(stamp_ns, position, orientation_xyzw, frame))

    def last_stamp_ns(self, topic: str) -> int:
        msg = self._last(topic)
        return -1 if msg is None else contract.stamp_to_ns(msg.header.stamp)

    def drain(self, t_end_ns: int, timeout: float) -> bool:
        """Wait until every topic has delivered its message stamped ``t_end_ns``; False if
        some had not within ``timeout`` wall seconds."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(self.last_stamp_ns(t) >= t_end_ns for t in STEP_TOPICS if t in self.watched):
                return True
            self.spin(0.02)
        return False

    def stalled_for(self) -> float:
        return time.monotonic() - self._last_state_wall

    def update_sim_time(self) -> float:
        """Newest simulation time seen: from /joint_states, or from the simulator's
        diagnostics (1 Hz) when the monitor does not watch the states."""
        if contract.JOINT_STATES in self.watched:
            msg = self._last(contract.JOINT_STATES)
            t = None if msg is None else contract.stamp_to_ns(msg.header.stamp) * 1e-9
        else:
            t = self.diagnostics.get(f"{contract.SIM_NODE}: loop", {}).get("sim_time_s")
        if t is not None:
            self.sim_time = max(self.sim_time, float(t))
        return self.sim_time

    def crank_progress(self) -> tuple[float, float]:
        """(crank angle turned, target angle turned) [deg] from the controller's topics;
        NaN for a task without the crank's angle (position, pose)."""
        last = self._last(contract.CONTROLLER_TOPICS["task_state"])
        if last is None:
            return 0.0, 0.0
        if list(last.name[:1]) != ["phi"]:
            return math.nan, math.nan
        if self._phi0 is None:
            self._phi0 = last.position[2]
        return (
            math.degrees(last.position[0] - self._phi0),
            math.degrees(last.position[2] - self._phi0),
        )

    def collect_final_diagnostics(self, timeout: float) -> None:
        """Wait for one diagnostics message from each node newer than now."""
        since = time.monotonic()
        names = {f"{contract.SIM_NODE}: loop", f"{contract.CONTROLLER_NODE}: loop"}
        end = since + timeout
        while time.monotonic() < end:
            self.spin(0.05)
            if all(self._diag_seen.get(k, 0.0) > since for k in names):
                return

    def series(self) -> dict:
        """The run's arrays from what was kept in memory (see :func:`series_from_messages`)."""
        return series_from_messages(
            {t: self.messages(t) for t in STEP_TOPICS if t in self.watched}, self.diagnostics
        )

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def diag_values(status) -> dict:
    d = {kv.key: kv.value for kv in status.values}
    d["_level"] = (
        int.from_bytes(status.level, "little")
        if isinstance(status.level, bytes)
        else int(status.level)
    )
    d["_message"] = status.message
    return d


def series_from_messages(msgs: dict, diagnostics: dict | None = None) -> dict:
    """Arrays of a run from {topic: [(time, message), ...]} (see :func:`series_from_records`);
    diagnostics default to the last status of each name on /diagnostics."""
    t = contract.CONTROLLER_TOPICS
    st = lambda m: contract.stamp_to_ns(m.header.stamp)  # noqa: E731
    get = lambda topic: msgs.get(topic, [])  # noqa: E731
    states = [
        (st(m), list(m.name), list(m.position), list(m.velocity), list(m.effort))
        for _, m in get(contract.JOINT_STATES)
    ]
    commands = [(st(m), list(m.name), list(m.effort)) for _, m in get(contract.EFFORT_COMMANDS)]
    task = [
        (st(m), list(m.name), list(m.position), list(m.velocity), list(m.effort))
        for _, m in get(t["task_state"])
    ]
    torques = [(st(m), list(m.name), list(m.effort)) for _, m in get(t["torques"])]
    forces = [
        (st(m), [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]) for _, m in get(t["force"])
    ]

    def wrench(m):
        w = m.wrench
        return [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]

    sensor = [(st(m), wrench(m), m.header.frame_id) for _, m in get(contract.WRENCH)]
    pushes = [(st(m), wrench(m)) for _, m in get(DISTURBANCE)]
    if diagnostics is None:
        diagnostics = {}
        for _, m in get(contract.DIAGNOSTICS):
            for status in m.status:
                diagnostics[status.name] = diag_values(status)
    return series_from_records(states, commands, task, torques, forces, diagnostics, sensor, pushes)


def _dedupe(rows):
    seen, out = set(), []
    for r in rows:
        if r[0] not in seen:
            seen.add(r[0])
            out.append(r)
    out.sort(key=lambda r: r[0])
    return out


def simulator_states(states: list) -> list:
    """The states of a recording that are the simulator's: a recording holds every message
    on /joint_states, a stray or hostile publisher's too (the nodes refuse those; the
    metrics must not use them). Kept: rows with the names most rows carry, one value per
    name in each array, every value finite, and a stamp on the simulator's step grid (the
    most common step between consecutive stamps)."""
    from collections import Counter

    if not states:
        return states
    names = Counter(tuple(r[1]) for r in states).most_common(1)[0][0]
    n = len(names)

    def sound(r):
        return (
            tuple(r[1]) == names
            and all(len(a) == n for a in r[2:5])
            and all(np.isfinite(a).all() for a in r[2:5])
        )

    rows = [r for r in states if sound(r)]
    stamps = sorted({r[0] for r in rows})
    steps = Counter(b - a for a, b in zip(stamps, stamps[1:]) if b > a)
    if steps:
        step = steps.most_common(1)[0][0]
        rows = [r for r in rows if r[0] % step == 0]
    return rows


def _stamps_s(rows) -> np.ndarray:
    """(N,) [s] of rows whose first entry is a stamp [ns]."""
    return np.array([r[0] for r in rows]) * 1e-9


def _stamped(s: dict, rows, t_key: str, key: str, column: int = 1) -> list:
    """Into ``s``: ``t_key`` the stamps [s] and ``key`` the ``column`` of ``rows``
    (re-sent duplicates dropped), if any are left; the rows left."""
    rows = _dedupe(rows)
    if rows:
        s[t_key] = _stamps_s(rows)
        s[key] = np.array([r[column] for r in rows])
    return rows


def series_from_records(
    states, commands, task, torques, forces, diagnostics, sensor=(), pushes=()
) -> dict:
    """Arrays of a run, one row per simulation stamp (re-sent duplicates dropped).

    Keys: state_t (N,), joint_names, q, dq, effort (N, m), crank (N,);
    cmd_t (K,), cmd_effort (K, m) (without stamped commands: torque_t, tau); task_t (K,),
    task_names, x, x_d, dx,
    xdot, dx_d, f_task (K, l); torque_t, tau, tau_effector, tau_comp, tau_joint (K, m);
    force_t, force (K, 3); diagnostics {status name: {key: value}}; from ``sensor``
    (stamp, wrench (6,), frame_id) of /ft_sensor/wrench: ft_t, ft (K, 6) (force [N],
    torque [Nm]), ft_frame (the first message's frame); from ``pushes`` (stamp, wrench)
    of /ric_sim/disturbance: push_t, push (K, 6), world frame.
    """
    s: dict = {"diagnostics": diagnostics}
    states = _dedupe(simulator_states(states))
    if states:
        names = states[0][1]
        arm = [i for i, n in enumerate(names) if n != contract.CRANK_JOINT]
        ci = names.index(contract.CRANK_JOINT) if contract.CRANK_JOINT in names else None
        s["joint_names"] = [names[i] for i in arm]
        s["state_t"] = _stamps_s(states)
        s["q"] = np.array([[r[2][i] for i in arm] for r in states])
        s["dq"] = np.array([[r[3][i] for i in arm] for r in states])
        s["effort"] = np.array([[r[4][i] for i in arm] for r in states])
        s["crank"] = (
            np.array([r[2][ci] for r in states]) if ci is not None else np.zeros(len(states))
        )
    _stamped(s, commands, "cmd_t", "cmd_effort", column=2)
    task = _dedupe(task)
    if task:
        l = len(task[0][1]) // 3
        s["task_names"] = task[0][1][:l]
        pos = np.array([r[2] for r in task])
        vel = np.array([r[3] for r in task])
        eff = np.array([r[4] for r in task])
        s["task_t"] = _stamps_s(task)
        s["x"], s["x_d"], s["dx"] = pos[:, :l], pos[:, l : 2 * l], pos[:, 2 * l :]
        s["xdot"], s["dx_d"] = vel[:, :l], vel[:, l : 2 * l]
        s["f_task"], s["ddx_d"] = eff[:, :l], eff[:, l : 2 * l]
    torques = _dedupe(torques)
    if torques:
        vals = np.array([r[2] for r in torques])
        m = vals.shape[1] // 4
        s["torque_t"] = _stamps_s(torques)
        for k, part in enumerate(("tau", "tau_effector", "tau_comp", "tau_joint")):
            s[part] = vals[:, k * m : (k + 1) * m]
        if "cmd_t" not in s:
            # forward_effort: the commands (Float64MultiArray) carry no stamp; the torque
            # the controller sent is also its torques' first part, stamped with the state
            # it answers, so the command series (and the stability verdict) come from there
            s["cmd_t"], s["cmd_effort"] = s["torque_t"], s["tau"]
    _stamped(s, forces, "force_t", "force")
    sensor = _stamped(s, sensor, "ft_t", "ft")
    if sensor:
        s["ft_frame"] = sensor[0][2]
    _stamped(s, pushes, "push_t", "push")
    return s
