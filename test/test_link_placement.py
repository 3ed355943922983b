"""RobotModel.link_placement (the frame a sensor reports its wrench in) against pybullet's
own forward kinematics of the same URDF, for every link, on the planar arm and on a 3-D
arm (KUKA iiwa)."""

import numpy as np
import pybullet
import pytest
from conftest import PLANAR_URDF
from helpers import IIWA_EE, IIWA_URDF, BulletArm

from ric_controller.model import RobotModel


@pytest.mark.parametrize("urdf,ee", [(str(PLANAR_URDF), "ee"), (IIWA_URDF, IIWA_EE)])
def test_every_link_placement_matches_pybullet(urdf, ee):
    model = RobotModel(urdf, ee)
    arm = BulletArm(urdf)
    c = arm.client
    try:
        links = {
            c.getJointInfo(arm.body, j)[12].decode(): j for j in range(c.getNumJoints(arm.body))
        }
        base = c.getBodyInfo(arm.body)[0].decode()
        assert model.link_names == {*links, base}
        rng = np.random.default_rng(7)
        for _ in range(10):
            q = rng.uniform(-2.5, 2.5, model.m)
            for j, qj in zip(arm.joints, q):
                c.resetJointState(arm.body, j, float(qj), 0.0)
            for name, index in links.items():
                state = c.getLinkState(arm.body, index, computeForwardKinematics=True)
                R_ref = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                R, p = model.link_placement(q, name)
                # pybullet's link states are single precision: errors of a few 1e-8
                np.testing.assert_allclose(R, R_ref, atol=1e-6, err_msg=name)
                np.testing.assert_allclose(p, state[4], atol=1e-6, err_msg=name)
            R, p = model.link_placement(q, base)
            np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    finally:
        arm.close()


def test_an_unknown_link_is_a_key_error():
    model = RobotModel(str(PLANAR_URDF), "ee")
    with pytest.raises(KeyError):
        model.link_placement(np.zeros(4), "joint1")  # a joint, not a link


@pytest.mark.parametrize("urdf,ee", [(str(PLANAR_URDF), "ee"), (IIWA_URDF, IIWA_EE)])
def test_joint_origins_are_pybullets_child_link_origins(urdf, ee):
    # a URDF joint's frame is its child link's frame: pybullet's link state gives its origin
    model = RobotModel(urdf, ee)
    arm = BulletArm(urdf)
    c = arm.client
    try:
        child = {c.getJointInfo(arm.body, j)[1].decode(): j for j in arm.joints}
        rng = np.random.default_rng(11)
        for _ in range(5):
            q = rng.uniform(-2.5, 2.5, model.m)
            for j, qj in zip(arm.joints, q):
                c.resetJointState(arm.body, j, float(qj), 0.0)
            origins = model.joint_origins(q)
            assert origins.shape == (model.m, 3)
            for k, name in enumerate(model.joint_names):
                state = c.getLinkState(arm.body, child[name], computeForwardKinematics=True)
                np.testing.assert_allclose(origins[k], state[4], atol=1e-6, err_msg=name)
    finally:
        arm.close()
