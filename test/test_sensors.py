"""The world's sensors (ric_sim.sensors), each on a body of its own in a bare pybullet
client: the joint states against pybullet's per-joint query, the F/T joint of a hanging
tool against −m Rᵀ g with R from the URDF's rpy by hand, the closed chain's force against
the weight and the push a tied ball passes to its anchor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ric_msgs_py import robot
from ric_sim.arm import Arm
from ric_sim.bullet import GRAVITY, bullet_client, load_urdf_text, pybullet
from ric_sim.sensors import ConstraintForceSensor, ForceTorqueSensor, JointSensor
from ric_sim.world_config import ERR_CONFIG, WorldConfig

IIWA = "pybullet_data/kuka_iiwa/model.urdf"
TOOL_MASS = 0.5
TOOL_RPY = (0.3, -0.4, 0.5)
# A fixed base holding a tool by a fixed joint, turned by TOOL_RPY.
TOOL_URDF = f"""<robot name="tool">
  <link name="base"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="sensor_joint" type="fixed"><parent link="base"/><child link="tool"/>
    <origin xyz="0.1 0.2 0.3" rpy="{" ".join(map(str, TOOL_RPY))}"/></joint>
  <link name="tool"><inertial><origin xyz="0 0 0"/><mass value="{TOOL_MASS}"/>
    <inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"""


@pytest.fixture
def client():
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    c.setGravity(*GRAVITY)
    yield c
    c.disconnect()


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def test_the_joint_sensor_reads_what_pybullet_gives_joint_by_joint(client):
    """The iiwa driven in another order, its third joint held: q, dq in the driven order,
    the held joint's position, velocity and motor force, each as getJointState gives it."""
    order = tuple(f"lbr_iiwa_joint_{i}" for i in (7, 6, 5, 4, 2, 1))
    arm = Arm(
        client,
        WorldConfig(
            robot.resolve_urdf_path(IIWA),
            urdf_text=robot.urdf_text(IIWA),
            controlled_joints=order,
            ee_link="lbr_iiwa_link_7",
            q0=(0.0,) * 6,
        ),
    )
    sensor = JointSensor(client._client, arm.body, arm.joints, arm.held)
    rng = np.random.default_rng(5)
    for j in arm.joints + arm.held:
        client.resetJointState(arm.body, j, rng.uniform(-1, 1), rng.uniform(-2, 2))
    client.stepSimulation()
    q, dq = sensor.read()
    by_name = {client.getJointInfo(arm.body, j)[1].decode(): j for j in range(7)}
    for i, name in enumerate(order):
        state = client.getJointState(arm.body, by_name[name])
        assert (q[i], dq[i]) == state[:2], name
    np.testing.assert_array_equal(sensor.velocities(), dq)
    held = client.getJointState(arm.body, by_name["lbr_iiwa_joint_3"])
    assert sensor.read_held() == ([held[0]], [held[1]], [held[3]])
    assert held[3] != 0.0  # the hold's motor works against the swing


def test_the_ft_sensor_of_a_hanging_tool_reads_minus_m_RT_g(client):
    """Before a step the reading is computed, after steps it is pybullet's reaction: both
    −m Rᵀ g in the tool's frame (R by hand from the URDF's rpy), no torque about its
    centre of mass."""
    body = load_urdf_text(client, TOOL_URDF, "ric-test-", useFixedBase=True)
    sensor = ForceTorqueSensor(client, body, "sensor_joint")
    assert sensor.frame == "tool" and sensor.mass == TOOL_MASS
    expected = -TOOL_MASS * rpy_matrix(*TOOL_RPY).T @ np.array(GRAVITY)
    force, torque = sensor.read(0)
    np.testing.assert_allclose(force, expected, atol=1e-9)
    np.testing.assert_array_equal(torque, 0.0)
    for _ in range(3):
        client.stepSimulation()
    force, torque = sensor.read(3)
    np.testing.assert_allclose(force, expected, atol=1e-6)
    np.testing.assert_allclose(torque, 0.0, atol=1e-6)


def test_an_ft_joint_the_urdf_lacks_is_refused_naming_it(client):
    body = load_urdf_text(client, TOOL_URDF, "ric-test-", useFixedBase=True)
    with pytest.raises(ValueError) as exc:
        ForceTorqueSensor(client, body, "wrist_joint")
    assert str(exc.value) == ERR_CONFIG.format(
        name="ft_joint", reason="the URDF has no joint 'wrist_joint'"
    )


def test_the_constraint_force_is_what_a_tied_ball_passes_to_its_anchor(client):
    """A 0.7 kg ball tied at its centre to a fixed point, pushed sideways by F: it passes
    its weight and F to the anchor (parent: the ball, child: the world); nothing before
    the first step."""
    mass, push = 0.7, np.array([2.0, -1.0, 0.0])
    shape = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=0.05)
    ball = client.createMultiBody(
        baseMass=mass, baseCollisionShapeIndex=shape, basePosition=[0, 0, 1]
    )
    tie = client.createConstraint(
        ball, -1, -1, -1, pybullet.JOINT_POINT2POINT, [0, 0, 0], [0, 0, 0], [0, 0, 1]
    )
    sensor = ConstraintForceSensor(client._client, tie)
    np.testing.assert_array_equal(sensor.read(), 0.0)
    for _ in range(20):
        client.applyExternalForce(ball, -1, push.tolist(), [0, 0, 1], pybullet.WORLD_FRAME)
        client.stepSimulation()
    np.testing.assert_allclose(sensor.read(), mass * np.array(GRAVITY) + push, atol=1e-6)
    np.testing.assert_allclose(client.getBasePositionAndOrientation(ball)[0], [0, 0, 1], atol=1e-6)
