"""RobotModel.link_placement (the frame a sensor reports its wrench in) against pybullet's
own forward kinematics of the same URDF, for every link, on the planar arm and on a 3-D
arm (KUKA iiwa)."""

import numpy as np
import pybullet
import pytest
from conftest import PLANAR_URDF
from helpers import IIWA_EE, IIWA_URDF, BulletArm

from ric_controller.model import RobotModel


@pytest.fixture(params=[(str(PLANAR_URDF), "ee"), (IIWA_URDF, IIWA_EE)], ids=["planar", "iiwa"])
def arm(request):
    """(the model of one arm, the same URDF in a pybullet client of its own), the client
    closed after the test."""
    urdf, ee = request.param
    bullet = BulletArm(urdf)
    try:
        yield RobotModel(urdf, ee), bullet
    finally:
        bullet.close()


def random_poses(model, bullet, seed, n):
    """``n`` joint positions q (m,) drawn uniformly in [-2.5, 2.5] rad, each set in
    ``bullet`` (at rest) before it is yielded."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(-2.5, 2.5, model.m)
        for j, qj in zip(bullet.joints, q):
            bullet.client.resetJointState(bullet.body, j, float(qj), 0.0)
        yield q


def test_every_link_placement_matches_pybullet(arm):
    model, bullet = arm
    c = bullet.client
    links = {
        c.getJointInfo(bullet.body, j)[12].decode(): j for j in range(c.getNumJoints(bullet.body))
    }
    base = c.getBodyInfo(bullet.body)[0].decode()
    assert model.link_names == {*links, base}
    for q in random_poses(model, bullet, seed=7, n=10):
        for name, index in links.items():
            state = c.getLinkState(bullet.body, index, computeForwardKinematics=True)
            R_ref = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            R, p = model.link_placement(q, name)
            # pybullet's link states are single precision: errors of a few 1e-8
            np.testing.assert_allclose(R, R_ref, atol=1e-6, err_msg=name)
            np.testing.assert_allclose(p, state[4], atol=1e-6, err_msg=name)
        R, p = model.link_placement(q, base)
        np.testing.assert_allclose(R, np.eye(3), atol=1e-12)


def test_an_unknown_link_is_a_key_error():
    model = RobotModel(str(PLANAR_URDF), "ee")
    with pytest.raises(KeyError):
        model.link_placement(np.zeros(4), "joint1")  # a joint, not a link


def test_joint_origins_are_pybullets_child_link_origins(arm):
    # a URDF joint's frame is its child link's frame: pybullet's link state gives its origin
    model, bullet = arm
    c = bullet.client
    child = {c.getJointInfo(bullet.body, j)[1].decode(): j for j in bullet.joints}
    for q in random_poses(model, bullet, seed=11, n=5):
        origins = model.joint_origins(q)
        assert origins.shape == (model.m, 3)
        for k, name in enumerate(model.joint_names):
            state = c.getLinkState(bullet.body, child[name], computeForwardKinematics=True)
            np.testing.assert_allclose(origins[k], state[4], atol=1e-6, err_msg=name)
