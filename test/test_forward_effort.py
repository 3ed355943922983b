"""The ros2_control command interface (command_interface: forward_effort): the controller
sends std_msgs/Float64MultiArray in the order of command_joints, as a
JointGroupEffortController takes it, and the simulator takes it with that controller's
rules (size check, a non-finite value dropped, both counted) and a command timeout."""

import math
import time

import numpy as np
import pytest
from node_harness import ARM, Q0, ControllerHarness, overrides
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from sim_harness import SimHarness
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

import ric_msgs_py as contract
from ric_controller.node import ControllerNode
from ric_msgs_py import cdr
from ric_msgs_py.params import ParameterConfigError
from ric_sim.node import SimNode

# the effort controller's own order, not the URDF's
COMMAND_JOINTS = ["joint3", "joint1", "joint4", "joint2"]
TOPIC = "/" + contract.FORWARD_COMMANDS


def test_float64_multiarray_bytes_round_trip_through_rclpy():
    data = cdr.Float64ArrayWriter(4).write([1.0, -2.5, 3.0, 4.0])
    msg = deserialize_message(data, Float64MultiArray)
    assert list(msg.data) == [1.0, -2.5, 3.0, 4.0] and list(msg.layout.dim) == []
    # a message with a layout, as other senders fill it: the values are read past it
    other = Float64MultiArray(data=[5.0, 6.0])
    other.layout.dim = [MultiArrayDimension(label="joints", size=2, stride=2)]
    other.layout.data_offset = 0
    assert list(cdr.float64_array_fields(serialize_message(other))) == [5.0, 6.0]
    for bad in (b"\x00\x01\x00\x00\xff", data[:-3]):
        with pytest.raises(contract.ContractError) as exc:
            contract.parse_forward_effort_cdr(bad, 4)
        assert exc.value.kind == "malformed"
    with pytest.raises(contract.ContractError, match="3 values, expected 4") as exc:
        contract.parse_forward_effort_cdr(cdr.Float64ArrayWriter(3).write([0, 0, 0]), 4)
    assert exc.value.kind == "length"


def test_command_joints_must_name_each_arm_joint_once():
    assert contract.command_order(COMMAND_JOINTS, ARM).tolist() == [2, 0, 3, 1]
    for bad in (ARM[:3], ARM + ["gripper"], ["joint1", "joint1", "joint3", "joint4"]):
        with pytest.raises(ValueError, match="exactly once"):
            contract.command_order(bad, ARM)


# -- the controller ----------------------------------------------------------------------
class ControllerProbe(ControllerHarness):
    def __init__(self, context, **params):
        super().__init__(context, **params)
        self.commands = self.record(Float64MultiArray, TOPIC)
        self.old_commands = self.record(JointState, contract.EFFORT_COMMANDS)
        assert self.spin_until(
            lambda: (
                self.pub_state.get_subscription_count() > 0
                and len(self.probe.get_publishers_info_by_topic(TOPIC)) > 0
            )
        )

    def state(self, stamp_ns, names, q, dq):
        """A state as joint_state_broadcaster sends it: its own joint order, extra
        joints."""
        self.pub_state.publish(contract.joint_state_msg(stamp_ns, names, q, dq, [0.0] * len(names)))
        self.pub_wrench.publish(contract.wrench_msg(stamp_ns, (0.0, 0.0, 0.0)))


def broadcaster_state(q, dq):
    """(names, position, velocity) in a broadcaster's order with a gripper and the crank."""
    names = ["gripper", "joint4", contract.CRANK_JOINT, "joint2", "joint1", "joint3"]
    by = dict(zip(ARM, zip(q, dq)))
    by["gripper"], by[contract.CRANK_JOINT] = (0.02, 0.0), (math.pi, 0.0)
    return names, [by[n][0] for n in names], [by[n][1] for n in names]


def test_controller_sends_forward_commands_in_command_joints_order(harnesses):
    # no rate limit: the first torque is the law's, different on every joint
    h = harnesses(
        ControllerProbe,
        command_interface="forward_effort",
        command_joints=COMMAND_JOINTS,
        max_torque_step=0.0,
    )
    assert h.ctl.get_parameter("command_joints").value == COMMAND_JOINTS
    q = Q0 + np.array([0.004, -0.002, 0.003, 0.001])  # off the target: a torque on each
    dq = np.array([0.01, -0.02, 0.03, -0.01])
    h.state(0, *broadcaster_state(q, dq))
    assert h.spin_until(lambda: len(h.commands) == 1)
    sent = np.array(h.commands[0].data)
    tau = h.ctl._last_tau  # the arm's torques, URDF order
    assert len(set(np.round(tau, 6))) == 4, tau  # so that an order shows
    assert sent.tolist() == [tau[ARM.index(j)] for j in COMMAND_JOINTS]
    assert h.ctl.rejected.total() == 0, dict(h.ctl.rejected)
    # a state without a controlled joint: refused, counted, nothing sent
    names, pos, vel = broadcaster_state(q, dq)
    i = names.index("joint2")
    h.state(1_000_000, names[:i] + names[i + 1 :], pos[:i] + pos[i + 1 :], vel[:i] + vel[i + 1 :])
    assert h.spin_until(lambda: h.ctl.rejected["state_names"] == 1)
    h.state(2_000_000, *broadcaster_state(q, dq))
    assert h.spin_until(lambda: len(h.commands) == 2)
    assert h.old_commands == []  # nothing on /effort_commands in this interface


def test_controller_refuses_command_joints_that_miss_a_joint(ros_context):
    with pytest.raises(ParameterConfigError, match="command_joints.*exactly once"):
        ControllerNode(
            context=ros_context,
            parameter_overrides=overrides(
                {"command_interface": "forward_effort", "command_joints": ARM[:3]}
            ),
        )


# -- the simulator as the robot side ------------------------------------------------------
def forward_sim(context, **params):
    h = SimHarness(
        context,
        mode="realtime",
        rate_hz=200.0,
        command_interface="forward_effort",
        command_joints=COMMAND_JOINTS,
        **params,
    )
    h.fwd = h.probe.create_publisher(Float64MultiArray, TOPIC, contract.COMMAND_QOS)
    assert h.spin_until(lambda: h.fwd.get_subscription_count() > 0)
    return h


def applied(h):
    """The torques the motors applied in the newest state, arm order (state effort)."""
    return np.array(h.states[-1].effort[:4])


def test_sim_applies_forward_commands_in_their_joint_order(harnesses):
    h = harnesses(forward_sim, command_timeout_s=5.0)
    values = [1.0, 2.0, 3.0, 4.0]  # joint3, joint1, joint4, joint2
    h.fwd.publish(Float64MultiArray(data=values))
    assert h.spin_until(lambda: h.states and np.allclose(applied(h), [2.0, 4.0, 1.0, 3.0]))
    assert h.sim.latency_samples >= 1  # timed from the newest state before it
    assert h.sim.rejected.total() == 0


@pytest.mark.parametrize(
    "data,kind",
    [
        ([1.0, 2.0, 3.0], "length"),
        ([1.0, 2.0, 3.0, 4.0, 5.0], "length"),
        ([1.0, math.nan, 3.0, 4.0], "non_finite"),
        ([1.0, 2.0, math.inf, 4.0], "non_finite"),
    ],
)
def test_sim_drops_a_bad_forward_command_and_counts_it(harnesses, data, kind):
    h = harnesses(forward_sim, command_timeout_s=5.0)
    good = [1.0, 2.0, 3.0, 4.0]
    h.fwd.publish(Float64MultiArray(data=good))
    assert h.spin_until(lambda: h.states and np.allclose(applied(h), [2.0, 4.0, 1.0, 3.0]))
    h.fwd.publish(Float64MultiArray(data=data))
    assert h.spin_until(lambda: h.sim.rejected[kind] == 1), dict(h.sim.rejected)
    n = len(h.states)
    assert h.spin_until(lambda: len(h.states) > n + 3)
    # dropped: the last good command still holds, no NaN reached the motors
    assert np.allclose(applied(h), [2.0, 4.0, 1.0, 3.0])


def test_sim_applies_zero_torque_after_the_command_timeout(harnesses):
    h = harnesses(forward_sim, command_timeout_s=0.2)
    h.fwd.publish(Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0]))
    assert h.spin_until(lambda: h.states and np.allclose(applied(h), [2.0, 4.0, 1.0, 3.0]))
    held = time.monotonic()
    # no more commands: after 0.2 s of wall clock the motors get zero torque
    assert h.spin_until(lambda: np.allclose(applied(h), 0.0), timeout=10.0)
    assert time.monotonic() - held >= 0.2
    assert h.sim.watchdog_trips == 1 and h.sim.watchdog_steps >= 1
    h.fwd.publish(Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0]))
    assert h.spin_until(lambda: np.allclose(applied(h), [2.0, 4.0, 1.0, 3.0]))
    assert not h.sim.watchdog_active


def test_sim_refuses_forward_effort_in_lockstep(ros_context):
    with pytest.raises(ParameterConfigError, match="command_interface.*realtime"):
        SimNode(
            context=ros_context,
            parameter_overrides=overrides({"command_interface": "forward_effort"}),
        )


# -- a driver's clock ----------------------------------------------------------------------
def test_on_a_drivers_clock_the_states_stamps_are_the_time(harnesses):
    """use_sim_time false and no /clock: states stamped by a driver's clock, here one of
    another epoch than this machine's, are all answered, and the turn starts at the first
    of them (not at t = 0 of that clock, long past)."""
    h = harnesses(ControllerProbe, use_sim_time=False, command_interface="forward_effort")
    t0 = 1_000_000_000 * 1_000_000_000 // 7  # about 4.5 years after the epoch
    task = h.record(JointState, contract.CONTROLLER_TOPICS["task_state"])
    h.spin_until(lambda: h.ctl.pub_task.get_subscription_count() > 0)
    for k in range(5):
        h.state(t0 + k * 1_000_000, *broadcaster_state(Q0, np.zeros(4)))
        assert h.spin_until(lambda k=k: len(h.commands) == k + 1), dict(h.ctl.rejected)
    assert h.ctl.skipped_late_states == 0 and h.ctl.rejected.total() == 0
    assert h.ctl.trajectory.t_start == pytest.approx(t0 * 1e-9)
    phi_d = task[-1].position[2]  # (phi, r, phi_d, ...): at the start of the turn
    assert phi_d == pytest.approx(h.ctl.core.phi_initial, abs=1e-6)
    # a state far ahead of the newest one is still refused
    h.state(t0 + 10 * 1_000_000_000, *broadcaster_state(Q0, np.zeros(4)))
    assert h.spin_until(lambda: h.ctl.rejected["state_future_stamp"] == 1)
