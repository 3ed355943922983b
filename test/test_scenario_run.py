"""A scenario's ric_run section over ROS: the run lasts its duration_s, and the target
pose it names is sent to /ric_controller/target_pose once the run reaches at_s (recorded,
so the recording says when); an in-process run refuses a target it cannot send yet."""

import pytest
import yaml

from ric_bringup.analysis.run_metrics import run
from ric_bringup.record.monitor import TARGET_POSE
from ric_bringup.record.recording import deserialize, read_recording
from ric_bringup.running.scenarios import scenario_path

TARGET = {"at_s": 0.3, "position": [0.4, 0.5, 0.0], "orientation": [0.0, 0.0, 0.6, 0.8]}


def _scenario(tmp_path):
    path = tmp_path / "paper_with_target.yaml"
    path.write_text(
        "# the paper, with a target pose and a short duration\n"
        + yaml.safe_dump(
            {"ric_run": {"ros__parameters": {"duration_s": 0.6, "target_pose": TARGET}}}
        )
    )
    return path


def test_the_run_sends_the_scenarios_target_and_lasts_its_duration(tmp_path):
    m = run(scenario="paper", config=_scenario(tmp_path), out=tmp_path / "run", low_latency=False)
    assert m["sim_time_s"] == pytest.approx(0.6)
    topics, _ = read_recording(tmp_path / "run")
    sent = deserialize(topics, TARGET_POSE)
    assert len(sent) == 1
    msg = sent[0][1]
    assert msg.header.frame_id == "world"
    assert msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 >= TARGET["at_s"]
    p, o = msg.pose.position, msg.pose.orientation
    assert [p.x, p.y, p.z] == TARGET["position"]
    assert [o.x, o.y, o.z, o.w] == TARGET["orientation"]


def test_a_study_runs_its_scenario(tmp_path):
    from ric_bringup.studies.runners import inproc_runner
    from ric_bringup.studies.spec import load_spec

    scenario = tmp_path / "short_paper.yaml"
    scenario.write_text(
        yaml.safe_dump(
            {
                **yaml.safe_load(scenario_path("paper").read_text()),
                "ric_run": {"ros__parameters": {"duration_s": 0.2}},
            }
        )
    )
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(
        yaml.safe_dump({"scenario": str(scenario), "grid": {"ric_controller.mode": ["consistent"]}})
    )
    spec = load_spec(spec_file)
    assert spec.scenario == str(scenario)
    row = {"run_id": "one", "inputs": {"ric_controller.mode": "consistent"}}
    got = inproc_runner(
        row, {"config": None, "duration": None, "scenario": spec.scenario}, str(tmp_path)
    )
    assert got["steps"] == 200  # the scenario's duration, not the paper's 3 s
    assert "position_error_max_mm" not in got  # a polar run keeps the crank's columns
