"""``ric scenario new``: a scenario file written from a URDF alone, run in-process as
written, and the refusals that name what is wrong.

The arm is config/robots/arm5_desk.urdf (5 joints, a position task: l = 3, two redundant
degrees of freedom), small enough that its design and a short run take seconds. The
values the generator derives are checked against computations of their own (numpy's
pseudo-inverse for the null space, the model's M for the inertias), not against its
output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ric_bringup import cli
from ric_bringup.analysis.run_metrics import run
from ric_bringup.config import load_config
from ric_bringup.studies.scenario_new import (
    OMEGA_JOINT,
    OMEGA_TRANS,
    STABLE_MARGIN,
    ScenarioError,
    candidate_postures,
    closed_loop_matrix,
    design,
    render,
)
from ric_controller.model import RobotModel
from ric_msgs_py.robot import urdf_text

ARM5 = "config/robots/arm5_desk.urdf"
XARM6 = "pybullet_data/xarm/xarm6_robot.urdf"


@pytest.fixture(scope="module")
def arm5(tmp_path_factory):
    """(design, path of the file written, its parameters)."""
    d = design(ARM5, "tool0", "position")
    path = tmp_path_factory.mktemp("scenario") / "arm5.yaml"
    path.write_text(render(d))
    cfg = load_config(path)
    return d, path, cfg


def _section(cfg, name):
    return cfg[name]["ros__parameters"]


def test_the_file_names_the_chain_to_the_end_effector_and_a_posture_inside_the_limits(arm5):
    d, _, cfg = arm5
    shared = _section(cfg, "/**")
    assert shared["urdf_path"] == ARM5 and shared["ee_link"] == "tool0"
    assert shared["controlled_joints"] == [f"joint{i}" for i in range(1, 6)]
    model = RobotModel(urdf_text(ARM5), "tool0", controlled_joints=shared["controlled_joints"])
    q0 = np.radians(shared["initial_joint_angles_deg"])
    margin = np.degrees(np.minimum(q0 - model.lower_limits, model.upper_limits - q0))
    assert margin.min() > 15.0
    ctl = _section(cfg, "ric_controller")
    assert ctl["task"] == "position" and ctl["trajectory"]["kind"] == "circle"
    # every value a double where the node wants one (ROS 2 types 90 as an integer)
    for name in ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des", "weight"):
        assert len(ctl[name]) == (3 if name.endswith("_e") else 5)
        assert all(isinstance(v, float) and v > 0 for v in ctl[name]), name


def test_the_circle_is_reached_from_the_posture(arm5):
    """The path the generator followed reaches the circle's points, as forward kinematics
    of the model says, with every joint inside its limits all along."""
    d, _, cfg = arm5
    ctl = _section(cfg, "ric_controller")
    model = RobotModel(urdf_text(ARM5), "tool0", controlled_joints=list(d.arm.joints))
    p0 = model.ee_position(d.check.q0)
    centre = p0 + np.array(ctl["circle"]["centre_offset"])
    normal = np.array(ctl["circle"]["normal"])
    normal = normal / np.linalg.norm(normal)
    radius = np.linalg.norm(ctl["circle"]["centre_offset"])
    for q in d.check.path:
        p = model.ee_position(q)
        assert abs(np.linalg.norm(p - centre) - radius) < 1e-6
        assert abs(np.dot(p - centre, normal)) < 1e-6
        assert np.all(q > model.lower_limits) and np.all(q < model.upper_limits)
    assert len(d.check.path) >= 24


def test_the_weighted_joint_is_the_one_the_null_space_moves_most(arm5):
    d, _, cfg = arm5
    model = RobotModel(urdf_text(ARM5), "tool0", friction=0.0, controlled_joints=list(d.arm.joints))
    J = model.evaluate(d.check.q0, np.zeros(5)).J
    N = np.eye(5) - np.linalg.pinv(J) @ J
    seen = np.linalg.norm(J, axis=0) > 1e-9  # the wrist roll does not move the tool point
    assert not seen[4]
    expected = int(np.argmax(np.where(seen, np.diag(N), -1)))
    weight = _section(cfg, "ric_controller")["weight"]
    assert weight.index(max(weight)) == expected == d.weighted
    assert sorted(weight)[:-1] == [1.0] * 4


def test_the_gains_are_scaled_to_the_arms_inertia(arm5):
    """M_e from the task-space inertia, K_e from the bandwidth, critical damping; the
    joint impedance from M's diagonal; the friction from M's smallest eigenvalue."""
    d, _, cfg = arm5
    ctl = _section(cfg, "ric_controller")
    model = RobotModel(urdf_text(ARM5), "tool0", friction=0.0, controlled_joints=list(d.arm.joints))
    t = model.evaluate(d.check.q0, np.zeros(5))
    Lam = np.linalg.inv(t.J @ np.linalg.inv(t.M) @ t.J.T)
    M_e, K_e, B_e = (np.array(ctl[n]) for n in ("M_e", "K_e", "B_e"))
    assert M_e == pytest.approx(np.full(3, 0.5 * np.trace(Lam) / 3), rel=5e-3)
    assert K_e == pytest.approx(M_e * OMEGA_TRANS**2, rel=5e-3)
    assert B_e == pytest.approx(2 * np.sqrt(K_e * M_e), rel=5e-3)
    M_j, K_j = np.array(ctl["M_j_des"]), np.array(ctl["K_j_des"])
    share = M_j / np.diag(t.M)
    w = d.weighted
    assert share[w] == pytest.approx(1.0, rel=5e-3)  # ten times the others'
    assert np.delete(share, w) == pytest.approx(0.1, rel=5e-3)
    assert K_j == pytest.approx(M_j * OMEGA_JOINT**2, rel=5e-3)
    smallest = min(np.linalg.eigvalsh(model.evaluate(q, np.zeros(5)).M)[0] for q in d.check.path)
    friction = _section(cfg, "/**")["friction"]
    assert 1e-3 * friction / smallest == pytest.approx(0.1, rel=0.02)


def test_the_posture_is_one_where_the_linearised_loops_are_stable(arm5):
    """consistent's task loop is exactly the target impedance (J M^-1 Gamma_c = 0): its
    linearised loop has the critically damped double root -omega of each of the three
    coordinates; every eigenvalue of ric's and consistent's loops decays, and the file
    says so."""
    d, path, _ = arm5
    eig = np.linalg.eigvals(closed_loop_matrix(d, "consistent"))
    # the six nearest -omega: three roots pairs of M_e s^2 + B_e s + K_e = 0. A double root
    # splits by the square root of a perturbation (the gains' rounding, the friction), but
    # a pair keeps its sum -B_e/M_e and, to first order, its product K_e/M_e.
    near = eig[np.argsort(np.abs(eig + OMEGA_TRANS))[:6]]
    M_e, B_e, K_e = d.M_e[0], d.B_e[0], d.K_e[0]
    assert near.real.mean() == pytest.approx(-B_e / (2 * M_e), rel=0.01)
    assert np.mean(np.abs(near) ** 2) == pytest.approx(K_e / M_e, rel=0.02)
    for mode in ("ric", "consistent"):
        assert d.slowest[mode] < -STABLE_MARGIN  # at the start and along the circle
        for q in (d.check.q0, d.check.path[len(d.check.path) // 2]):
            worst = np.linalg.eigvals(closed_loop_matrix(d, mode, q)).real.max()
            assert worst <= d.slowest[mode] + 1e-9
    assert d.slowest["conventional"] > 0  # gravity's null-space part: it falls
    text = path.read_text()
    assert f"ric {d.slowest['ric']:+.2f} /s" in text


@pytest.mark.parametrize("mode", ["consistent", "ric"])
def test_the_written_file_runs_in_process_healthy_and_stable(arm5, mode, tmp_path):
    """1.5 s of the circle as ric run --scenario FILE --transport inproc runs it:
    consistent tracks below 0.1 mm, ric holds the weighted joint within 0.5 deg."""
    d, path, _ = arm5
    m = run(
        scenario=path,
        mode=mode,
        duration=1.5,
        out=tmp_path / mode,
        transport="inproc",
        low_latency=False,
    )
    assert m["healthy"] and m["stable"] and m["finite"]
    assert m["torque_saturation_fraction"] == 0.0
    ((joint, excursion),) = m["posture_error_max_deg"].items()
    assert joint == d.arm.joints[d.weighted]
    if mode == "consistent":
        assert m["position_error_max_mm"] < 0.1
    else:
        assert excursion < 0.5


def test_a_pose_task_without_redundancy_is_refused_naming_the_joints(capsys, tmp_path):
    with pytest.raises(ScenarioError, match="no null space") as e:
        design(XARM6, "link6", "pose")
    text = str(e.value)
    assert "l = 6" in text and "m = 6" in text and "'link6'" in text and "joint6" in text
    out = tmp_path / "x.yaml"
    code = cli.main(["scenario", "new", "--urdf", XARM6, "--ee", "link6", "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "no null space" in capsys.readouterr().err


def test_a_link_the_urdf_has_not_is_refused_naming_it(capsys, tmp_path):
    out = tmp_path / "x.yaml"
    code = cli.main(["scenario", "new", "--urdf", ARM5, "--ee", "hand", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert "--ee 'hand' is no link of" in err and "tool0" in err


def test_a_weighted_joint_that_is_not_controlled_is_refused(capsys):
    with pytest.raises(ScenarioError, match="--weight 'joint9' is no controlled joint"):
        design(ARM5, "tool0", "position", weight="joint9")
    # the end-effector link3: three joints before it, as many as the task has coordinates
    with pytest.raises(ScenarioError, match="no null space"):
        design(ARM5, "link3", "position")


def test_an_existing_file_is_not_overwritten(capsys, tmp_path):
    out = tmp_path / "mine.yaml"
    out.write_text("# mine\n")
    code = cli.main(
        [
            "scenario",
            "new",
            "--urdf",
            ARM5,
            "--ee",
            "tool0",
            "--task",
            "position",
            "--out",
            str(out),
        ]
    )
    assert code == 2 and out.read_text() == "# mine\n"
    assert "exists" in capsys.readouterr().err


def test_the_search_is_deterministic(arm5):
    """The same seed draws the same postures (the file is the same every time)."""
    d = arm5[0]
    again = candidate_postures(d.arm, "position", d.radius, seed=0)
    assert any(np.array_equal(c.q0, d.check.q0) for c in again)
    other = candidate_postures(d.arm, "position", d.radius, seed=1)
    assert not any(np.array_equal(c.q0, d.check.q0) for c in other)
    assert math.isfinite(d.leak[0]) and d.leak[1] == 0.0  # a position task: no rotation
