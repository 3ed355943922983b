"""The arm's defaults come from its robot folder, by one rule for both nodes and a run's
configuration: every robot folder on disk, started with a params file that names only its
``urdf_path``, gets its folder's posture (``posture_deg``, by joint name), tip
(``frames.tip``) and friction (``joints.<joint>.friction``) in both nodes' parameters and
in the resolved configuration, and ``ros2 param describe`` says where they come from; the
crank's radius is the crank environment folder's; a URDF of no folder, given none of them,
is refused naming the parameter. Both nodes run in a private rclpy Context of this
process (no process, no DDS traffic beyond the node's own)."""

from __future__ import annotations

import math
import shutil

import pytest
import rclpy
import yaml
from conftest import PLANAR_URDF

from ric_bringup.running import run_config
from ric_controller.node import ControllerNode
from ric_msgs_py import robot
from ric_msgs_py import robot_folders as folders
from ric_msgs_py.params import ParameterConfigError
from ric_sim.node import SimNode

ROBOTS = folders.robot_names()
# What each folder key is as a parameter of both nodes.
FOLDER_PARAMS = ("ee_link", "initial_joint_angles_deg", "friction")


def _usable(name: str) -> bool:
    try:
        folders.load_robot(name).urdf_file()
    except ValueError:  # a package of the tests' dependencies not installed here
        return False
    return True


def _start(domain_id, tmp_path, cls, shared: dict):
    """``cls`` started as ``--ros-args --params-file F`` starts it, F's ``/**`` section
    ``shared``: ({parameter: value} of FOLDER_PARAMS and crank.radius, {parameter: its
    served description}), or the ParameterConfigError it refused the file with."""
    path = tmp_path / f"{cls.__name__}.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": shared}}))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id, args=["--ros-args", "--params-file", str(path)])
    try:
        node = cls(context=ctx)
    except ParameterConfigError as exc:
        ctx.try_shutdown()
        return exc
    try:
        names = (*FOLDER_PARAMS, "crank.radius")
        values = {n: node.get_parameter(n).value for n in names}
        described = {n: d.description for n, d in zip(names, node.describe_parameters(names))}
        return values, described
    finally:
        node.destroy_node()
        ctx.try_shutdown()


def _expected(name: str) -> dict:
    """The folder's posture (controlled joints' order), tip and friction, read from its
    robot.yaml as written."""
    folder = folders.load_robot(name)
    raw = yaml.safe_load((folder.folder / folders.ROBOT_FILE).read_text())
    joints = robot.controlled_joints(robot.urdf_text(name), list(folder.controlled_joints))
    frictions = {float(raw["joints"][j]["friction"]) for j in joints}
    assert len(frictions) == 1, f"{name}: one friction for every controlled joint"
    return {
        "ee_link": raw["frames"]["tip"],
        "initial_joint_angles_deg": [float(raw["posture_deg"][j]) for j in joints],
        "friction": frictions.pop(),
    }


@pytest.mark.parametrize("name", ROBOTS)
def test_a_robot_named_by_urdf_path_alone_gets_its_folders_defaults_in_both_nodes(
    domain_id, tmp_path, name
):
    if not _usable(name):
        pytest.skip(f"the URDF of {name} is not installed here")
    want = _expected(name)
    radius, _ = folders.crank_nominal(str(folders.ENVIRONMENT_DIR / "crank" / "crank.urdf"))
    for cls in (ControllerNode, SimNode):
        started = _start(domain_id, tmp_path, cls, {"urdf_path": name})
        assert not isinstance(started, ParameterConfigError), (cls.__name__, started)
        values, described = started
        got = {n: values[n] for n in FOLDER_PARAMS}
        got["initial_joint_angles_deg"] = list(got["initial_joint_angles_deg"])
        assert got == want, cls.__name__
        assert values["crank.radius"] == radius
        # ros2 param describe says whose default it is
        assert f"robot {name}'s frames.tip" in described["ee_link"]
        assert f"robot {name}'s posture_deg" in described["initial_joint_angles_deg"]
        assert f"robot {name}'s joints.<joint>.friction" in described["friction"]
        assert "environment crank's crank.urdf" in described["crank.radius"]
    # a run's configuration, resolved without a node, by the same rule
    config = run_config.resolve({"/**": {"ros__parameters": {"urdf_path": name}}})
    assert config.robot.robot == name
    assert config.robot.ee_link == want["ee_link"]
    assert list(config.robot.initial_joint_angles_deg) == want["initial_joint_angles_deg"]
    assert config.robot.friction == want["friction"]
    for node in (config.controller, config.sim):
        assert node["ee_link"] == want["ee_link"] and node["friction"] == want["friction"]
        assert list(node["initial_joint_angles_deg"]) == want["initial_joint_angles_deg"]


def test_a_robots_urdf_named_by_its_file_is_that_robot():
    """The one rule: a path to a folder's URDF (a link to it too) is that folder's arm."""
    assert folders.robot_of(str(PLANAR_URDF)) == "planar4"  # config/robots/planar4.urdf
    assert folders.robot_of("pybullet_data/kuka_iiwa/model.urdf") == "iiwa"
    assert folders.robot_of("") == folders.DEFAULT_ROBOT
    specs = {s.name: s for s in robot.shared_specs("pybullet_data/kuka_iiwa/model.urdf", ())}
    assert specs["ee_link"].default == "lbr_iiwa_link_7"


@pytest.mark.parametrize("cls", [ControllerNode, SimNode], ids=lambda c: c.__name__)
def test_a_urdf_of_no_folder_given_none_of_them_is_refused_naming_each(domain_id, tmp_path, cls):
    path = tmp_path / "copy.urdf"
    shutil.copy(PLANAR_URDF, path)
    shared: dict = {"urdf_path": str(path)}
    given = {
        "ee_link": "ee",
        "initial_joint_angles_deg": [90.0, 30.0, -110.0, -40.0],
        "friction": 10.0,
    }
    for name in FOLDER_PARAMS:  # refused for each in turn, until all are given
        err = _start(domain_id, tmp_path, cls, shared)
        assert isinstance(err, ParameterConfigError), (name, err)
        assert err.name == name, err
        assert "no robot folder of config/robots/ has the URDF" in err.reason
        with pytest.raises(ParameterConfigError) as resolved:
            run_config.resolve({"/**": {"ros__parameters": shared}})
        assert resolved.value.name == name
        shared[name] = given[name]
    values, _ = _start(domain_id, tmp_path, cls, shared)
    assert values["ee_link"] == "ee" and values["friction"] == 10.0
    assert run_config.resolve({"/**": {"ros__parameters": shared}}).robot.robot == ""


def test_the_default_robot_is_the_papers_arm_bit_for_bit():
    """An empty urdf_path (the schema's tables, the paper's scenario) is planar4: the
    paper's posture, tip, friction and crank radius, exactly as the schema wrote them."""
    specs = {s.name: s for s in robot.SHARED_PARAMS}
    assert specs["initial_joint_angles_deg"].default == [90.0, 30.0, -110.0, -40.0]
    assert specs["ee_link"].default == "ee"
    assert specs["friction"].default == 10.0
    assert specs["crank.radius"].default == 0.15
    assert all(not specs[n].required for n in (*FOLDER_PARAMS, "crank.radius"))
    from ric_sim.node_params import SIM_OWN_PARAMS

    inertia = next(s for s in SIM_OWN_PARAMS if s.name == "crank.inertia")
    assert inertia.default == 0.001 and "crank_link's izz" in inertia.source
    # and the tables say where they come from
    from ric_bringup.docs import parameter_table

    rows = {r.split("|")[2].strip(): r for r in parameter_table().splitlines()[2:]}
    assert "(robot planar4's frames.tip)" in rows["`ee_link`"]
    assert "(robot planar4's posture_deg)" in rows["`initial_joint_angles_deg`"]
    assert "(environment crank's crank.urdf" in rows["`crank.radius`"]


def test_a_folder_whose_joints_differ_in_friction_gives_the_scalar_none():
    base = folders.load_robot("planar4")
    joints = tuple(base.posture_deg)
    uneven = {j: {**v, "friction": 1.0 + k} for k, (j, v) in enumerate(base.joints.items())}
    folder = folders.RobotFolder(**{**base.__dict__, "joints": uneven})
    got = folders.folder_default(folder, "friction", joints)
    assert "required" in got and "not one value" in got["required"]
    assert folders.folder_default(base, "friction", joints) == {
        "default": 10.0,
        "source": "robot planar4's joints.<joint>.friction",
    }
    short = folders.folder_default(base, "posture_deg", (*joints, "joint5"))
    assert short == {"required": "none given, and robot 'planar4''s posture_deg lacks joint5"}
    assert math.isclose(folders.folder_default(base, "posture_deg", joints)["default"][2], -110.0)
