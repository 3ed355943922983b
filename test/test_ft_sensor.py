"""Tool gravity and tare of an F/T reading, against a static balance computed by hand and
against pybullet's own joint force/torque sensor."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from ric_controller.ft_sensor import ERR_EMPTY, GRAVITY, Tare, tool_wrench


def test_tool_weight_in_the_sensor_frame_by_hand():
    # sensor upside down (z down): the flange holds the tool up, i.e. toward the world's
    # +z, which is the sensor's -z; the torque from the offset centre of mass
    R = np.diag([1.0, -1.0, -1.0])
    w = tool_wrench(2.0, [0.1, 0.0, 0.05], R)
    np.testing.assert_allclose(w[:3], [0.0, 0.0, -2.0 * 9.81], atol=1e-12)
    np.testing.assert_allclose(w[3:], np.cross([0.1, 0.0, 0.05], [0.0, 0.0, -19.62]), atol=1e-12)
    # any orientation: the force has the weight's size and points against g (up)
    for _ in range(10):
        R = pin.exp3(np.random.default_rng().normal(size=3))
        f = tool_wrench(1.5, [0.0, 0.0, 0.0], R)[:3]
        np.testing.assert_allclose(R @ f, -1.5 * GRAVITY, atol=1e-12)
    with pytest.raises(ValueError, match="tool mass"):
        tool_wrench(-1.0, [0, 0, 0], np.eye(3))


def test_tool_weight_matches_pybulletss_force_torque_sensor():
    """A tool block hanging from a fixed joint with a force/torque sensor, the base tilted: at
    rest pybullet's sensor reads the force the parent exerts on the child (holding it up),
    in the child's frame: the convention of /ft_sensor/wrench, and tool_wrench's. Forces
    only: pybullet's link frame is the link's centre of mass, so its moment is taken about
    that point, not about the sensor."""
    c = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        c.setGravity(*GRAVITY)
        mass, com = 1.3, np.array([0.02, -0.01, 0.08])
        base = c.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            basePosition=[0, 0, 1],
            baseOrientation=c.getQuaternionFromEuler([0.4, -0.3, 0.2]),
            linkMasses=[mass],
            linkCollisionShapeIndices=[-1],
            linkVisualShapeIndices=[-1],
            linkPositions=[[0, 0, 0]],
            linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[com.tolist()],
            linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0],
            linkJointTypes=[pybullet.JOINT_FIXED],
            linkJointAxis=[[0, 0, 1]],
        )
        c.enableJointForceTorqueSensor(base, 0, True)
        for _ in range(20):
            c.stepSimulation()
        reading = np.array(c.getJointState(base, 0)[2])
        quat = c.getLinkState(base, 0, computeForwardKinematics=True)[5]
        R = np.array(c.getMatrixFromQuaternion(quat)).reshape(3, 3)
        np.testing.assert_allclose(reading[:3], tool_wrench(mass, com, R)[:3], atol=1e-6)
        assert np.linalg.norm(reading[:3]) == pytest.approx(mass * 9.81, rel=1e-9)
    finally:
        c.disconnect()


def test_tare_removes_the_offset_and_refuses_a_moving_or_loaded_arm():
    rng = np.random.default_rng(4)
    bias = np.array([1.0, -2.0, 0.5, 0.05, 0.0, -0.02])
    tool = tool_wrench(0.5, [0, 0, 0.05], np.eye(3))
    tare = Tare(max_joint_speed=0.01, max_force=5.0)
    tare.begin()
    for _ in range(200):
        assert tare.add(tool + bias + rng.normal(scale=0.01, size=6), np.zeros(7), tool) is None
    np.testing.assert_allclose(tare.finish(), bias, atol=0.005)
    contact = np.array([3.0, 0.0, -1.0, 0.0, 0.1, 0.0])
    np.testing.assert_allclose(tare.apply(tool + bias + contact, tool), contact, atol=0.005)
    tare.begin()
    reason = tare.add(tool + bias, np.full(7, 0.2), tool)
    assert "moving" in reason and not tare.collecting
    tare.begin()
    reason = tare.add(tool + bias + [30.0, 0, 0, 0, 0, 0], np.zeros(7), tool)
    assert "contact" in reason and not tare.collecting
    np.testing.assert_allclose(tare.offset, bias, atol=0.005)  # the old offset is kept
    tare.begin()
    with pytest.raises(ValueError, match=ERR_EMPTY):
        tare.finish()
