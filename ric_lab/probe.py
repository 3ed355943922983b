"""``python -m ric_lab.probe T [--start]``: wait until the simulator publishes a state
stamped at or after T seconds, then print what was seen as JSON (used to check a two-host
set-up). With ``--start`` the simulator is held at t = 0 (``wait_for_start``): the probe
calls its ~/start once the first state reached it and the controller's commands are matched,
so it sees the run from its start however long discovery took."""

from __future__ import annotations

import json
import sys
import time

import rclpy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_msgs_py.process import make_executor


def main(t_end: float, timeout: float = 60.0, start: bool = False) -> int:
    rclpy.init()
    node = rclpy.create_node("ric_probe")
    seen = {
        "states": 0,
        "commands": 0,
        "first_crank": None,
        "last_crank": None,
        "last_stamp_s": -1.0,
    }

    def on_state(msg):
        seen["states"] += 1
        crank = msg.position[msg.name.index(contract.CRANK_JOINT)]
        if seen["first_crank"] is None:
            seen["first_crank"] = crank
        seen["last_crank"] = crank
        seen["last_stamp_s"] = contract.stamp_to_ns(msg.header.stamp) * 1e-9

    def on_command(msg):
        seen["commands"] += 1

    node.create_subscription(JointState, contract.JOINT_STATES, on_state, contract.RECORD_QOS)
    commands = node.create_subscription(
        JointState, contract.EFFORT_COMMANDS, on_command, contract.RECORD_QOS
    )
    ex = make_executor()
    ex.add_node(node)
    end = time.monotonic() + timeout
    if start:
        client = node.create_client(Trigger, f"/{contract.SIM_NODE}/start")
        # the states come from this host's simulator at once; the commands from the other
        # host's controller only once this subscription has matched it: starting before
        # that missed every command of a short run
        while (not seen["states"] or commands.get_publisher_count() < 1) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        if client.wait_for_service(timeout_sec=max(0.0, end - time.monotonic())):
            future = client.call_async(Trigger.Request())
            ex.spin_until_future_complete(future, timeout_sec=max(0.0, end - time.monotonic()))
    while seen["last_stamp_s"] < t_end - 1e-9 and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    print(json.dumps(seen))
    return 0 if seen["last_stamp_s"] >= t_end - 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main(float(sys.argv[1]), start="--start" in sys.argv[2:]))
