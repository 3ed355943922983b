"""The tf2 transforms of the arm and the crank: chained like a tf2 buffer chains them,
they put the end-effector where the controller's model does and the crank handle where
the simulator does."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PLANAR_URDF

from ric_bringup.record.transforms import HANDLE_FRAME, TransformTree, compose, tf_message_cdr
from ric_controller.model import RobotModel
from ric_sim.world import CrankWorld, WorldConfig

Q0 = np.deg2rad([90.0, 30.0, -110.0, -40.0])


@pytest.fixture(scope="module")
def world():
    w = CrankWorld(WorldConfig(urdf_path=str(PLANAR_URDF), q0=tuple(Q0)))
    yield w
    w.close()


def test_fixed_joints_are_static_and_revolute_joints_move():
    tree = TransformTree(PLANAR_URDF)
    static = {(t.parent, t.child) for t in tree.static()}
    moving = {(t.parent, t.child) for t in tree.moving(Q0)}
    assert static == {("world", "base_link"), ("link4", "ee")}
    assert moving == {
        ("base_link", "link1"),
        ("link1", "link2"),
        ("link2", "link3"),
        ("link3", "link4"),
    }


@pytest.mark.parametrize("seed", range(5))
def test_end_effector_frame_is_where_the_model_puts_it(seed):
    model = RobotModel(str(PLANAR_URDF), "ee", friction=0.0)
    tree = TransformTree(PLANAR_URDF)
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, 4)
    p, R = compose(tree.static() + tree.moving(q), "ee", "world")
    np.testing.assert_allclose(p, model.evaluate(q, np.zeros(4)).p, atol=1e-9, rtol=0)
    # a planar arm about z: the ee frame is turned by the sum of the joint angles
    a = q.sum()
    np.testing.assert_allclose(
        R, [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]], atol=1e-12
    )


def test_crank_handle_is_where_the_simulator_has_it(world):
    world.reset()
    tree = TransformTree(
        PLANAR_URDF, crank=(world.crank_centre, 0.15, float(world.ee_position()[2]))
    )
    rng = np.random.default_rng(3)
    for _ in range(4):
        for _ in range(150):  # push the arm around so the crank turns
            state = world.step(rng.uniform(-20, 20, 4))
        p, _ = compose(
            tree.static() + tree.moving(state.q, state.crank_angle), HANDLE_FRAME, "world"
        )
        handle = world.handle_position()
        # pybullet reports link positions in single precision (each value is a float32)
        assert all(float(np.float32(v)) == v for v in handle)
        np.testing.assert_allclose(p, handle, atol=float(np.finfo(np.float32).eps), rtol=0)
        # and the arm's end-effector frame is on it (the closed chain)
        p_ee, _ = compose(tree.static() + tree.moving(state.q), "ee", "world")
        np.testing.assert_allclose(p_ee, world.ee_position(), atol=1e-4)


def test_tf_message_decodes_to_the_transforms():
    from ric_bringup.record.bag import typestore

    tree = TransformTree(PLANAR_URDF)
    tfs = tree.moving(Q0)
    store = typestore()
    msg = store.deserialize_cdr(tf_message_cdr(tfs, 1_500_000_123, store), "tf2_msgs/msg/TFMessage")
    assert [t.child_frame_id for t in msg.transforms] == [t.child for t in tfs]
    for got, want in zip(msg.transforms, tfs):
        assert got.header.frame_id == want.parent
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1, 500_000_123)
        np.testing.assert_array_equal(
            [got.transform.translation.x, got.transform.translation.y, got.transform.translation.z],
            want.translation,
        )
        r = got.transform.rotation
        np.testing.assert_array_equal([r.x, r.y, r.z, r.w], want.rotation)
        assert abs(np.linalg.norm(want.rotation) - 1.0) < 1e-12


def test_any_arm_from_its_parameters_with_its_probe_and_held_fingers():
    import pinocchio as pin

    from ric_bringup.record.transforms import tree_from_params
    from ric_msgs_py import robot
    from ric_sim.node_params import SIM_PARAMS

    params = {
        "urdf_path": "pybullet_data/franka_panda/panda.urdf",
        "ee_link": "ric_probe",
        "environment": "free",
        "probe.parent_link": "panda_hand",
        "probe.offset": [0.0, 0.0, 0.1],
        "initial_joint_angles_deg": [0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0],
    }
    # every parameter of the simulator, as a run's configuration holds them
    tree = tree_from_params({**{s.name: s.default for s in SIM_PARAMS}, **params})
    assert tree.crank is None
    assert {"panda_finger_joint1", "panda_finger_joint2"} <= set(tree.joint_names)
    q = np.random.default_rng(1).uniform(-1.0, 1.0, len(tree.joint_names))
    q[-2:] = 0.02  # fingers
    p, R = compose(tree.static() + tree.moving(q), "ric_probe", "world")
    # the same text built by Pinocchio directly, the probe 0.1 m along the hand's z axis
    shared = {s.name: s.default for s in robot.SHARED_PARAMS}
    model = pin.buildModelFromXML(robot.robot_text({**shared, **params}))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    hand = data.oMf[model.getFrameId("panda_hand")]
    np.testing.assert_allclose(p, hand.translation + 0.1 * hand.rotation[:, 2], atol=1e-12)
    np.testing.assert_allclose(R, hand.rotation, atol=1e-12)
