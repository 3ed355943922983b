"""The ric_sim node with the iiwa (probe, disturbance) and the Panda (fingers held): what
it publishes and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter

import ric_msgs_py as contract
from ric_msgs_py import robot
from ric_msgs_py.params import ParameterConfigError
from ric_sim.node import SimNode

IIWA = {
    "urdf_path": "pybullet_data/kuka_iiwa/model.urdf",
    "ee_link": robot.PROBE_LINK,
    "probe__parent_link": "lbr_iiwa_link_7",
    "friction": 0.5,
    "environment": "free",
    "initial_joint_angles_deg": [10.0, 40.0, 0.0, -70.0, 0.0, 50.0, 0.0],
}
PANDA = {
    "urdf_path": "pybullet_data/franka_panda/panda.urdf",
    "ee_link": "panda_hand",
    "environment": "free",
    "drive_gravity_compensation": True,
    "initial_joint_angles_deg": [0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0],
}


def listen(h, topic):
    got = []
    h.probe.create_subscription(WrenchStamped, topic, got.append, contract.RECORD_QOS)
    return got


def test_the_iiwa_publishes_its_joints_the_probes_wrench_and_the_disturbance(sim):
    h = sim(
        mode="lockstep",
        **IIWA,
        disturbance__link="lbr_iiwa_link_4",
        disturbance__force=[0.0, 20.0, 0.0],
        disturbance__start_s=0.002,
        disturbance__duration_s=0.002,
    )
    wrenches = listen(h, contract.WRENCH)
    pushes = listen(h, "/ric_sim/disturbance")
    h.wait_matched()
    assert h.spin_until(lambda: h.states and wrenches and pushes)
    assert h.arm == [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    assert list(h.states[-1].name) == h.arm  # free: no crank joint
    g = h.sim.world.gravity_torque()
    for _ in range(6):
        h.step_and_wait(g.tolist())
    assert h.spin_until(lambda: len(pushes) >= 7 and len(wrenches) >= 7)
    w = wrenches[-1]
    assert w.header.frame_id == robot.PROBE_LINK
    f = np.array([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z])
    assert np.linalg.norm(f) == pytest.approx(0.1 * 9.81, rel=1e-3)  # the probe's weight
    by_stamp = {contract.stamp_to_ns(p.header.stamp): p.wrench.force.y for p in pushes}
    assert all(p.header.frame_id == contract.WORLD_FRAME for p in pushes)
    step = h.sim.step_ns
    assert [by_stamp[k * step] for k in range(7)] == [0.0, 0.0, 20.0, 20.0, 0.0, 0.0, 0.0]


def test_without_a_disturbance_the_topic_stays_quiet(sim):
    h = sim(mode="lockstep", **IIWA)
    pushes = listen(h, "/ric_sim/disturbance")
    h.wait_matched()
    assert h.spin_until(lambda: h.states)
    h.step_and_wait(h.sim.world.gravity_torque().tolist())
    h.spin_for(0.1)
    assert pushes == []


def test_the_panda_lists_its_arm_then_its_held_fingers_and_its_drives_hold_it(sim):
    h = sim(mode="lockstep", **PANDA)
    h.wait_matched()
    assert h.spin_until(lambda: h.states)
    assert h.arm == [f"panda_joint{i}" for i in range(1, 8)]
    for _ in range(5):
        h.step_and_wait([0.0] * 7)
    s = h.states[-1]
    assert list(s.name) == h.arm + ["panda_finger_joint1", "panda_finger_joint2"]
    np.testing.assert_allclose(
        s.position[:7], np.deg2rad(PANDA["initial_joint_angles_deg"]), atol=1e-6
    )
    np.testing.assert_allclose(s.position[7:], 0.0, atol=1e-6)
    assert list(h.sim.get_parameter("effort_limits").value) == [87.0] * 4 + [12.0] * 3


@pytest.mark.parametrize(
    "name,value,words",
    [
        ("initial_joint_angles_deg", [0.0] * 4, "need 7 finite joint angles"),
        ("effort_limits", [10.0] * 4, "need 7 positive values"),
        ("controlled_joints", ["panda_joint1", "wrist"], "'wrist' is no movable joint"),
        ("probe.parent_link", "tool", "'tool' is no link"),
        ("ee_link", "tip", "no link named 'tip'"),
        ("disturbance.link", "elbow", "no movable link 'elbow'"),
        ("environment", "table", "must be one of"),
    ],
)
def test_a_parameter_that_does_not_fit_the_arm_is_refused_naming_it(
    ros_context, name, value, words
):
    params = {k.replace("__", "."): v for k, v in PANDA.items()}
    params[name] = value
    with pytest.raises(ParameterConfigError) as exc:
        SimNode(
            context=ros_context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
    assert exc.value.name == name
    assert words in exc.value.reason
