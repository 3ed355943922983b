"""Every robot folder of config/robots/ and every environment folder of
config/environments/ on disk, checked one by one (parametrised over what is there, so a new
folder brings its own tests), and the shipped scenarios' references to them.

A robot: its robot.yaml loads, with a README; its URDF resolves and is the file its source
records (the package's installed version, the file's sha256); its licence file says what
robot.yaml says it does; its base and tip are links of the URDF, the tip below the base;
its posture names every controlled joint and lies within the URDF's limits; its per-joint
defaults name controlled joints with values the controller accepts; pybullet and Pinocchio
both load it, and it stays at rest-finite for a few zero-torque steps.

An environment: its environment.yaml loads, with a README; pybullet builds it around the
paper's arm and steps it.
"""

from __future__ import annotations

import importlib.metadata
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from ric_bringup.config import load_config
from ric_bringup.paths import SCENARIO_DIR
from ric_controller.model import RobotModel
from ric_msgs_py import robot
from ric_msgs_py import robot_folders as folders
from ric_sim import environment as environments
from ric_sim import world

ROBOTS = folders.robot_names()
ENVIRONMENTS = environments.environment_names()
OWN = "this project"
# Per-joint defaults a robot may give, and what the controller accepts for each.
JOINT_DEFAULTS = {
    "friction": lambda v: v >= 0,
    "M_j_des": lambda v: v > 0,
    "B_j_des": lambda v: v >= 0,
    "K_j_des": lambda v: v >= 0,
    "weight": lambda v: v > 0,
}


def _installed(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


@pytest.fixture(params=ROBOTS)
def arm(request):
    r = folders.load_robot(request.param)
    package = r.source.get("package", "")
    if package != OWN and package != "pybullet" and _installed(package) is None:
        pytest.skip(f"{package} (a test dependency, pyproject.toml) is not installed")
    return r


def test_every_robot_named_in_the_tree_is_found():
    # the anchors the rest relies on: the paper's arm and the scenarios' arms
    assert {"planar4", "iiwa", "panda"} <= set(ROBOTS)
    assert len(ROBOTS) >= 9


def test_the_folder_has_a_readme_and_a_description(arm):
    readme = arm.folder / "README.md"
    assert readme.is_file() and readme.read_text().startswith(f"# {arm.name}\n")
    assert arm.description.strip()


def test_the_urdf_is_the_file_its_source_records(arm):
    path = arm.urdf_file()
    src = arm.source
    assert src.get("package") and src.get("file") and src.get("upstream")
    assert arm.resolve(src["file"]) == path
    if src["package"] == OWN:
        assert arm.folder in Path(path).parents
    else:  # a package's file: pinned by the installed version and the file's bytes
        assert str(src["version"]) == _installed(src["package"])
        assert folders.file_sha256(path) == src["sha256"]


def test_the_licence_file_says_what_robot_yaml_says(arm):
    lic = arm.licence
    assert lic.get("name") and lic.get("file") and lic.get("says")
    assert lic["says"] in open(arm.resolve(lic["file"]), encoding="utf-8").read()


def _urdf(arm) -> str:
    return robot.urdf_text(arm.name)  # by name, as a scenario's urdf_path names it


def test_base_and_tip_are_links_and_the_tip_hangs_below_the_base(arm):
    root = ET.fromstring(_urdf(arm))
    links = {e.get("name") for e in root.findall("link")}
    assert arm.base in links and arm.tip in links
    parent = {
        j.find("child").get("link"): j.find("parent").get("link")
        for j in root.findall("joint")
        if j.find("child") is not None and j.find("parent") is not None
    }
    link, chain = arm.tip, []
    while link in parent and link != arm.base:
        chain.append(link)
        link = parent[link]
    assert link == arm.base, f"{arm.tip} is not below {arm.base}: {chain}"


def test_the_posture_names_every_controlled_joint_within_its_limits(arm):
    text = _urdf(arm)
    joints = robot.controlled_joints(text, list(arm.controlled_joints))
    assert list(arm.posture_deg) == list(joints)
    table = robot.joint_table(text)
    for name, deg in arm.posture_deg.items():
        q = math.radians(deg)
        assert table[name].lower <= q <= table[name].upper, (name, deg)


def test_the_per_joint_defaults_are_values_the_controller_accepts(arm):
    joints = robot.controlled_joints(_urdf(arm), list(arm.controlled_joints))
    if arm.joints:
        assert list(arm.joints) == list(joints)  # every joint, in order, by name
    for name, values in arm.joints.items():
        assert set(values) <= set(JOINT_DEFAULTS), (name, values)
        for key, value in values.items():
            assert math.isfinite(value) and JOINT_DEFAULTS[key](value), (name, key, value)


def test_both_engines_load_it_and_it_steps_finite(arm):
    text = _urdf(arm)
    joints = robot.controlled_joints(text, list(arm.controlled_joints))
    q0 = np.radians([arm.posture_deg[j] for j in joints])
    held = robot.held_positions(text, joints)
    model = RobotModel(text, arm.tip, 0.0, controlled_joints=list(joints), locked_positions=held)
    assert model.m == len(joints)
    assert np.all(np.isfinite(model.evaluate(q0, np.zeros(len(joints))).M))
    w = world.ArmWorld(
        world.WorldConfig(
            urdf_path=arm.urdf_file(),
            urdf_text=text,
            controlled_joints=tuple(joints),
            ee_link=arm.tip,
            q0=tuple(q0),
            friction=0.0,
            environment="free",
        )
    )
    try:
        np.testing.assert_allclose(w.state().q, q0, atol=1e-12)
        for _ in range(5):
            s = w.step(np.zeros(len(joints)))
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.dq))
    finally:
        w.close()


def test_a_robot_yaml_without_frames_is_refused_naming_them(tmp_path):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / folders.ROBOT_FILE).write_text("urdf: x.urdf\ndescription: d\n")
    with pytest.raises(ValueError, match=r"lacks frames, source, licence, frames.base"):
        folders.load_robot("bad", tmp_path)
    assert folders.robot_names(tmp_path) == ("bad",)


def test_a_robot_name_that_is_no_folder_is_no_robot():
    assert folders.is_robot_name("iiwa") and not folders.is_robot_name("no_such_robot")
    with pytest.raises(ValueError, match="no URDF file 'no_such_robot'"):
        robot.resolve_urdf_path("no_such_robot")


# -- environments ------------------------------------------------------------------


@pytest.fixture(params=ENVIRONMENTS)
def env(request):
    return environments.load_environment(request.param)


def test_every_environment_the_simulator_offers_is_a_folder():
    assert world.ENVIRONMENTS == ENVIRONMENTS
    assert {"crank", "free", "wall"} <= set(ENVIRONMENTS)


def test_the_environment_has_a_readme_and_its_kinds_parameters(env):
    assert (environments.ENVIRONMENT_DIR / env.name / "README.md").is_file()
    assert set(environments.ENVIRONMENT_KINDS[env.kind]) <= set(env.parameters)


def test_pybullet_builds_the_environment_around_the_paper_arm_and_steps_it(env):
    w = world.ArmWorld(world.WorldConfig(robot.package_urdf(), environment=env.name))
    try:
        if env.kind == "crank":
            handle = w.handle_position()[:2]
            assert np.linalg.norm(handle - w.crank_centre) == pytest.approx(0.15, abs=1e-9)
            mass = w.client.getDynamicsInfo(w.crank, 0)[0]
            assert mass == pytest.approx(env.parameters["mass"])
        if env.kind == "wall":
            shape = w.client.getCollisionShapeData(w.wall, -1)[0]
            half = np.array(shape[3]) / 2  # pybullet reports a box's full extents
            np.testing.assert_allclose(half, env.parameters["half_extents"], atol=1e-9)
        for _ in range(5):
            s = w.step(np.zeros(w.m))
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.force))
    finally:
        w.close()


def test_an_environment_urdf_loads_in_pybullet_as_it_is(env):
    if not env.urdf:
        pytest.skip(f"{env.name} has no URDF")
    import pybullet

    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(env.urdf, useFixedBase=True, physicsClientId=client)
        assert pybullet.getNumJoints(body, physicsClientId=client) >= 1
    finally:
        pybullet.disconnect(client)


def test_the_crank_urdf_takes_the_runs_radius_and_inertia():
    env = environments.load_environment("crank")
    root = ET.fromstring(environments.crank_urdf(env, 0.2, 0.004))
    link = root.find("link[@name='crank_link']")
    assert link.find("inertial/inertia").get("izz") == "0.004"
    assert link.find("visual/geometry/cylinder").get("length") == "0.2"
    assert root.find("joint[@name='crank_handle_joint']/origin").get("xyz") == "0.2 0 0"


def test_an_environment_of_no_known_kind_is_refused_naming_the_kinds(tmp_path):
    (tmp_path / "moon").mkdir()
    (tmp_path / "moon" / environments.ENVIRONMENT_FILE).write_text("kind: moon\n")
    with pytest.raises(ValueError, match="kind 'moon', known: crank, free, wall"):
        environments.load_environment("moon", tmp_path)


# -- scenarios ---------------------------------------------------------------------


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_a_scenario_names_its_robot_and_environment_by_folder(path):
    cfg = load_config(path)
    shared = cfg.get("/**", {}).get("ros__parameters", {})
    sim = cfg.get("ric_sim", {}).get("ros__parameters", {})
    name = shared.get("urdf_path", "") or folders.DEFAULT_ROBOT
    assert name in ROBOTS, f"{path.name}: urdf_path {name!r} is no robot folder"
    assert sim.get("environment", "crank") in ENVIRONMENTS
    arm = folders.load_robot(name)
    ee = shared.get("ee_link", "ee")
    probe = shared.get("probe", {}).get("parent_link", "")
    assert ee == arm.tip or (ee == robot.PROBE_LINK and probe == arm.tip)
