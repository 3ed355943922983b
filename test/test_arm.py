"""The arm of the simulator's world (ric_sim.arm), built alone in a bare pybullet client:
its initial posture and end-effector taken from its robot folder when the world is given
none (every folder on disk), refused when no folder has the URDF; its positions, forward
kinematics, gravity torque and friction factor against pybullet's own queries, Pinocchio
and hand calculations."""

from __future__ import annotations

import dataclasses
import math
import shutil

import numpy as np
import pinocchio as pin
import pytest
import yaml  # type: ignore[import-untyped]
from conftest import PLANAR_URDF

from ric_msgs_py import robot
from ric_msgs_py import robot_folders as folders
from ric_sim import arm as arm_module
from ric_sim.arm import Arm
from ric_sim.bullet import GRAVITY, bullet_client, pybullet
from ric_sim.world_config import ERR_CONFIG, WorldConfig

# The paper's arm (Table 1): its four link lengths [m], base to end-effector.
PLANAR_LENGTHS = (0.28, 0.28, 0.28, 0.25)
PANDA = "pybullet_data/franka_panda/panda.urdf"
IIWA = "pybullet_data/kuka_iiwa/model.urdf"


@pytest.fixture
def client():
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    c.setGravity(*GRAVITY)  # as the world's
    yield c
    c.disconnect()


def joint_table(c, body) -> dict:
    """{joint name: (index, child link name)} from pybullet's joint info."""
    out = {}
    for j in range(c.getNumJoints(body)):
        info = c.getJointInfo(body, j)
        out[info[1].decode()] = (j, info[12].decode())
    return out


def _usable(name: str) -> bool:
    try:
        folders.load_robot(name).urdf_file()
    except ValueError:
        return False
    return True


@pytest.mark.parametrize("name", folders.robot_names())
def test_an_arm_given_no_posture_starts_at_its_robot_folders(client, name):
    """The posture (posture_deg, by joint name) and the tip of the folder, read back joint
    by joint from pybullet by name; its per-joint friction where it gives one (else the
    world must be given a friction)."""
    if not _usable(name):
        pytest.skip(f"the URDF of {name} is not installed here")
    folder = folders.load_robot(name)
    text = robot.urdf_text(name)
    joints = robot.controlled_joints(text, list(folder.controlled_joints))
    cfg = WorldConfig(folder.urdf_file(), urdf_text=text, controlled_joints=joints)
    yaml_joints = yaml.safe_load((folder.folder / folders.ROBOT_FILE).read_text()).get("joints")
    if yaml_joints:
        arm = Arm(client, cfg)
        np.testing.assert_array_equal(arm.friction, [yaml_joints[j]["friction"] for j in joints])
    else:
        with pytest.raises(ValueError) as exc:
            Arm(client, cfg)
        assert str(exc.value) == ERR_CONFIG.format(
            name="friction",
            reason=f"none given, and robot {name!r} gives none for {joints[0]}"
            + "".join(f", {j}" for j in joints[1:]),
        )
        arm = Arm(client, dataclasses.replace(cfg, friction=0.0))
    table = joint_table(client, arm.body)
    for joint in joints:
        q = client.getJointState(arm.body, table[joint][0])[0]
        assert q == math.radians(folder.posture_deg[joint]), joint
    assert arm.ee_link == folder.tip
    assert {link: j for j, link in table.values()}[folder.tip] == arm.ee_index


def test_the_paper_arm_starts_at_the_papers_posture_from_its_folder(client):
    """and with the paper's friction, 10 Nms/rad at every joint"""
    arm = Arm(client, WorldConfig(str(PLANAR_URDF)))
    np.testing.assert_array_equal(arm.friction, [10.0] * 4)
    # bit for bit the angles WorldConfig's default was before the posture left it
    np.testing.assert_array_equal(arm.q0, np.deg2rad([90.0, 30.0, -110.0, -40.0]))
    assert arm.ee_link == "ee"


def test_a_urdf_of_no_robot_folder_needs_its_tip_friction_and_posture(client, tmp_path):
    path = str(tmp_path / "copy.urdf")
    shutil.copy(PLANAR_URDF, path)
    with pytest.raises(ValueError) as exc:
        Arm(client, WorldConfig(path))
    assert str(exc.value).startswith("world parameter ee_link: none given, and no robot folder")
    with pytest.raises(ValueError) as exc:
        Arm(client, WorldConfig(path, ee_link="ee"))
    assert str(exc.value).startswith("world parameter friction: none given, and no robot folder")
    with pytest.raises(ValueError) as exc:
        Arm(client, WorldConfig(path, ee_link="ee", friction=10.0))
    assert str(exc.value).startswith("world parameter q0: none given, and no robot folder")
    arm = Arm(client, WorldConfig(path, q0=(0.1, 0.2, 0.3, 0.4), ee_link="ee", friction=10.0))
    np.testing.assert_array_equal(arm.q0, [0.1, 0.2, 0.3, 0.4])


def test_a_folder_posture_that_lacks_a_joint_is_refused_naming_it(client, tmp_path, monkeypatch):
    (tmp_path / "short").mkdir()
    shutil.copy(PLANAR_URDF, tmp_path / "short" / "arm.urdf")
    (tmp_path / "short" / folders.ROBOT_FILE).write_text(
        "urdf: arm.urdf\ndescription: d\nframes: {base: base_link, tip: ee}\n"
        "source: {package: this project}\nlicence: {name: x}\n"
        "posture_deg: {joint1: 0.0, joint2: 0.0, joint3: 0.0}\n"
    )
    load = folders.load_robot
    monkeypatch.setattr(arm_module.robot_folders, "robot_names", lambda: ("short",))
    monkeypatch.setattr(arm_module.robot_folders, "load_robot", lambda n: load(n, tmp_path))
    with pytest.raises(ValueError) as exc:
        Arm(client, WorldConfig(str(tmp_path / "short" / "arm.urdf"), friction=0.0))
    assert str(exc.value) == ERR_CONFIG.format(
        name="q0", reason="none given, and robot 'short''s posture_deg lacks joint4"
    )


def test_the_planar_arms_end_effector_is_its_forward_kinematics_by_hand(client):
    arm = Arm(client, WorldConfig(str(PLANAR_URDF)))
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 4)
        for j, v in zip(arm.joints, q):
            client.resetJointState(arm.body, j, float(v), 0.0)
        angles = np.cumsum(q)
        p = sum(
            length * np.array([math.cos(a), math.sin(a), 0.0])
            for length, a in zip(PLANAR_LENGTHS, angles)
        )
        np.testing.assert_allclose(arm.ee_position(), p, atol=1e-12)
    arm.reset()
    for j, v in zip(arm.joints, arm.q0):
        assert client.getJointState(arm.body, j)[:2] == (v, 0.0)


def test_the_held_fingers_are_where_they_are_held_in_every_position_list(client):
    """The Panda's fingers held at 10 and 20 mm: pybullet puts them there, and every
    movable joint's position list (pybullet's order, by name) carries them."""
    text = robot.urdf_text(PANDA)
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    held = (("panda_finger_joint1", 0.01), ("panda_finger_joint2", 0.02))
    q0 = np.deg2rad([0.0, -15.0, 0.0, -120.0, 0.0, 105.0, 45.0])
    arm = Arm(
        client,
        WorldConfig(
            robot.resolve_urdf_path(PANDA),
            urdf_text=text,
            controlled_joints=tuple(joints),
            held_positions=held,
            q0=tuple(q0),
            friction=1.0,
        ),
    )
    table = joint_table(client, arm.body)
    for name, value in held:
        assert client.getJointState(arm.body, table[name][0])[0] == value
    movable = [
        n
        for n, (j, _) in sorted(table.items(), key=lambda kv: kv[1][0])
        if client.getJointInfo(arm.body, j)[2] != pybullet.JOINT_FIXED
    ]
    q = np.arange(1.0, 8.0) / 10
    expected = {**dict(zip(joints, q)), **dict(held)}
    assert arm.all_positions(q) == [expected[n] for n in movable]
    assert arm.held_names == ["panda_finger_joint1", "panda_finger_joint2"]


def test_gravity_torque_and_friction_factor_match_pinocchio(client):
    """g(q) against Pinocchio's generalized gravity; dt λ_max(M⁻¹ B) with Pinocchio's M."""
    text = robot.urdf_text(IIWA)
    q0 = np.deg2rad([10.0, 40.0, 0.0, -70.0, 0.0, 50.0, 0.0])
    arm = Arm(
        client,
        WorldConfig(
            robot.resolve_urdf_path(IIWA),
            urdf_text=text,
            ee_link="lbr_iiwa_link_7",
            q0=tuple(q0),
            friction=10.0,
            time_step=0.001,
        ),
    )
    model = pin.buildModelFromXML(text)
    data = model.createData()
    g = pin.computeGeneralizedGravity(model, data, q0)
    np.testing.assert_allclose(arm.gravity_torque(), g, rtol=1e-9, atol=1e-9)
    M = pin.crba(model, data, q0)
    M = np.triu(M) + np.triu(M, 1).T
    expected = 0.001 * np.linalg.eigvals(np.linalg.solve(M, 10.0 * np.eye(7))).real.max()
    assert arm.friction_step_factor == pytest.approx(expected, rel=1e-9)


def test_the_drive_applies_the_command_minus_the_friction(client):
    """One physics step from (q, dq) with the command τ: pybullet's acceleration is
    Pinocchio's forward dynamics of τ − b dq (the planar arm: no gravity torque)."""
    q = np.deg2rad([80.0, 20.0, -100.0, -30.0])
    dq = np.array([0.5, -1.0, 0.8, 2.0])
    tau = np.array([3.0, -1.0, 0.5, 0.2])
    arm = Arm(client, WorldConfig(str(PLANAR_URDF), q0=tuple(q), friction=10.0))
    client.setTimeStep(0.001)
    for j, qi, dqi in zip(arm.joints, q, dq):
        client.resetJointState(arm.body, j, float(qi), float(dqi))
    arm.drive(tau, dq)
    client.stepSimulation()
    dq1 = np.array([s[1] for s in client.getJointStates(arm.body, arm.joints)])
    model = pin.buildModelFromUrdf(str(PLANAR_URDF))
    ddq = pin.aba(model, model.createData(), q, dq, tau - 10.0 * dq)
    np.testing.assert_allclose((dq1 - dq) / 0.001, ddq, rtol=1e-6, atol=1e-6)


def test_clamp_keeps_each_torque_within_its_limit(client):
    arm = Arm(client, WorldConfig(str(PLANAR_URDF), effort_limits=(10.0, 20.0, 30.0, 40.0)))
    got = arm.clamp(np.array([50.0, -50.0, 5.0, -40.0]))
    np.testing.assert_array_equal(got, [10.0, -20.0, 5.0, -40.0])


def test_a_world_of_the_paper_arm_given_nothing_is_built_as_the_paper_says():
    """The folders supply the paper's posture, friction (10 Nms/rad) and crank (radius
    0.15 m; inertia 0.001 kg m², the crank URDF's), and the world's config says so."""
    from ric_sim.world import ArmWorld

    w = ArmWorld(WorldConfig(str(PLANAR_URDF)))
    try:
        cfg = w.config
        assert cfg.q0 == tuple(np.deg2rad([90.0, 30.0, -110.0, -40.0]).tolist())
        assert (cfg.ee_link, cfg.friction) == ("ee", (10.0,) * 4)
        assert (cfg.crank_radius, cfg.crank_inertia) == (0.15, 0.001)
        np.testing.assert_array_equal(w.state().q, cfg.q0)
    finally:
        w.close()


def test_the_worlds_limits_friction_and_posture_are_the_arms_read_and_set():
    """What a study changes on the world (ric_bringup.analysis.margin lifts the limits) is what the
    arm clamps with, brakes with and resets to."""
    from ric_sim.world import ArmWorld

    w = ArmWorld(WorldConfig(str(PLANAR_URDF), with_crank=False))
    try:
        w.effort_limits = np.full(4, 1e3)
        assert w.step(np.array([500.0, -500.0, 0.0, 0.0])).tau.tolist() == [500.0, -500.0, 0, 0]
        w.q0 = np.zeros(4)
        np.testing.assert_array_equal(w.reset().q, 0.0)
        w.friction = np.zeros(4)
        assert w.robot.friction is w.friction and w.robot.q0 is w.q0
    finally:
        w.close()
