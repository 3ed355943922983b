"""The orchestrator's own node: watches the graph and collects what the nodes publish."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

import ric_msgs_py as contract


class Monitor:
    """A node in a private Context on ``domain_id`` that records the run in memory."""

    def __init__(self, domain_id: int) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("ric_monitor", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        n, t = self.node, contract.CONTROLLER_TOPICS
        q = contract.RECORD_QOS
        self.states: list = []
        self.commands: list = []
        self.task: list = []
        self.torques: list = []
        self.forces: list = []
        self.diagnostics: dict[str, dict] = {}
        self._diag_seen: dict[str, float] = {}
        self.sim_time = 0.0
        self._last_state_wall = time.monotonic()
        n.create_subscription(JointState, contract.JOINT_STATES, self._on_state, q)
        n.create_subscription(JointState, contract.EFFORT_COMMANDS, self._on_command, q)
        n.create_subscription(JointState, t["task_state"], self._on_task, q)
        n.create_subscription(JointState, t["torques"], self._on_torques, q)
        n.create_subscription(WrenchStamped, t["force"], self._on_force, q)
        n.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diag, 100)

    # -- callbacks (msg, info): info carries DDS source and reception timestamps ----------
    def _on_state(self, msg, info) -> None:
        stamp = contract.stamp_to_ns(msg.header.stamp)
        self.states.append((stamp, info["source_timestamp"], list(msg.name),
                            list(msg.position), list(msg.velocity), list(msg.effort)))
        self.sim_time = max(self.sim_time, stamp * 1e-9)
        self._last_state_wall = time.monotonic()

    def _on_command(self, msg, info) -> None:
        self.commands.append((contract.stamp_to_ns(msg.header.stamp),
                              info["received_timestamp"], list(msg.name), list(msg.effort)))

    def _on_task(self, msg) -> None:
        self.task.append((contract.stamp_to_ns(msg.header.stamp), list(msg.name),
                          list(msg.position), list(msg.velocity), list(msg.effort)))

    def _on_torques(self, msg) -> None:
        self.torques.append((contract.stamp_to_ns(msg.header.stamp), list(msg.name),
                             list(msg.effort)))

    def _on_force(self, msg) -> None:
        f = msg.wrench.force
        self.forces.append((contract.stamp_to_ns(msg.header.stamp), [f.x, f.y, f.z]))

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            self.diagnostics[st.name] = {kv.key: kv.value for kv in st.values}
            self.diagnostics[st.name]["_level"] = int.from_bytes(st.level, "little") \
                if isinstance(st.level, bytes) else int(st.level)
            self.diagnostics[st.name]["_message"] = st.message
            self._diag_seen[st.name] = time.monotonic()

    # -- driving -------------------------------------------------------------------------
    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.01, end - time.monotonic())))
            if time.monotonic() >= end:
                return

    def graph_ready(self) -> bool:
        n = self.node
        names = set(n.get_node_names())
        return (contract.SIM_NODE in names and contract.CONTROLLER_NODE in names
                and n.count_subscribers(contract.JOINT_STATES) >= 2
                and n.count_publishers(contract.EFFORT_COMMANDS) >= 1
                and n.count_subscribers(contract.EFFORT_COMMANDS) >= 2)

    def stalled_for(self) -> float:
        return time.monotonic() - self._last_state_wall

    def crank_progress(self) -> tuple[float, float]:
        """(crank angle turned, target angle turned) [deg] from the controller's topics."""
        if not self.task:
            return 0.0, 0.0
        first, last = self.task[0], self.task[-1]
        return (math.degrees(last[2][0] - first[2][2]), math.degrees(last[2][2] - first[2][2]))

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
        return series_from_records(self.states, self.commands, self.task, self.torques,
                                   self.forces, self.diagnostics)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def _dedupe(rows):
    seen, out = set(), []
    for r in rows:
        if r[0] not in seen:
            seen.add(r[0])
            out.append(r)
    out.sort(key=lambda r: r[0])
    return out


def series_from_records(states, commands, task, torques, forces, diagnostics) -> dict:
    """Arrays of a run, one row per simulation stamp (re-sent duplicates dropped).

    Keys: state_t (N,), joint_names, q, dq, effort (N, m), crank (N,), state_src_ns (N,);
    cmd_t, cmd_recv_ns (K,), cmd_effort (K, m); task_t (K,), task_names, x, x_d, dx,
    xdot, dx_d, f_task (K, l); torque_t, tau, tau_effector, tau_comp, tau_joint (K, m);
    force_t, force (K, 3); diagnostics {status name: {key: value}}.
    """
    s: dict = {"diagnostics": diagnostics}
    states = _dedupe(states)
    if states:
        names = states[0][2]
        arm = [i for i, n in enumerate(names) if n != contract.CRANK_JOINT]
        ci = names.index(contract.CRANK_JOINT) if contract.CRANK_JOINT in names else None
        s["joint_names"] = [names[i] for i in arm]
        s["state_t"] = np.array([r[0] for r in states]) * 1e-9
        s["state_src_ns"] = np.array([r[1] for r in states], dtype=np.int64)
        s["q"] = np.array([[r[3][i] for i in arm] for r in states])
        s["dq"] = np.array([[r[4][i] for i in arm] for r in states])
        s["effort"] = np.array([[r[5][i] for i in arm] for r in states])
        s["crank"] = (np.array([r[3][ci] for r in states]) if ci is not None
                      else np.zeros(len(states)))
    commands = _dedupe(commands)
    if commands:
        s["cmd_t"] = np.array([r[0] for r in commands]) * 1e-9
        s["cmd_recv_ns"] = np.array([r[1] for r in commands], dtype=np.int64)
        s["cmd_effort"] = np.array([r[3] for r in commands])
    task = _dedupe(task)
    if task:
        l = len(task[0][1]) // 3
        s["task_names"] = task[0][1][:l]
        pos = np.array([r[2] for r in task])
        vel = np.array([r[3] for r in task])
        eff = np.array([r[4] for r in task])
        s["task_t"] = np.array([r[0] for r in task]) * 1e-9
        s["x"], s["x_d"], s["dx"] = pos[:, :l], pos[:, l:2 * l], pos[:, 2 * l:]
        s["xdot"], s["dx_d"] = vel[:, :l], vel[:, l:2 * l]
        s["f_task"], s["ddx_d"] = eff[:, :l], eff[:, l:2 * l]
    torques = _dedupe(torques)
    if torques:
        vals = np.array([r[2] for r in torques])
        m = vals.shape[1] // 4
        s["torque_t"] = np.array([r[0] for r in torques]) * 1e-9
        for k, part in enumerate(("tau", "tau_effector", "tau_comp", "tau_joint")):
            s[part] = vals[:, k * m:(k + 1) * m]
    forces = _dedupe(forces)
    if forces:
        s["force_t"] = np.array([r[0] for r in forces]) * 1e-9
        s["force"] = np.array([r[1] for r in forces])
    return s
