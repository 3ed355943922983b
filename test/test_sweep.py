"""A small sweep: table and figure, numbers equal to single runs; the axes of `--axis`."""

import json
import subprocess

import pytest
from procs import RIC, ros_env

from ric_bringup import run
from ric_bringup.paths import DEFAULT_CONFIG
from ric_bringup.running.orchestrator import load_config, node_params
from ric_bringup.studies.sweep import cell_name, cell_params, parse_axis, scaled_gains


def test_small_sweep_writes_table_and_figure_equal_to_single_runs(tmp_path):
    # a grid of two axes (factor × projection) and a third of one value that every run takes
    p = subprocess.run(
        [
            RIC,
            "sweep",
            "--out",
            str(tmp_path),
            "--axis",
            "factor=1,10",
            "--axis",
            "ric_controller.mode=ric,consistent",
            "--axis",
            "ric_controller.force_filter_tau_s=0.04",
            "--duration",
            "2.2",
            "--jobs",
            "2",
            "--margin",  # no margin: not this test's subject (test_margin.py's)
            "0",
        ],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    rows = json.loads((tmp_path / "sweep.json").read_text())
    assert {(r["factor"], r["ric_controller.mode"]) for r in rows} == {
        (1.0, "ric"),
        (10.0, "ric"),
        (1.0, "consistent"),
        (10.0, "consistent"),
    }
    table = (tmp_path / "sweep.md").read_text()
    assert table.count("| `ric` |") == 2 and table.count("| `consistent` |") == 2
    from PIL import Image

    for name in ("sweep.png", "tradeoff.png"):
        with Image.open(tmp_path / name) as img:
            assert img.size[0] > 600 and img.size[1] > 300, name
    # every row's verdict is its run's own, and the fixed axis reached every run
    for r in rows:
        cell = {
            k: r[k] for k in ("factor", "ric_controller.mode", "ric_controller.force_filter_tau_s")
        }
        m = json.loads((tmp_path / "runs" / cell_name(cell) / "metrics.json").read_text())
        assert r["stable"] == m["stable"]
        assert r["torque_ripple_rms_nm"] == m["torque_ripple_rms_nm"]
        assert m["parameters"]["ric_controller"]["force_filter_tau_s"] == 0.04
        assert m["mode"] == r["ric_controller.mode"]
        assert r["rejected_inputs"] == 0 and r["missed_deadlines"] == 0
    assert "Disturbed runs" not in table
    # the same parameters through a single run give the same numbers
    base = node_params(load_config(DEFAULT_CONFIG), "ric_controller")
    m = run(
        mode="consistent",
        duration=2.2,
        out=tmp_path / "single",
        params={"ric_controller": {**scaled_gains(base, 10.0), "force_filter_tau_s": 0.04}},
    )
    row = next(r for r in rows if r["ric_controller.mode"] == "consistent" and r["factor"] == 10.0)
    assert row["joint1_deg"] == m["joint_excursion_deg"]["joint1"]
    assert row["joint4_deg"] == m["joint_excursion_deg"]["joint4"]
    assert row["tracking_max_deg"] == m["crank_tracking_max_deg"]
    assert row["peak_torque_nm"] == m["peak_torque_nm"]
    assert row["stable"] is True
    # stability is judged from the recorded data: each row's run left its recording
    from ric_bringup.record.bag import bag_file

    assert (
        bag_file(tmp_path / "runs" / "factor10-modeconsistent-force_filter_tau_s0.04")
        .stat()
        .st_size
        > 100_000
    )


def test_scaled_gains_scale_only_joints_1_and_4():
    base = {
        "weight": [50.0, 1.0, 1.0, 50.0],  # the paper's: joints 1 and 4 weighted
        "M_j_des": [1.0, 2.0, 3.0, 4.0],
        "B_j_des": [1.0, 1.0, 1.0, 1.0],
        "K_j_des": [10.0, 20.0, 30.0, 40.0],
    }
    g = scaled_gains(base, 4.0)
    assert g["M_j_des"] == [4.0, 2.0, 3.0, 16.0]
    assert g["K_j_des"] == [40.0, 20.0, 30.0, 160.0]
    assert g["B_j_des"] == [2.0, 1.0, 1.0, 2.0]


def test_an_axis_takes_values_typed_as_its_parameter():
    assert parse_axis("ric_sim.rate_hz=1000,4000") == ("ric_sim.rate_hz", [1000.0, 4000.0])
    _, values = parse_axis("ric_sim.substeps=1,4")
    assert values == [1, 4] and all(type(v) is int for v in values)
    assert parse_axis("ric_controller.mode=ric,consistent")[1] == ["ric", "consistent"]
    assert parse_axis("factor=3")[1] == [3.0]
    # a resolved base (run_config), as base_params gives it: every per-joint array present
    base = {"M_j_des": [1.0] * 4, "B_j_des": [1.0] * 4, "K_j_des": [1.0] * 4, "weight": [1.0] * 4}
    params = cell_params(
        base, {"factor": 4.0, "ric_sim.rate_hz": 4000.0, "ric_controller.force_filter_tau_s": 0.01}
    )
    assert params == {
        "ric_controller": {**scaled_gains(base, 4.0), "force_filter_tau_s": 0.01},
        "ric_sim": {"rate_hz": 4000.0},
    }


@pytest.mark.parametrize(
    "text, reason",
    [
        ("rate_hz=1000", "expected NAME=V1,V2"),
        ("ric_sim.rate_hz=", "expected NAME=V1,V2"),
        ("ric_sim.no_such=1", "ric_sim has no parameter 'no_such'"),
        ("ric_controller.K_e=1", "list parameter"),
        ("ric_sim.rate_hz=5", "must be in [10.0, 20000.0]"),
        ("ric_sim.substeps=1.5", "not a valid value"),
        ("ric_controller.mode=fast", "must be one of"),
        ("factor=0", "a factor > 0"),
    ],
)
def test_a_bad_axis_is_refused_with_its_reason(text, reason):
    with pytest.raises(ValueError, match=None) as exc:
        parse_axis(text)
    assert reason in str(exc.value)


def test_ric_sweep_refuses_a_bad_axis_before_running_anything(tmp_path):
    p = subprocess.run(
        [RIC, "sweep", "--out", str(tmp_path / "s"), "--axis", "ric_sim.rate_hz=5"],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2
    assert "ric sweep: axis 'ric_sim.rate_hz': '5' is not a valid value" in p.stderr
    assert not (tmp_path / "s").exists()


def test_unclamped_runs_lift_every_clamp_with_values_both_nodes_accept():
    from ric_bringup.studies.sweep import _specs

    # a resolved base (run_config), as base_params gives it: every per-joint array present
    base = {"M_j_des": [1.0] * 4, "B_j_des": [1.0] * 4, "K_j_des": [1.0] * 4, "weight": [1.0] * 4}
    params = cell_params(base, {"factor": 1.0}, unclamped=True)
    ctl, sim = params["ric_controller"], params["ric_sim"]
    assert min(ctl["torque_limits"]) >= 1e6 and min(sim["effort_limits"]) >= 1e6
    assert ctl["max_torque_step"] == 0.0  # 0: the rate limit off
    assert ctl["guard.enabled"] is False  # nor does the guard hold the arm
    for node, values in params.items():
        specs = _specs(node)
        for name, value in values.items():
            assert specs[name].check(value) is None, (node, name)


def test_the_table_names_runs_that_were_disturbed():
    from ric_bringup.studies.sweep import _disturbed

    clean = {"rejected_inputs": 0, "missed_deadlines": 0}
    rows = {(1.0, "ric"): clean, (3.0, "ric"): {"rejected_inputs": 7, "missed_deadlines": 0}}
    note = _disturbed(["factor", "ric_controller.mode"], rows)
    assert "factor3-moderic (7 rejected inputs, 0 missed deadlines)" in note
    assert "factor1" not in note
    assert _disturbed(["factor", "ric_controller.mode"], {(1.0, "ric"): clean}) == ""


def test_a_sweep_is_a_study_started_again_it_runs_only_the_cells_it_lacks(tmp_path):
    """The sweep's cells are a study's rows (runs.csv): a cell whose row is gone from the
    table is run again, the others are not, and the sweep's table and figures come out
    the same; the unclamped parameters reach every run through the study."""
    import csv

    from ric_bringup.studies.sweep import sweep
    from ric_bringup.studies.table import read_table

    axes = [("factor", [1.0, 3.0]), ("ric_controller.mode", ["ric"])]
    told = []
    first = sweep(tmp_path, duration=0.3, jobs=2, axes=axes, unclamped=True, progress=told.append)
    assert "2 runs, 0 already done, 2 to run" in told[0]
    m = json.loads((tmp_path / "runs" / "factor3-moderic" / "metrics.json").read_text())
    assert min(m["parameters"]["ric_sim"]["effort_limits"]) >= 1e6
    assert m["parameters"]["ric_controller"]["max_torque_step"] == 0.0
    assert m["parameters"]["ric_controller"]["K_j_des"] == [3000.0, 100.0, 100.0, 3000.0]
    table = read_table(tmp_path / "runs.csv")
    kept = [r for r in table if r["factor"] == "1.0"]
    with open(tmp_path / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(kept)
    md, js = (tmp_path / "sweep.md").read_text(), (tmp_path / "sweep.json").read_text()
    told = []
    again = sweep(tmp_path, duration=0.3, jobs=2, axes=axes, unclamped=True, progress=told.append)
    assert "2 runs, 1 already done, 1 to run" in told[0]
    assert again == first  # the row read back from the table: the same numbers and types
    assert (tmp_path / "sweep.md").read_text() == md
    assert (tmp_path / "sweep.json").read_text() == js


def test_ric_sweep_refuses_an_unknown_scenario_before_running_anything(tmp_path):
    p = subprocess.run(
        [RIC, "sweep", "--out", str(tmp_path / "s"), "--scenario", "nosuch", "--factors", "1,3"],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2, p.stderr  # a bad input, not runs that failed (1)
    assert "ric sweep: no scenario 'nosuch'; scenarios: paper" in p.stderr
    assert not (tmp_path / "s").exists()


def test_a_sweep_of_a_scenario_is_a_study_of_its_runs_scaling_its_weighted_joint(tmp_path):
    """``ric sweep --scenario iiwa_circle`` as a study: every run is the scenario's (a pose
    task on the iiwa), the factor scales its weighted joint (joint 3), not the paper's 1 and
    4, the scenario is a setting of the table, and a cell whose row is gone is run again
    while the pose runs' rows read back from runs.csv give the same sweep. In process
    (the sweep's default): the transport is not this test's subject, and an in-process
    iiwa_circle run is the ROS run bit for bit (test_inproc_arms.py)."""
    import csv

    from ric_bringup.studies.sweep import sweep
    from ric_bringup.studies.table import read_table

    axes = [("factor", [1.0, 4.0]), ("ric_controller.mode", ["consistent"])]

    def run_sweep(told):
        return sweep(
            tmp_path,
            duration=0.2,
            jobs=2,
            axes=axes,
            scenario="iiwa_circle",
            progress=told.append,
        )

    told = []
    first = run_sweep(told)
    assert "2 runs, 0 already done, 2 to run" in told[0]
    m = json.loads((tmp_path / "runs" / "factor4-modeconsistent" / "metrics.json").read_text())
    assert m["task"] == "pose"
    ctl = m["parameters"]["ric_controller"]
    assert ctl["K_j_des"] == [50.0, 50.0, 2000.0, 50.0, 50.0, 50.0, 50.0]
    assert [b / 2.0 if i == 2 else b for i, b in enumerate(ctl["B_j_des"])] == json.loads(
        (tmp_path / "runs" / "factor1-modeconsistent" / "metrics.json").read_text()
    )["parameters"]["ric_controller"]["B_j_des"]
    assert "M_j*, K_j* of joint 3 times the factor" in (tmp_path / "sweep.md").read_text()
    assert json.loads((tmp_path / "study.json").read_text())["scenario"] == "iiwa_circle"
    assert set(first[(1.0, "consistent")]) >= {"position_error_max_mm", "orientation_error_max_deg"}
    table = read_table(tmp_path / "runs.csv")
    with open(tmp_path / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(r for r in table if r["factor"] == "1.0")
    md = (tmp_path / "sweep.md").read_text()
    told = []
    again = run_sweep(told)
    assert "2 runs, 1 already done, 1 to run" in told[0]
    assert again == first
    assert (tmp_path / "sweep.md").read_text() == md


def test_ric_sweep_names_its_runs_that_were_not_healthy(tmp_path):
    """A sweep's runs that break a health limit stay in its table (results, exit 0), and
    the sweep names them on stderr; the row says so as it comes back from the table."""
    import yaml

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["ric_run"] = {"ros__parameters": {"health": {"min_realtime_factor": 1000.0}}}
    config = tmp_path / "strict.yaml"
    config.write_text(yaml.safe_dump(cfg))
    cmd = [RIC, "sweep", "--out", str(tmp_path / "s"), "--config", str(config)]
    cmd += ["--duration", "0.05", "--axis", "ric_controller.mode=ric,consistent", "--margin", "0"]
    for _ in range(2):  # run, then read back from its table
        p = subprocess.run(cmd, env=ros_env(), capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, (p.stdout, p.stderr)
        assert "ric sweep: 2 of 2 runs not healthy: moderic, modeconsistent" in p.stderr, p.stderr
    rows = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert [(r["ric_controller.mode"], r["healthy"]) for r in rows] == [
        ("ric", False),
        ("consistent", False),
    ]
