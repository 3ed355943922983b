"""A reset is announced by the simulator, never inferred from one state's stamp: a forged
state at t = 0 is refused and counted and restarts nothing; an announcement from anyone but
the simulator alone is refused; the simulator's own ~/reset still restarts the controller."""

import math
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from node_harness import NAMES, Q0, stamps
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt32
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_bringup.running.orchestrator import System, prepare_config

MS = 1_000_000


def announcer(h, context, name):
    """A node called ``name`` publishing reset announcements, matched with the controller."""
    node = rclpy.create_node(name, context=context)
    pub = node.create_publisher(UInt32, contract.SIM_RESETS, contract.RESET_QOS)
    h.executor.add_node(node)
    assert h.spin_until(lambda: pub.get_subscription_count() > 0)
    return node, pub


def run_steps(h, first, n, force=(3.0, 0.0, 0.0)):
    for k in range(first, first + n):
        h.state(k * MS, wrench=force)
        assert h.spin_until(lambda k=k: stamps(h.commands)[-1:] == [k * MS]), dict(h.ctl.rejected)


def test_a_forged_state_at_t0_is_refused_counted_and_restarts_nothing(controller):
    h = controller()
    run_steps(h, 0, 20)
    f_before = h.ctl._f_filtered.copy()
    assert np.linalg.norm(f_before) > 0.1  # the filter has moved towards the 3 N
    n = len(h.commands)
    h.state(0, wrench=(0.0, 0.0, 0.0))  # no announcement
    assert h.spin_until(lambda: h.ctl.rejected["state_unannounced_reset"] == 1)
    h.spin_until(lambda: len(h.commands) > n, timeout=0.3)
    assert len(h.commands) == n, "a command answered the forged state"
    np.testing.assert_array_equal(h.ctl._f_filtered, f_before)  # filter not reset
    assert h.ctl._last_t_ns == 19 * MS
    run_steps(h, 20, 1)  # the run goes on, one step after the last
    assert stamps(h.commands)[-2:] == [19 * MS, 20 * MS]


def test_the_simulators_announcement_restarts_once(controller, ros_context):
    h = controller()
    _, pub = announcer(h, ros_context, contract.SIM_NODE)
    run_steps(h, 0, 10)
    pub.publish(UInt32(data=1))
    assert h.spin_until(lambda: h.ctl._reset_announced)
    h.state(0, wrench=(0.0, 0.0, 0.0))
    assert h.spin_until(lambda: len(h.commands) == 11)
    assert stamps(h.commands)[-1] == 0
    np.testing.assert_array_equal(h.ctl._f_filtered, 0.0)  # started over
    run_steps(h, 1, 5)  # the new run goes on
    # one announcement, one restart: a second state at t = 0 later is refused
    h.state(0)
    assert h.spin_until(lambda: h.ctl.rejected["state_unannounced_reset"] == 1)
    assert stamps(h.commands)[-1] == 5 * MS and not h.ctl.rejected["reset_untrusted"]


def test_an_announcement_beside_another_publisher_is_refused(controller, ros_context):
    h = controller()
    announcer(h, ros_context, contract.SIM_NODE)  # the simulator, silent
    _, forged = announcer(h, ros_context, "hostile")
    assert h.spin_until(lambda: len(h.ctl.get_publishers_info_by_topic(contract.SIM_RESETS)) == 2)
    run_steps(h, 0, 10)
    forged.publish(UInt32(data=1))
    assert h.spin_until(lambda: h.ctl.rejected["reset_untrusted"] == 1)
    h.state(0)
    assert h.spin_until(lambda: h.ctl.rejected["state_unannounced_reset"] == 1)
    assert stamps(h.commands)[-1] == 9 * MS and len(h.commands) == 10


def test_bytes_that_are_no_announcement_are_refused(controller, ros_context):
    h = controller()
    _, pub = announcer(h, ros_context, contract.SIM_NODE)
    run_steps(h, 0, 3)
    pub.publish(b"\x00\x01\x00\x00\x07")  # a CDR header and one byte: no UInt32
    assert h.spin_until(lambda: h.ctl.rejected["reset_malformed"] == 1)
    h.state(0)
    assert h.spin_until(lambda: h.ctl.rejected["state_unannounced_reset"] == 1)


def _stamped(mon, topic, cls, since=0):
    return [deserialize_message(d, cls) for _, d in mon.raw[topic][since:]]


def _call(mon, client):
    future = client.call_async(Trigger.Request())
    end = time.monotonic() + 10.0
    while not future.done() and time.monotonic() < end:
        mon.spin(0.01)
    assert future.done() and future.result().success
    return future.result()


def _ctl_diag(mon, key):
    return int(float(mon.diagnostics.get(f"{contract.CONTROLLER_NODE}: loop", {}).get(key, 0)))


def test_hostile_t0_states_mid_run_and_a_genuine_reset(tmp_path):
    """Lockstep run; mid-run a hostile node sends states at t = 0 (with and without a
    forged announcement); later the simulator's ~/reset restarts the controller."""
    cfg = prepare_config(mode="ric", lockstep=True)
    task_topic, force_topic = (contract.CONTROLLER_TOPICS[k] for k in ("task_state", "force"))
    with System(cfg, tmp_path) as system:
        mon = system.monitor
        while mon.update_sim_time() < 0.3:
            system.check()
            mon.spin(0.02)
        # a new turn from here: a controller that restarted would go back to the first one
        _call(mon, mon.node.create_client(Trigger, f"/{contract.CONTROLLER_NODE}/start_turn"))
        n_cmd0 = mon.count[contract.EFFORT_COMMANDS]
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=system.domain_id)
        node = rclpy.create_node("hostile", context=ctx)
        pub_state = node.create_publisher(JointState, contract.JOINT_STATES, contract.STATE_PUB_QOS)
        pub_reset = node.create_publisher(UInt32, contract.SIM_RESETS, contract.RESET_QOS)
        forged = contract.joint_state_msg(0, NAMES, [*Q0, math.pi], [0.0] * 5, [0.0] * 5)
        sent = 0
        try:
            # every subscriber of the states matched, the controller's among them (the
            # monitor and the state publisher subscribe too: a count alone can be reached
            # before the controller is matched, and its first forged state then lost)
            def matched():
                subs = node.get_subscriptions_info_by_topic(contract.JOINT_STATES)
                return (
                    any(i.node_name == contract.CONTROLLER_NODE for i in subs)
                    and pub_state.get_subscription_count() >= len(subs)
                    and pub_reset.get_subscription_count() >= 1
                )

            while not matched():
                mon.spin(0.02)
            t_attack = mon.update_sim_time()
            for k in range(40):
                if k % 2:
                    pub_reset.publish(UInt32(data=1000 + k))  # forged announcement first
                pub_state.publish(forged)
                sent += 1
                mon.spin(0.02)
                system.check()
            assert mon.update_sim_time() > t_attack, "the run did not go on meanwhile"
            mon.collect_final_diagnostics(5.0)
        finally:
            node.destroy_node()
            ctx.try_shutdown()
        assert _ctl_diag(mon, "rejected_state_unannounced_reset") == sent
        assert _ctl_diag(mon, "rejected_reset_untrusted") == sent // 2
        cmds = _stamped(mon, contract.EFFORT_COMMANDS, JointState, n_cmd0)
        stamps = [contract.stamp_to_ns(c.header.stamp) for c in cmds]
        assert max(stamps) > t_attack * 1e9 and min(stamps) > 0, "a command answered a forged state"
        # neither filter nor trajectory started over: the filtered force never falls back
        # to its initial zero (a restarted filter is exactly zero for its first step), and
        # phi_d never jumps
        forces = _stamped(mon, force_topic, WrenchStamped)
        after = [f.wrench.force for f in forces if contract.stamp_to_ns(f.header.stamp) > 0]
        assert contract.stamp_to_ns(forces[-1].header.stamp) > t_attack * 1e9
        assert all((f.x, f.y, f.z) != (0.0, 0.0, 0.0) for f in after)
        task = _stamped(mon, task_topic, JointState)
        phi_d = np.array(
            [t.position[2] for t in task if t.header.stamp.sec or t.header.stamp.nanosec]
        )
        assert np.abs(np.diff(phi_d)).max() < 0.01  # rad per step

        # the genuine reset, once the hostile publisher has left the graph
        while mon.node.count_publishers(contract.SIM_RESETS) != 1:
            mon.spin(0.05)
        mon.spin(0.5)
        n_cmd1, n_task1 = mon.count[contract.EFFORT_COMMANDS], mon.count[task_topic]
        _call(mon, mon.node.create_client(Trigger, f"/{contract.SIM_NODE}/reset"))

        def since_reset():
            """Stamps of the commands from the first one at t = 0 after the reset on."""
            cmds = [
                contract.stamp_to_ns(c.header.stamp)
                for c in _stamped(mon, contract.EFFORT_COMMANDS, JointState, n_cmd1)
            ]
            return cmds[cmds.index(0) :] if 0 in cmds else []

        end = time.monotonic() + 30.0
        while time.monotonic() < end and max(since_reset(), default=0) < 0.2e9:
            system.check()
            mon.spin(0.05)
        assert max(since_reset(), default=0) >= 0.2e9, "the run did not start over"
        task = _stamped(mon, task_topic, JointState, n_task1)
        first = next(t for t in task if contract.stamp_to_ns(t.header.stamp) == 0)
        # phi_d back on the first turn: at t = 0 it is the initial crank angle (pi)
        assert first.position[2] == pytest.approx(math.pi, abs=1e-9)
        mon.collect_final_diagnostics(5.0)
        assert _ctl_diag(mon, "rejected_state_unannounced_reset") == sent  # no new refusal
