"""Scenario files (config/scenarios/): each is a ROS 2 params file that names only
parameters the nodes declare (or the new ones of the scenario contract, for the nodes'
sides still being built), with values of the types and lengths the nodes take; the
paper's is the default configuration; `ric scenarios` lists them; a config layered over a
scenario wins."""

import math

import numpy as np
import pinocchio as pin
import pytest

from ric_bringup import cli
from ric_bringup.config import _flatten, _sections, load_config, node_params
from ric_bringup.errors import RunError
from ric_bringup.paths import DEFAULT_CONFIG, SCENARIO_DIR
from ric_bringup.running.scenarios import (
    RUN_PARAMS,
    RUN_SECTION,
    description,
    layer,
    list_scenarios,
    load_run_config,
    prepare_config,
    run_params,
    scenario_names,
    scenario_path,
)
from ric_controller.node_params import controller_params
from ric_msgs_py.robot import SHARED_PARAMS, controlled_joints, link_names, robot_text
from ric_sim.node_params import SIM_PARAMS

EXPECTED = {
    "paper",
    "iiwa_circle",
    "iiwa_wall",
    "iiwa_elbow_push",
    "panda_circle",
    "panda_circle_drives",
}
# The parameters the scenario contract adds to each node, with their types; the nodes of
# this branch may not declare them yet.
NEW_SIM = {
    "environment": str,
    "wall.point": list,
    "wall.normal": list,
    "disturbance.link": str,
    "disturbance.force": list,
    "disturbance.start_s": float,
    "disturbance.duration_s": float,
    "drive_gravity_compensation": bool,
    "perturb.delay_steps": int,
}
NEW_CTL = {
    "task": str,
    "gravity_compensation": bool,
    "trajectory.kind": str,
    "circle.centre_offset": list,
    "circle.normal": list,
    "target.duration_s": float,
    "target.max_linear_speed": float,
    "target.max_angular_speed": float,
    "target.reach_radius": float,
}
ROS = {"use_sim_time": bool}  # every rclpy node declares it
KINDS = {float: float, int: int, str: str, bool: bool, "float[]": list, "str[]": list}
TASK_DIM = {"polar": 2, "position": 3, "pose": 6}


def _declared(specs, new: dict) -> dict:
    return {**{s.name: KINDS[s.kind] for s in specs}, **new, **ROS}


SHARED = _declared(SHARED_PARAMS, {})
SIM = _declared(SIM_PARAMS, NEW_SIM)
CTL = _declared(controller_params(), NEW_CTL)
BY_SECTION = {
    "/**": SHARED,
    "ric_sim": SIM,
    "ric_controller": CTL,
    RUN_SECTION: {s.name: KINDS[s.kind] for s in RUN_PARAMS},
}


def _type_ok(value, kind) -> bool:
    if kind is float:  # rclpy types a YAML integer as an integer: a double refuses it
        return type(value) is float
    if kind is list:
        return isinstance(value, list) and (
            all(type(v) is float for v in value) or all(type(v) is str for v in value)
        )
    return type(value) is kind


@pytest.fixture(params=sorted(EXPECTED))
def scenario(request):
    return request.param


def test_the_shipped_scenarios_are_the_contracts():
    assert set(scenario_names()) == EXPECTED
    assert scenario_names()[0] == "paper"


def test_a_scenario_names_only_parameters_the_nodes_declare(scenario):
    cfg = load_config(scenario_path(scenario))
    sections = dict(_sections(cfg))
    assert set(sections) <= set(BY_SECTION), set(sections) - set(BY_SECTION)
    for section, params in sections.items():
        declared = BY_SECTION[section]
        for name, value in _flatten(params).items():
            assert name in declared, f"{scenario}: {section} sets {name!r}, which no node declares"
            assert _type_ok(value, declared[name]), f"{scenario}: {name} = {value!r}"
    run_params(cfg)  # the orchestrator's section: known names, good values


def test_a_scenario_fits_its_arm(scenario):
    """Lengths the nodes check at start: one initial angle and one joint gain per
    controlled joint, one task gain per task coordinate, an end-effector link of the
    URDF, an initial posture inside the joint limits."""
    cfg = load_config(scenario_path(scenario))
    ctl = node_params(cfg, "ric_controller")
    shared = {s.name: s.default for s in SHARED_PARAMS} | {
        k: v for k, v in node_params(cfg, "ric_sim").items() if k in SHARED
    }
    text = robot_text(shared)
    joints = controlled_joints(text, shared["controlled_joints"])
    m = len(joints)
    assert len(shared["initial_joint_angles_deg"]) == m
    for name in ("M_j_des", "B_j_des", "K_j_des", "weight"):
        assert len(ctl[name]) == m, name
    l = TASK_DIM[ctl.get("task", "polar")]
    for name in ("M_e", "B_e", "K_e"):
        assert len(ctl[name]) == l, name
    assert (
        shared["ee_link"] == "ee"
        and not shared["urdf_path"]
        or shared["ee_link"] in link_names(text)
    )
    model = pin.buildModelFromXML(text)
    for name, deg in zip(joints, shared["initial_joint_angles_deg"]):
        i = model.idx_qs[model.getJointId(name)]
        assert model.lowerPositionLimit[i] < math.radians(deg) < model.upperPositionLimit[i]


def test_the_paper_scenario_is_the_default_configuration():
    paper = load_config(scenario_path("paper"))
    default = load_config(DEFAULT_CONFIG)
    for node in ("ric_sim", "ric_controller"):
        assert node_params(paper, node) == node_params(default, node)
    assert prepare_config(scenario="paper", mode="ric") == prepare_config(mode="ric")
    assert run_params(paper)["duration_s"] == 0.0  # the default duration: turn + 1 s


def _pose(text: str, frame: str, joints, deg):
    model = pin.buildModelFromXML(text)
    data = model.createData()
    q = pin.neutral(model)
    for name, v in zip(joints, deg):
        q[model.idx_qs[model.getJointId(name)]] = math.radians(v)
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)]


def test_the_wall_target_is_10_mm_behind_the_wall_at_the_start_orientation():
    cfg = load_config(scenario_path("iiwa_wall"))
    shared = {s.name: s.default for s in SHARED_PARAMS} | node_params(cfg, "ric_controller")
    sim = node_params(cfg, "ric_sim")
    run = run_params(cfg)
    text = robot_text(shared)
    start = _pose(
        text, shared["ee_link"], controlled_joints(text, []), shared["initial_joint_angles_deg"]
    )
    n = np.array(sim["wall.normal"])
    target = np.array(run["target_pose.position"])
    x, y, z, w = run["target_pose.orientation"]
    # the probe's front (centre − radius · n) 10 mm behind the surface
    front = target - shared["probe.radius"] * n
    assert np.dot(front - np.array(sim["wall.point"]), n) == pytest.approx(-0.010, abs=1e-6)
    # the approach is along the normal, at the start's orientation; the probe starts clear
    assert np.linalg.norm(np.cross(target - start.translation, n)) < 1e-3
    assert np.dot(start.translation - shared["probe.radius"] * n - sim["wall.point"], n) > 0
    R_d = pin.Quaternion(w, x, y, z).toRotationMatrix()
    assert np.linalg.norm(pin.log3(start.rotation @ R_d.T)) < 1e-6


def test_ric_scenarios_lists_each_with_its_first_comment_line(capsys):
    assert cli.main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(EXPECTED)
    for (name, text), line in zip(list_scenarios(), lines):
        assert line.split()[0] == name
        assert line.endswith(text) and text == description(SCENARIO_DIR / f"{name}.yaml")
        assert text and not text.startswith("#")


def test_an_unknown_scenario_names_the_known_ones(tmp_path):
    with pytest.raises(RunError, match="iiwa_circle"):
        scenario_path("iiwa_circel")
    with pytest.raises(RunError, match="no such file"):
        scenario_path(str(tmp_path / "missing.yaml"))
    own = tmp_path / "mine.yaml"
    own.write_text("/**:\n  ros__parameters:\n    friction: 2.0\n")
    assert scenario_path(str(own)) == own


def test_a_config_over_a_scenario_wins(tmp_path):
    over = tmp_path / "over.yaml"
    over.write_text(
        "ric_controller:\n  ros__parameters:\n    mode: consistent\n"
        "    K_e: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]\n"
        "/**:\n  ros__parameters:\n    friction: 2.0\n"
    )
    cfg = load_run_config(over, "iiwa_circle")
    ctl = node_params(cfg, "ric_controller")
    assert ctl["mode"] == "consistent" and ctl["K_e"] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert node_params(cfg, "ric_sim")["friction"] == 2.0
    # the rest is the scenario's
    base = node_params(load_config(scenario_path("iiwa_circle")), "ric_controller")
    assert {k: v for k, v in ctl.items() if k not in ("mode", "K_e", "friction")} == {
        k: v for k, v in base.items() if k not in ("mode", "K_e", "friction")
    }
    # --config alone is the whole file, as before scenarios
    assert load_run_config(over) == load_config(over)
    assert layer({}, load_config(over)) == load_config(over)


def test_a_bad_run_section_is_refused(tmp_path):
    cfg = {RUN_SECTION: {"ros__parameters": {"duration": 3.0}}}
    with pytest.raises(RunError, match="unknown parameter.*duration"):
        run_params(cfg)
    cfg = {RUN_SECTION: {"ros__parameters": {"duration_s": -1.0}}}
    with pytest.raises(RunError, match="duration_s"):
        run_params(cfg)
    for bad in (-0.1, float("nan"), "fast", True):
        cfg = {RUN_SECTION: {"ros__parameters": {"health": {"min_realtime_factor": bad}}}}
        with pytest.raises(RunError, match="health.min_realtime_factor.*finite number"):
            run_params(cfg)


def test_health_limits_from_the_run_section_and_the_callers_over_them(tmp_path):
    from ric_bringup.analysis.run_metrics import run
    from ric_bringup.running.orchestrator import HEALTH_LIMITS

    cfg = {RUN_SECTION: {"ros__parameters": {"health": {"max_rejected_input_share": 0.2}}}}
    assert run_params(cfg)["health"] == {"max_rejected_input_share": 0.2}
    assert run_params({})["health"] == {}  # none: the simulation mode's defaults
    # a limit nobody knows is refused by the run before anything starts, naming the known
    own = tmp_path / "own.yaml"
    own.write_text("ric_run:\n  ros__parameters:\n    health.max_missed_deadlines: 0.1\n")
    with pytest.raises(RunError, match="ric_run.health: unknown health limits.*max_missed"):
        run(config=own, out=tmp_path / "run", transport="inproc", duration=0.01)
    assert not (tmp_path / "run").exists()
    # the file's limit, and the caller's (ric run's options) over it
    own.write_text(
        "ric_run:\n  ros__parameters:\n    health.min_realtime_factor: 1000.0\n"
        "    health.max_rejected_input_share: 0.5\n"
    )
    m = run(
        config=own,
        out=tmp_path / "run",
        transport="inproc",
        duration=0.05,
        limits={"max_rejected_input_share": 0.25},
    )
    limits = m["health"]["limits"]
    assert limits["min_realtime_factor"] == 1000.0 and limits["max_rejected_input_share"] == 0.25
    assert limits["max_watchdog_share"] == HEALTH_LIMITS["max_watchdog_share"]["lockstep"]
    assert not m["healthy"] and any("realtime factor" in p for p in m["health_problems"])


def test_the_in_process_runner_reads_a_scenarios_joint_names():
    """controlled_joints is a list of names: the in-process runner declares it as the
    nodes do, and refuses a number among them naming the parameter."""
    from ric_bringup.running.inproc import declared_values
    from ric_msgs_py.params import ParameterConfigError

    cfg = load_config(scenario_path("panda_circle"))
    got = declared_values(cfg, "ric_sim", SHARED_PARAMS)
    assert got["controlled_joints"] == [f"panda_joint{i}" for i in range(1, 8)]
    assert (
        declared_values(load_config(DEFAULT_CONFIG), "ric_sim", SHARED_PARAMS)["controlled_joints"]
        == []
    )
    cfg["/**"]["ros__parameters"]["controlled_joints"][2] = 3.0
    with pytest.raises(ParameterConfigError, match="controlled_joints"):
        declared_values(cfg, "ric_sim", SHARED_PARAMS)


MARGIN_DEG = 20.0  # every joint at least this far from its limits
SIGMA_MIN = 0.15  # smallest singular value of the 6 x m Jacobian (m and rad mixed: 0.23 / 0.20)


def _arm(cfg):
    shared = {s.name: s.default for s in SHARED_PARAMS} | node_params(cfg, "ric_controller")
    text = robot_text(shared)
    model = pin.buildModelFromXML(text)
    joints = controlled_joints(text, shared["controlled_joints"])
    iq = [model.idx_qs[model.getJointId(n)] for n in joints]
    iv = [model.idx_vs[model.getJointId(n)] for n in joints]
    q = pin.neutral(model)
    q[iq] = np.radians(shared["initial_joint_angles_deg"])
    return model, model.getFrameId(shared["ee_link"]), q, iq, iv


def _margin_and_sigma(model, fid, q, iq, iv):
    data = model.createData()
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:, iv]
    margin = np.degrees(
        np.minimum(q[iq] - model.lowerPositionLimit[iq], model.upperPositionLimit[iq] - q[iq])
    ).min()
    return margin, np.linalg.svd(J, compute_uv=False).min()


@pytest.mark.parametrize("name", ["iiwa_circle", "panda_circle", "panda_circle_drives"])
def test_the_circle_stays_away_from_joint_limits_and_singularities(name):
    """Inverse kinematics along the whole circle, orientation held (what the pose task asks
    for), from the scenario's start: every joint keeps MARGIN_DEG from its limits, the
    Jacobian keeps SIGMA_MIN."""
    cfg = load_config(scenario_path(name))
    ctl = node_params(cfg, "ric_controller")
    model, fid, q, iq, iv = _arm(cfg)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    p0, R0 = data.oMf[fid].translation.copy(), data.oMf[fid].rotation.copy()
    offset, n = np.array(ctl["circle.centre_offset"]), np.array(ctl["circle.normal"])
    assert abs(np.dot(offset, n)) < 1e-12 and np.linalg.norm(offset) == pytest.approx(0.1)
    c = p0 + offset
    u = -offset / np.linalg.norm(offset)
    v = np.cross(n / np.linalg.norm(n), u)
    worst_margin, worst_sigma = math.inf, math.inf
    for a in np.linspace(0.0, 2 * math.pi, 49):
        target = c + 0.1 * (math.cos(a) * u + math.sin(a) * v)
        for _ in range(100):
            pin.framesForwardKinematics(model, data, q)
            M = data.oMf[fid]
            e = np.concatenate((M.translation - target, pin.log3(M.rotation @ R0.T)))
            if np.linalg.norm(e) < 1e-10:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:, iv]
            q[iv] -= np.linalg.pinv(J) @ e
        assert np.linalg.norm(e) < 1e-8, f"no inverse kinematics at {math.degrees(a):.0f} deg"
        margin, sigma = _margin_and_sigma(model, fid, q, iq, iv)
        worst_margin, worst_sigma = min(worst_margin, margin), min(worst_sigma, sigma)
    assert worst_margin > MARGIN_DEG
    assert worst_sigma > SIGMA_MIN


@pytest.mark.parametrize("name", ["iiwa_wall", "iiwa_elbow_push"])
def test_a_held_posture_is_away_from_joint_limits_and_singularities(name):
    margin, sigma = _margin_and_sigma(*_arm(load_config(scenario_path(name))))
    assert margin > MARGIN_DEG and sigma > SIGMA_MIN


def test_the_iiwas_null_space_leaves_its_elbow_and_moves_the_weighted_joint():
    """Why joint 3 and not joint 4 carries the null-space impedance (iiwa_circle's
    comment): at the start, the Jacobian's null space has no share on joint 4 and the
    largest on joint 3, the one weighted."""
    cfg = load_config(scenario_path("iiwa_circle"))
    model, fid, q, iq, iv = _arm(cfg)
    J = pin.computeFrameJacobian(model, model.createData(), q, fid, pin.LOCAL_WORLD_ALIGNED)[:, iv]
    null = np.linalg.svd(J)[2][-1]
    assert abs(null[3]) < 1e-9
    weight = node_params(cfg, "ric_controller")["weight"]
    assert int(np.argmax(np.abs(null))) == int(np.argmax(weight)) == 2
