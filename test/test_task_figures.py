"""Figures, the compare table and the metrics of position / pose runs, from synthetic
recordings written as a run writes them (its bag, its params as metadata): the arm moves
along a made-up joint motion, X_d is its forward kinematics moved by a known offset, the
simulator pushes for a known window."""

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import serialize_message

import ric_msgs_py as contract
from ric_bringup import cli
from ric_bringup.analysis.metrics import Kinematics, metrics_from_recording
from ric_bringup.analysis.plots import plot_compare, plot_run
from ric_bringup.analysis.run_metrics import format_summary
from ric_bringup.config import load_config, node_params
from ric_bringup.record.bag import BagRecorder
from ric_bringup.record.monitor import DISTURBANCE, recorded_topics
from ric_bringup.record.recorders import make_recorder
from ric_bringup.record.recording import type_name_of
from ric_bringup.running.run_config import resolve
from ric_bringup.running.scenarios import prepare_config, scenario_path
from ric_bringup.studies.compare import compare_table
from ric_controller.core import TORQUE_PARTS
from ric_msgs_py.robot import PROBE_LINK

RATE_HZ = 1000.0
T = np.arange(601) / RATE_HZ
NS = (T * 1e9).round().astype(int)
OFFSET_MM = 2.5
PUSH = (0.2, 0.4)  # [s]


def record_run(folder, name, mode="ric", own_params=True):
    """A synthetic recording of scenario ``name``: the arm's joints swing by a few
    degrees, X_d is the end-effector OFFSET_MM above its actual position (orientation
    exact), the simulator pushes 20 N in PUSH, the F/T sensor reads 5 N into the wall.
    Without ``own_params``, a bag without the run's parameters (as ros2 bag record
    writes one)."""
    cfg = prepare_config(scenario=name, mode=mode)
    ctl = node_params(cfg, "ric_controller")
    sim = node_params(cfg, "ric_sim")
    joints = ctl.get("controlled_joints") or [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    q0 = np.radians(ctl["initial_joint_angles_deg"])
    q = q0 + np.radians(3.0) * np.sin(2 * math.pi * T)[:, None] * np.linspace(0.3, 1.0, 7)
    kin = Kinematics(ctl, joints)
    p, R = kin.frames(q, kin.shared["ee_link"])
    labels = ["x", "y", "z", "rx", "ry", "rz"]
    x = np.hstack((p, [pin.log3(Rk) for Rk in R]))
    x_d = x + np.array([0.0, 0.0, OFFSET_MM * 1e-3, 0.0, 0.0, 0.0])
    record = {"duration_s": float(T[-1]), "mode": mode}
    if own_params:
        rec = make_recorder(cfg, resolve(cfg), folder, record)[0]
    else:
        rec = BagRecorder(folder, record)
    for topic, cls, _ in recorded_topics():
        rec.add_topic(topic, type_name_of(cls))
    topics = contract.CONTROLLER_TOPICS
    names = [*labels, *(f"{n}_d" for n in labels), *(f"d{n}" for n in labels)]
    if "probe.parent_link" in ctl:
        _, R_probe = kin.frames(q, PROBE_LINK)
    for k, ns in enumerate(NS):
        ns = int(ns)
        w = lambda topic, msg: rec.write(topic, serialize_message(msg), ns)  # noqa: E731
        w(contract.JOINT_STATES, contract.joint_state_msg(ns, joints, q[k], [0.0] * 7, [1.0] * 7))
        if "probe.parent_link" in ctl:  # 5 N into the wall, probe frame, weight held
            F = -5.0 * np.array(sim["wall.normal"]) + [0.0, 0.0, ctl["probe.mass"] * 9.81]
            w(contract.WRENCH, contract.wrench_msg(ns, R_probe[k].T @ F, frame=PROBE_LINK))
        else:
            w(contract.WRENCH, contract.wrench_msg(ns, [0.0] * 3))
        w(contract.EFFORT_COMMANDS, contract.joint_state_msg(ns, joints, [], [], [1.0] * 7))
        w(
            topics["task_state"],
            contract.joint_state_msg(
                ns, names, [*x[k], *x_d[k], *(x[k] - x_d[k])], [0.0] * 18, [0.0] * 18
            ),
        )
        w(
            topics["torques"],
            contract.joint_state_msg(
                ns,
                [f"{part}.{j}" for part in TORQUE_PARTS for j in joints],
                [],
                [],
                list(np.sin(np.arange(28) + T[k])),
            ),
        )
        w(topics["force"], contract.wrench_msg(ns, [0.0] * 3))
        pushed = PUSH[0] <= T[k] < PUSH[1] and "disturbance.link" in sim
        w(DISTURBANCE, contract.wrench_msg(ns, [0.0, 20.0 if pushed else 0.0, 0.0]))
    rec.close()
    return folder


@pytest.mark.parametrize("name", ["iiwa_circle", "iiwa_wall", "iiwa_elbow_push"])
def test_a_task_runs_figures_and_metrics_come_from_its_recording(tmp_path, name):
    folder = record_run(tmp_path / name, name)
    paths = plot_run(folder)
    assert {p.name for p in paths} == {
        "ee_path.png",
        "errors.png",
        "joints.png",
        "torques.png",
        "arm.gif",
    }
    for p in paths:
        assert p.stat().st_size > 10_000  # drawn, not an empty canvas
    m = metrics_from_recording(folder)
    assert m["task"] == "pose"
    assert m["position_error_max_mm"] == pytest.approx(OFFSET_MM, abs=1e-9)
    assert m["position_error_rms_mm"] == pytest.approx(OFFSET_MM, abs=1e-9)
    assert m["orientation_error_max_deg"] == pytest.approx(0.0, abs=1e-6)
    if name == "iiwa_wall":
        assert m["contact"]["force_mean_n"] == pytest.approx(5.0)
        assert m["contact"]["losses"] == 0
    else:
        assert "contact" not in m
    if name == "iiwa_elbow_push":
        assert (m["disturbance"]["start_s"], m["disturbance"]["end_s"]) == pytest.approx(
            (PUSH[0], PUSH[1] - 1e-3)
        )
    else:
        assert m["disturbance"] is None
    summary = format_summary({**m, "wall_time_s": 1.0, "realtime_factor": 1.0})
    assert f"position error max {OFFSET_MM:.3f} mm" in summary and "crank" not in summary
    assert ("contact:" in summary) == (name == "iiwa_wall")
    assert ("disturbance:" in summary) == (name == "iiwa_elbow_push")


def test_compare_writes_the_three_mode_table_and_figure_of_a_scenario(tmp_path):
    runs = {
        mode: record_run(tmp_path / mode, "iiwa_circle", mode)
        for mode in ("conventional", "ric", "consistent")
    }
    metrics = {}
    for mode, folder in runs.items():
        metrics[mode] = {**metrics_from_recording(folder), "wall_time_s": 1.0}
    table = compare_table(metrics)
    lines = table.splitlines()
    assert lines[0] == "| metric | `conventional` | `ric` | `consistent` |"
    rows = {line.split(" | ")[0].lstrip("| "): line for line in lines[2:]}
    assert rows["position error, max [mm]"].endswith(
        f"| {OFFSET_MM:.3f} | {OFFSET_MM:.3f} | {OFFSET_MM:.3f} |"
    )
    for j in range(1, 8):
        assert f"lbr_iiwa_joint_{j} excursion [deg]" in rows
    assert list(metrics["ric"]["posture_error_max_deg"]) == ["lbr_iiwa_joint_3"]
    assert "lbr_iiwa_joint_3 posture error, max [deg]" in rows
    assert "crank tracking error, max [deg]" not in rows
    path = plot_compare(runs, tmp_path)
    assert path.name == "compare.png" and path.stat().st_size > 10_000
    assert (tmp_path / "compare.gif").stat().st_size > 10_000  # the modes animated
    json.dumps(metrics)  # JSON-ready, as compare.json holds them


def test_the_paper_keeps_its_table():
    from ric_bringup.studies.compare import VERDICT_ROWS

    m = {
        "task": "polar",
        "crank_angle_final_deg": 360.0,
        "crank_tracking_max_deg": 3.229,
        "crank_tracking_rms_deg": 1.123,
        "radius_error_max_mm": 1.0,
        "joint_excursion_deg": {f"joint{i}": 1.0 for i in range(1, 5)},
        "peak_torque_nm": 10.0,
        "ee_impedance_residual_rms": {"phi": 0.1, "r": 0.2},
        "steps": 3000,
        "wall_time_s": 1.0,
    }
    lines = compare_table({"ric": m}).splitlines()[2:]
    # the paper's rows, then the verdict's (stable, the weakest margin)
    names = [line.split(" | ")[0].lstrip("| ") for line in lines]
    paper = [
        "crank turned [deg]",
        "crank tracking error, max [deg]",
        "crank tracking error, rms [deg]",
        "radius error, max [mm]",
        "joint 1 excursion [deg]",
        "joint 2 excursion [deg]",
        "joint 3 excursion [deg]",
        "joint 4 excursion [deg]",
        "peak torque [Nm]",
        "impedance residual rms, phi [Nm]",
        "impedance residual rms, r [N]",
        "control steps",
        "wall time [s]",
    ]
    assert names == paper + [r[0] for r in VERDICT_ROWS]
    assert load_config(scenario_path("paper"))  # the default scenario is there


def test_a_sweep_of_a_scenario_scales_its_weighted_joint_and_tables_its_errors(tmp_path):
    from ric_bringup.studies.sweep import judge, plot_grid, scaled_gains, sweep_table

    base = node_params(load_config(scenario_path("iiwa_circle")), "ric_controller")
    scaled = scaled_gains(base, 4.0)
    for name, scale in (("M_j_des", 4.0), ("K_j_des", 4.0), ("B_j_des", 2.0)):
        want = [v * (scale if i == 2 else 1.0) for i, v in enumerate(base[name])]
        assert scaled[name] == pytest.approx(want), name  # joint 3 alone
    paper = node_params(load_config(scenario_path("paper")), "ric_controller")
    assert scaled_gains(paper, 4.0)["K_j_des"] == [4000.0, 100.0, 100.0, 4000.0]
    m = metrics_from_recording(record_run(tmp_path / "run", "iiwa_circle"))
    row = judge(m)
    assert row["position_error_max_mm"] == pytest.approx(OFFSET_MM)
    assert row["weighted_excursion_deg"] == m["joint_excursion_deg"]["lbr_iiwa_joint_3"]
    axes = [("ric_controller.mode", ["ric"])]
    table = sweep_table(axes, {("ric",): row})
    assert "position error max [mm]" in table.splitlines()[0]
    assert f"| {OFFSET_MM:.3f} |" in table.splitlines()[2]
    assert plot_grid(axes, {("ric",): row}, tmp_path / "sweep.png").stat().st_size > 5_000


def test_a_recording_without_its_parameters_takes_a_scenario(tmp_path, capsys):
    folder = record_run(tmp_path / "bag", "iiwa_circle", own_params=False)
    m = metrics_from_recording(folder, params_file=load_config(scenario_path("iiwa_circle")))
    assert m["position_error_max_mm"] == pytest.approx(OFFSET_MM, abs=1e-9)
    assert cli.main(["metrics", str(folder), "--scenario", "iiwa_circle"]) == 0
    assert json.loads((folder / "metrics.json").read_text())["task"] == "pose"
    assert cli.main(["plot", str(folder), "--scenario", "iiwa_circle"]) == 0
    assert (folder / "ee_path.png").exists()
    # a run's own recording: its parameters are the run's, a scenario is refused
    own = record_run(tmp_path / "own", "iiwa_circle")
    assert cli.main(["metrics", str(own), "--scenario", "iiwa_wall"]) == 2
    assert "carries its run's own parameters" in capsys.readouterr().err
