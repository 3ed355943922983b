"""Arms as their description packages ship them (issue 26): the URDFs of the PyPI package
example-robot-data, loaded as ROS loads them and run by both nodes' cores.

- ``package://`` meshes found through the ament index of the package's install prefix
  (AMENT_PREFIX_PATH), ROS_PACKAGE_PATH, the URDF's own folders and Python's cmeel prefix;
  a mesh found nowhere refused by name, ``ric run`` exiting 2;
- kinova (6 joints, three continuous, DAE meshes), xarm7 (links without ``<inertial>``),
  panda (a mimic finger), baxter (a two-armed tree, mimic fingers): the simulator's and
  the controller's mass matrices agree on the controlled joints, a link without inertia
  weighs nothing in either;
- baxter's left arm draws iiwa_circle's circle under ``consistent`` in-process while the
  simulator holds the right arm, the head and the grippers where the controller's model
  locks them (``held_joint_excursion_deg``);
- the set-up refused or warned before anything runs: a posture outside the limits, ``ric``
  on a non-redundant pose task, a posture at a singularity.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ric_bringup.analysis.run_metrics import run
from ric_bringup.errors import SetupRefused
from ric_bringup.running.inproc import build, check_setup
from ric_msgs_py import robot, urdf_files

PKG = "example-robot-data"


def _prefix() -> Path | None:
    try:
        dist = importlib.metadata.distribution(PKG)
    except importlib.metadata.PackageNotFoundError:
        return None
    return Path(dist.locate_file("cmeel.prefix"))


PREFIX = _prefix()
pytestmark = pytest.mark.skipif(
    PREFIX is None, reason=f"{PKG} (a test dependency, pyproject.toml) is not installed"
)


@pytest.fixture(autouse=True)
def ament(monkeypatch):
    """The package's install prefix on AMENT_PREFIX_PATH, as a ROS workspace's setup does."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(PREFIX))
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)


def uri(path: str) -> str:
    return f"package://{PKG}/robots/{path}"


BAXTER_LEFT = ["left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2"]
# (URDF, end-effector link, controlled joints ([]: every revolute one), initial posture
# [deg]: within the limits, the task Jacobian's smallest singular value above 0.1)
ARMS = {
    "kinova": (
        uri("kinova_description/robots/kinova.urdf"),
        "j2s6s200_end_effector",
        [],
        [0.0, 180.0, 90.0, 0.0, 90.0, 0.0],
    ),
    "xarm7": (
        uri("xarm_description/urdf/xarm7.urdf"),
        "link_eef",
        [],
        [0.0, -20.0, 0.0, 60.0, 0.0, 80.0, 0.0],
    ),
    "panda": (
        uri("panda_description/urdf/panda.urdf"),
        "panda_hand",
        [],
        [0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0],
    ),
    "baxter": (
        uri("baxter_description/urdf/baxter.urdf"),
        "left_gripper",
        BAXTER_LEFT,
        [0.0, -45.0, 0.0, 120.0, 0.0, 30.0, 0.0],
    ),
}


def scenario(arm: str, task: str = "pose", mode: str = "consistent") -> dict:
    """iiwa_circle's params file (its gains, its 0.1 m circle in 4 s) on ``arm``."""
    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "config/scenarios/iiwa_circle.yaml").read_text())
    path, ee, joints, q0 = ARMS[arm]
    shared = cfg["/**"]["ros__parameters"]
    shared.update(urdf_path=path, ee_link=ee, controlled_joints=joints, initial_joint_angles_deg=q0)
    ctl = cfg["ric_controller"]["ros__parameters"]
    m = len(q0)
    for name in ("M_j_des", "B_j_des", "K_j_des", "weight"):
        ctl[name] = ctl[name][:m]  # joint 3 keeps its weight
    ctl.update(task=task, mode=mode)
    if task == "position":  # the translation's target impedance
        for name in ("M_e", "B_e", "K_e"):
            ctl[name] = ctl[name][:3]
    return cfg


def write(tmp_path: Path, cfg: dict, name: str = "arm.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


# -- package:// as ROS resolves it --------------------------------------------------


def _package(root: Path, name: str = "my_arm") -> Path:
    mesh = root / name / "meshes" / "base.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_text("solid\nendsolid\n")
    return mesh


def test_a_package_uri_resolves_through_the_ament_index_ros_package_path_and_folders(
    tmp_path, monkeypatch
):
    name = "package://my_arm/meshes/base.stl"
    # an ament prefix: the package listed in its index, its files in share/<pkg>
    prefix = tmp_path / "install"
    mesh = _package(prefix / "share")
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"/nonexistent{os.pathsep}{prefix}")
    with pytest.raises(ValueError, match="no package 'my_arm'"):
        urdf_files.resolve_file(name, str(tmp_path))  # not in the index: not found
    (index / "my_arm").write_text("")
    assert urdf_files.resolve_file(name, str(tmp_path)) == str(mesh)
    # ROS_PACKAGE_PATH: a folder holding the package
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    mesh = _package(tmp_path / "ws" / "src")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws" / "src"))
    assert urdf_files.resolve_file(name, str(tmp_path)) == str(mesh)
    # the URDF's own ancestor named after the package (a package checked out anywhere)
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    mesh = _package(tmp_path / "checkout")
    urdf_dir = mesh.parents[1] / "urdf"
    urdf_dir.mkdir()
    assert urdf_files.resolve_file(name, str(urdf_dir)) == str(mesh)
    # file:// and a name relative to the URDF's folder
    assert urdf_files.resolve_file(f"file://{mesh}", "/") == str(mesh)
    assert urdf_files.resolve_file("../meshes/base.stl", str(urdf_dir)) == str(mesh)
    with pytest.raises(ValueError, match="no file"):
        urdf_files.resolve_file("package://my_arm/meshes/gone.stl", str(urdf_dir))


def test_a_package_installed_with_pip_is_found_without_setting_anything(monkeypatch):
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    found = urdf_files.package_folder(PKG, "/")
    assert found == str(PREFIX / "share" / PKG)
    text = robot.urdf_text(ARMS["xarm7"][0])
    meshes = [n for n in text.split('filename="')[1:] if n.split('"')[0].endswith(".stl")]
    assert meshes and all(os.path.isfile(n.split('"')[0]) for n in meshes)


def _bad_mesh_urdf(tmp_path: Path) -> Path:
    text = Path(robot.resolve_urdf_path(ARMS["xarm7"][0])).read_text()
    bad = f"package://{PKG}/robots/xarm_description/meshes/xarm7/visual/link3.stl"
    assert bad in text
    path = tmp_path / "xarm7.urdf"
    path.write_text(text.replace(bad, "package://xarm_description/meshes/link3.stl"))
    return path


def test_a_mesh_found_nowhere_is_refused_naming_it_and_ric_run_exits_2(tmp_path):
    path = _bad_mesh_urdf(tmp_path)
    with pytest.raises(ValueError) as err:
        robot.urdf_text(str(path))
    assert "link 'link3'" in str(err.value)
    assert "package://xarm_description/meshes/link3.stl" in str(err.value)
    assert "no package 'xarm_description'" in str(err.value)
    cfg = scenario("xarm7")
    cfg["/**"]["ros__parameters"]["urdf_path"] = str(path)
    p = subprocess.run(
        [sys.executable, "-m", "ric_bringup.cli", "run", "--scenario", str(write(tmp_path, cfg))]
        + ["--transport", "inproc", "--out", str(tmp_path / "run"), "--no-plot"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert "urdf_path" in p.stderr and "link3.stl" in p.stderr
    assert "Traceback" not in p.stderr and "pybullet.error" not in p.stderr
    assert not (tmp_path / "run").exists()  # refused before anything was written


# -- the arms as shipped: both models the same bodies ----------------------------------


def _world_M(world, q: np.ndarray) -> np.ndarray:
    M = np.array(world.client.calculateMassMatrix(world.arm, world.all_positions(q)))
    return M[np.ix_(world._dof_of, world._dof_of)]


@pytest.mark.parametrize("arm", ARMS)
def test_each_arm_loads_as_shipped_and_both_models_agree(arm):
    sim, _, ctl, _ = build(scenario(arm, task="position"))
    try:
        world, model = sim.world, ctl.model
        assert list(model.joint_names) == world.joint_names
        rng = np.random.default_rng(1)
        q0 = np.deg2rad(ARMS[arm][3])
        lo = np.maximum(model.lower_limits, q0 - 1.0)
        hi = np.minimum(model.upper_limits, q0 + 1.0)
        for q in (q0, rng.uniform(lo, hi), rng.uniform(lo, hi)):
            t = model.evaluate(q, np.zeros(model.m))
            np.testing.assert_allclose(t.M, _world_M(world, q), rtol=0, atol=1e-6)
            zeros = [0.0] * len(world.dofs)
            g = world.client.calculateInverseDynamics(
                world.arm, world.all_positions(q), zeros, zeros
            )
            np.testing.assert_allclose(t.h, np.array(g)[world._dof_of], rtol=0, atol=1e-6)
    finally:
        world.close()


def test_a_continuous_joint_is_one_unbounded_angle_in_both_models():
    sim, _, ctl, _ = build(scenario("kinova", task="position"))
    try:
        model, world = ctl.model, sim.world
        cont = [i for i, n in enumerate(model.joint_names) if n.endswith(("_1", "_4", "_6"))]
        assert cont == [0, 3, 5]
        assert np.all(np.isinf(model.lower_limits[cont])) and np.all(model.upper_limits[cont] > 0)
        assert np.all(np.isinf(model.upper_limits[cont]))
        q = np.deg2rad(ARMS["kinova"][3])
        turned = q.copy()
        turned[cont] += 2 * math.pi  # a whole turn of each: the same posture
        a, b = model.evaluate(q, np.ones(6)), model.evaluate(turned, np.ones(6))
        np.testing.assert_allclose(a.M, b.M, atol=1e-12)
        np.testing.assert_allclose(a.p, b.p, atol=1e-12)
        beyond = q.copy()
        beyond[cont] = [4.0, -5.0, 7.0]  # past +-pi: no limit in either model
        np.testing.assert_allclose(
            model.evaluate(beyond, np.zeros(6)).M, _world_M(world, beyond), atol=1e-6
        )
    finally:
        sim.world.close()


def test_a_link_without_inertia_weighs_nothing_in_either_model():
    import pinocchio as pin

    path = ARMS["xarm7"][0]
    raw = Path(robot.resolve_urdf_path(path)).read_text()
    assert '<link name="link_eef"/>' in raw.replace("'", '"')  # shipped without
    text = robot.urdf_text(path)
    urdf_mass = sum(float(v) for v in _masses(text))
    sim, _, _, _ = build(scenario("xarm7", task="position"))
    try:
        w = sim.world
        eef = w.link_index["link_eef"]
        assert w.client.getDynamicsInfo(w.arm, eef)[0] == 0.0  # pybullet alone: 1 kg
        bodies = [w.client.getDynamicsInfo(w.arm, j)[0] for j in range(-1, len(w.link_index))]
        assert sum(bodies) == pytest.approx(urdf_mass, abs=1e-9)
    finally:
        sim.world.close()
    full = pin.buildModelFromXML(text)
    assert sum(i.mass for i in full.inertias) == pytest.approx(urdf_mass, abs=1e-9)


def _masses(text: str) -> list[str]:
    import xml.etree.ElementTree as ET

    return [e.get("value", "0") for e in ET.fromstring(text).iter("mass")]


def test_a_joint_that_moves_no_mass_is_refused_naming_it(tmp_path):
    path = tmp_path / "bare.urdf"
    path.write_text(
        '<robot name="bare"><link name="base"/><link name="tip"/>'
        '<joint name="spin" type="revolute"><parent link="base"/><child link="tip"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        "</robot>"
    )
    with pytest.raises(ValueError, match="joint 'spin' moves no mass"):
        robot.urdf_text(str(path))


MIMIC_URDF = """<robot name="two"><link name="base"/>
  <link name="a"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="b"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="master" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="0.1" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="follower" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 1"/><mimic joint="master" multiplier="-2" offset="0.05"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def test_mimic_joints_follow_their_master_and_are_never_controlled():
    # held where its master is held (0 clipped into [0.1, 0.5]): -2 x 0.1 + 0.05
    assert robot.held_positions(MIMIC_URDF, ()) == pytest.approx({"master": 0.1, "follower": -0.15})
    assert robot.controlled_joints(MIMIC_URDF, []) == ("master",)  # the follower follows
    with pytest.raises(ValueError, match="'follower' mimics 'master', which is controlled"):
        robot.held_positions(MIMIC_URDF, ("master",))
    # baxter's fingers: the simulator holds each where the controller's model locks it
    sim, _, _, _ = build(scenario("baxter", task="position"))
    try:
        w = sim.world
        text = robot.urdf_text(ARMS["baxter"][0])
        assert dict(zip(w.held_names, w.held_q)) == robot.held_positions(text, BAXTER_LEFT)
    finally:
        sim.world.close()
    panda = robot.urdf_text(ARMS["panda"][0])
    joints = robot.controlled_joints(panda, [])
    assert "panda_finger_joint2" not in joints and len(joints) == 7
    with pytest.raises(ValueError, match="'panda_finger_joint2' mimics 'panda_finger_joint1'"):
        robot.controlled_joints(panda, [*joints, "panda_finger_joint2"])


def test_baxters_tree_is_drawn_as_its_arms_head_and_fingers():
    from ric_bringup.analysis.metrics import Kinematics

    names = list(robot.joint_table(robot.urdf_text(ARMS["baxter"][0])))
    kin = Kinematics({"urdf_path": ARMS["baxter"][0], "ee_link": "left_gripper"}, names)
    lines = kin.branches("left_gripper")
    model = kin.model
    edges = [(a, b) for line in lines for a, b in zip(line, line[1:])]
    ee = model.njoints
    expected = {(int(model.parents[j]), j) for j in range(1, model.njoints)}
    expected.add((int(model.frames[model.getFrameId("left_gripper")].parentJoint), ee))
    assert sorted(edges) == sorted(expected)  # every link once, and only links
    from_base = {model.names[line[1]] for line in lines if line[0] == 0}
    assert from_base == {"head_pan", "left_s0", "right_s0"}
    points = kin.chain(np.zeros((1, len(names))), "left_gripper")
    assert points.shape == (1, model.njoints + 1, 3)
    np.testing.assert_array_equal(points[0, 0], np.zeros(3))  # the base


# -- a run: the task tracked, the held joints held ----------------------------------------


def test_baxters_left_arm_tracks_consistents_circle_while_the_rest_is_held(tmp_path):
    """The first 2.5 s of iiwa_circle's circle (its fastest part) under ``consistent``;
    the right arm hangs from its held shoulder with all its weight (the hold a drive at
    the URDF's effort limit let droop 41 deg)."""
    m = run(
        scenario=write(tmp_path, scenario("baxter")),
        transport="inproc",
        duration=2.5,
        out=tmp_path / "run",
    )
    assert m["healthy"] and m["stable"], m["health_problems"]
    assert m["position_error_max_mm"] < 0.1
    held = m["held_joint_excursion_deg"]
    assert set(held) == {
        "head_pan",
        *(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")),
        *(f"{s}_gripper_{f}_finger_joint" for s in "lr" for f in "lr"),
    }
    assert max(held.values()) < 0.5, held
    # the controlled joints moved: the metric is of the others
    assert min(m["joint_excursion_deg"][j] for j in ("left_s1", "left_e1")) > 5.0


# -- the set-up checked before it runs ------------------------------------------------


def test_a_posture_outside_a_joints_limits_is_refused_by_both_nodes_naming_it(tmp_path):
    cfg = scenario("xarm7")
    cfg["/**"]["ros__parameters"]["initial_joint_angles_deg"][3] = -30.0  # joint4 >= -11 deg
    with pytest.raises(SetupRefused, match="joint 'joint4' starts at -30.000 deg, outside"):
        check_setup(cfg)
    from ric_bringup.running.inproc import declared_values
    from ric_msgs_py.params import ParameterConfigError
    from ric_sim.node_params import SIM_PARAMS, world_from_params

    sim_p = declared_values(cfg, "ric_sim", SIM_PARAMS)
    with pytest.raises(ParameterConfigError, match="initial_joint_angles_deg.*'joint4'"):
        world_from_params(sim_p)  # the simulator on its own refuses it too


def test_ric_and_consistent_on_a_pose_task_without_a_null_space_are_refused(tmp_path):
    cfg = scenario("kinova")  # 6 joints, a 6-D pose task
    for mode in ("ric", "consistent"):
        cfg["ric_controller"]["ros__parameters"]["mode"] = mode
        with pytest.raises(SetupRefused, match=f"'mode': {mode} needs a null space.*l = 6.*m = 6"):
            check_setup(cfg)
    cfg["ric_controller"]["ros__parameters"]["mode"] = "conventional"
    assert check_setup(cfg) == []
    cfg["ric_controller"]["ros__parameters"].update(mode="ric", task="position")
    cfg["ric_controller"]["ros__parameters"].update(M_e=[2.0] * 3, B_e=[89.4] * 3, K_e=[1000.0] * 3)
    assert check_setup(cfg) == []  # l = 3 < 6: a null space of three


def test_a_posture_at_a_singularity_is_warned_naming_the_singular_value():
    cfg = scenario("xarm7")
    cfg["/**"]["ros__parameters"]["initial_joint_angles_deg"] = [0.0] * 7  # upright
    (warning,) = check_setup(cfg)
    assert "near a singularity of the pose task" in warning
    assert "smallest singular value of its Jacobian is 0.0000" in warning


def test_a_posture_whose_gravity_takes_most_of_a_joints_limit_is_warned_naming_it():
    cfg = scenario("baxter")
    # the arm stretched forward: its shoulder lifts it all (48 of its 50 Nm)
    q0 = [0.0, -30.0, 0.0, 60.0, 0.0, 60.0, 0.0]
    cfg["/**"]["ros__parameters"]["initial_joint_angles_deg"] = q0
    (warning,) = check_setup(cfg)
    assert "gravity torque at joint 'left_s1'" in warning and "of its effort limit 50.0" in warning


# -- both nodes over DDS --------------------------------------------------------------


def test_both_nodes_run_a_shipped_arm_over_dds_as_in_process(tmp_path):
    """The panda of example-robot-data (DAE meshes behind package://, a mimic finger held)
    as two node processes over DDS, and in one process: the same bytes on every step
    topic and the same metrics (the held fingers' excursion included)."""
    from test_inproc import assert_same_bytes, same_metrics

    from ric_bringup.record.monitor import STEP_TOPICS
    from ric_bringup.record.recording import read_recording

    kwargs = {"scenario": write(tmp_path, scenario("panda")), "duration": 1.0}
    ros = run(out=tmp_path / "ros", transport="ros", **kwargs)
    inproc = run(out=tmp_path / "inproc", transport="inproc", **kwargs)
    assert ros["healthy"] and ros["missed_deadlines"] == 0 and ros["steps"] >= 1000
    assert set(ros["held_joint_excursion_deg"]) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert max(ros["held_joint_excursion_deg"].values()) < 0.5
    assert "held_joint_excursion_deg" in same_metrics(ros, inproc)
    # the simulator says how it holds them
    log = (tmp_path / "ros" / "ric_sim.log").read_text()
    assert "2 held joints (panda_finger_joint1, panda_finger_joint2)" in log
    assert "by position motors (gains 1, 1, up to 100000 Nm or N)" in log
    a, _ = read_recording(ros["recording"])
    b, _ = read_recording(inproc["recording"])
    assert_same_bytes(a, b, STEP_TOPICS, ros["steps"])
