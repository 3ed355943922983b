"""A small stiffness sweep: table and figure, numbers equal to single runs."""

import json
import subprocess

from procs import RIC, ros_env
from ric_bringup import run
from ric_bringup.paths import DEFAULT_CONFIG
from ric_bringup.orchestrator import load_config, node_params
from ric_bringup.sweep import scaled_gains


def test_small_sweep_writes_table_and_figure_equal_to_single_runs(tmp_path):
    p = subprocess.run([RIC, "sweep", "--out", str(tmp_path), "--factors", "1,10",
                        "--duration", "2.2", "--jobs", "2"], env=ros_env(),
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = json.loads((tmp_path / "sweep.json").read_text())
    assert {(r["projection"], r["factor"]) for r in rows} == {
        ("ric", 1.0), ("ric", 10.0), ("consistent", 1.0), ("consistent", 10.0)}
    table = (tmp_path / "sweep.md").read_text()
    assert table.count("| `ric` |") == 2 and table.count("| `consistent` |") == 2
    from PIL import Image

    with Image.open(tmp_path / "sweep.png") as img:
        assert img.size[0] > 700 and img.size[1] > 500
    # the same parameters through a single run give the same numbers
    base = node_params(load_config(DEFAULT_CONFIG), "ric_controller")
    m = run(mode="consistent", duration=2.2, out=tmp_path / "single",
            params={"ric_controller": scaled_gains(base, 10.0)})
    row = next(r for r in rows if r["projection"] == "consistent" and r["factor"] == 10.0)
    assert row["joint1_deg"] == m["joint_excursion_deg"]["joint1"]
    assert row["joint4_deg"] == m["joint_excursion_deg"]["joint4"]
    assert row["tracking_max_deg"] == m["crank_tracking_max_deg"]
    assert row["peak_torque_nm"] == m["peak_torque_nm"]
    assert row["stable"] is True
    # stability is judged from the recorded data: each row's run left its recording
    assert (tmp_path / "consistent-x10" / "run.mcap").stat().st_size > 100_000


def test_scaled_gains_scale_only_joints_1_and_4():
    base = {"M_j_des": [1.0, 2.0, 3.0, 4.0], "B_j_des": [1.0, 1.0, 1.0, 1.0],
            "K_j_des": [10.0, 20.0, 30.0, 40.0]}
    g = scaled_gains(base, 4.0)
    assert g["M_j_des"] == [4.0, 2.0, 3.0, 16.0]
    assert g["K_j_des"] == [40.0, 20.0, 30.0, 160.0]
    assert g["B_j_des"] == [2.0, 1.0, 1.0, 2.0]
