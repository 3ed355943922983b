"""The simulator's world for any serial arm: pybullet's M(q) and h(q, dq) of the controlled
joints against Pinocchio's from the same URDF text (the planar arm, the KUKA iiwa with a
probe, the Franka Panda with its fingers held), limits from the URDF, held joints."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ric_msgs_py import robot
from ric_sim.world import ArmWorld, WorldConfig

IIWA = "pybullet_data/kuka_iiwa/model.urdf"
PANDA = "pybullet_data/franka_panda/panda.urdf"
PROBE = robot.Probe("lbr_iiwa_link_7", (0.01, -0.02, 0.06), 0.02, 0.4)
ARMS = {
    # name: (urdf_path, probe, ee_link)
    "planar": ("", None, "ee"),
    "iiwa_probe": (IIWA, PROBE, robot.PROBE_LINK),
    "panda": (PANDA, None, "panda_hand"),
}


def make_world(name: str, joints=(), **kwargs) -> ArmWorld:
    path, probe, ee = ARMS[name]
    text = robot.urdf_text(path, probe)
    joints = robot.controlled_joints(text, list(joints))
    kwargs.setdefault("q0", tuple(np.zeros(len(joints))))
    kwargs.setdefault("environment", "free")
    kwargs.setdefault("friction", 0.5)  # 10 (the planar arm's) is unstable for the iiwa's wrist
    kwargs.setdefault("ft_joint", robot.PROBE_JOINT if probe else "")
    return ArmWorld(
        WorldConfig(
            robot.resolve_urdf_path(path),
            urdf_text=text,
            controlled_joints=joints,
            ee_link=ee,
            **kwargs,
        )
    )


def pinocchio_model(world: ArmWorld):
    """Pinocchio's model of the world's URDF text, the held joints locked at the world's
    held values (the controller's model, built independently here)."""
    full = pin.buildModelFromXML(world.config.urdf_text)
    if not world.held_names:
        return full
    q_ref = pin.neutral(full)
    for name, value in zip(world.held_names, world.held_q):
        q_ref[full.joints[full.getJointId(name)].idx_q] = value
    return pin.buildReducedModel(full, [full.getJointId(n) for n in world.held_names], q_ref)


# the iiwa driven in another order, its third joint held at 0
REORDERED = tuple(f"lbr_iiwa_joint_{i}" for i in (7, 6, 5, 4, 2, 1))


@pytest.fixture(params=list(ARMS) + ["iiwa_reordered"])
def arm(request):
    if request.param == "iiwa_reordered":
        w = make_world("iiwa_probe", joints=REORDERED, q0=tuple(np.zeros(6)))
        assert w.held_names == ["lbr_iiwa_joint_3"] and w.joint_names == list(REORDERED)
    else:
        w = make_world(request.param)
    yield w
    w.close()


def test_the_arms_joints_are_the_urdfs(arm):
    model = pinocchio_model(arm)
    assert sorted(model.names[j] for j in range(1, model.njoints)) == sorted(arm.joint_names)
    ids = [model.getJointId(n) - 1 for n in arm.joint_names]
    if "panda_joint1" in arm.joint_names:
        assert arm.m == 7 and arm.held_names == ["panda_finger_joint1", "panda_finger_joint2"]
        assert arm.held_q == [0.0, 0.0]  # 0 is inside the fingers' limits [0, 0.04]
    np.testing.assert_array_equal(arm.effort_limits, model.effortLimit[ids])
    np.testing.assert_array_equal(arm.joint_limits[:, 0], model.lowerPositionLimit[ids])
    np.testing.assert_array_equal(arm.joint_limits[:, 1], model.upperPositionLimit[ids])


def test_pybullet_and_pinocchio_agree_on_M_and_h(arm):
    """M(q) and h(q, dq) = C(q, dq) dq + g(q) of the controlled joints, at random postures
    within the limits and random velocities (held joints at their values, at rest)."""
    model = pinocchio_model(arm)
    data = model.createData()
    c, idx = arm.client, arm._dof_of
    rng = np.random.default_rng(16)
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    for _ in range(5):
        q = rng.uniform(lo, hi)
        dq = rng.normal(0.0, 1.0, arm.m)
        q_all = arm.all_positions(q)
        dq_all = [0.0] * len(q_all)
        for i, v in zip(idx, dq):
            dq_all[i] = float(v)
        M_bullet = np.array(c.calculateMassMatrix(arm.arm, q_all))[np.ix_(idx, idx)]
        h_bullet = np.array(c.calculateInverseDynamics(arm.arm, q_all, dq_all, [0.0] * len(q_all)))[
            idx
        ]
        # Pinocchio's joints in the URDF's order, the world's in its controlled order
        order = [model.getJointId(n) - 1 for n in arm.joint_names]
        q_pin, dq_pin = np.zeros(arm.m), np.zeros(arm.m)
        q_pin[order], dq_pin[order] = q, dq
        M = pin.crba(model, data, q_pin)
        M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(order, order)]
        h = pin.rnea(model, data, q_pin, dq_pin, np.zeros(arm.m))[order]
        np.testing.assert_allclose(M_bullet, M, rtol=1e-9, atol=1e-9 * np.abs(M).max())
        np.testing.assert_allclose(h_bullet, h, rtol=1e-9, atol=1e-9 * np.abs(h).max())


def test_the_world_knows_a_friction_the_explicit_step_cannot_take():
    """The planar arm's 10 Nms/rad at 1 ms makes the iiwa's light wrist blow up (the
    velocity grows by |1 − dt b / M| > 1 each step); the node warns of it."""
    w = make_world("iiwa_probe", friction=10.0)
    try:
        assert w.friction_step_factor > 2.0
        s = w.step(np.zeros(7))
        for _ in range(100):
            s = w.step(w.gravity_torque())
        assert np.abs(s.dq).max() > 1.0  # round-off grown to a fling
    finally:
        w.close()
    for friction, time_step in ((0.5, 1e-3), (10.0, 1e-4)):
        w = make_world("iiwa_probe", friction=friction, time_step=time_step)
        assert w.friction_step_factor < 1.0
        w.close()


def test_the_held_joints_stay_at_their_values_while_the_arm_swings():
    """The Panda falling under gravity (zero torque) for half a second: its fingers, held
    by position motors at 0, do not open (free, they would slide along the swinging hand)."""
    w = make_world("panda", q0=tuple(np.deg2rad([0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0])))
    try:
        for _ in range(500):
            s = w.step(np.zeros(7))
        assert np.abs(s.q - w.q0).max() > 0.3  # it swung
        np.testing.assert_allclose(s.held_q, 0.0, atol=1e-4)
    finally:
        w.close()
