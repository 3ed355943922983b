"""The consumers of a run's configuration (ric_bringup.running.run_config) after the run: an
in-process run writes config.yaml beside params.yaml; its plots take the run's own
end-effector and posture (not the paper's "ee" and posture); plots and metrics read the
folder's config.yaml (changed after the run, what they take changes)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import ric_msgs_py as contract
from ric_bringup.config import load_config
from ric_bringup.running import run_config
from ric_bringup.running.run_config import resolve
from ric_controller.model import RobotModel
from ric_msgs_py import robot


def _file(tmp_path, name: str, data: dict):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def probe_run(tmp_path_factory):
    """An in-process run of the paper's crank whose params file names another posture and
    another end-effector (a probe behind link 4, its tip at the crank handle)."""
    from ric_bringup import run

    tmp = tmp_path_factory.mktemp("probe_run")
    over = _file(
        tmp,
        "probe",
        {
            "/**": {
                "ros__parameters": {
                    "initial_joint_angles_deg": [80.0, 40.0, -100.0, -45.0],
                    "ee_link": robot.PROBE_LINK,
                    "probe": {"parent_link": "link4", "offset": [0.05, 0.0, 0.0]},
                }
            }
        },
    )
    out = tmp / "run"
    m = run(
        config=over,
        scenario="paper",
        duration=0.05,
        lockstep=True,
        transport="inproc",
        out=out,
        low_latency=False,
    )
    return out, m


def test_a_run_writes_its_configuration_beside_its_params_file(probe_run):
    out, _ = probe_run
    config = run_config.read(out)
    assert (out / "params.yaml").is_file()
    assert config == resolve(load_config(out / "params.yaml"))
    assert config.robot.ee_link == robot.PROBE_LINK
    assert config.robot.initial_joint_angles_deg == (80.0, 40.0, -100.0, -45.0)


def test_the_plots_take_the_runs_end_effector_and_posture(probe_run):
    from ric_bringup.analysis.plots import load_run

    out, _ = probe_run
    run = load_run(out)
    text = robot.robot_text(run["ctl"])
    model = RobotModel(text, robot.PROBE_LINK, friction=0.0)
    q0 = np.radians([80.0, 40.0, -100.0, -45.0])
    p0 = model.evaluate(q0, np.zeros(4)).p
    # the first stick picture's tip is the probe at the run's initial posture
    assert run["points"][0, -1] == pytest.approx(p0[:2], abs=1e-6)
    assert run["centre"] == pytest.approx(p0[:2] + [0.15, 0.0], abs=1e-9)
    # ... not the paper's posture and its "ee"
    paper = RobotModel(robot.urdf_text(""), "ee", friction=0.0)
    p_paper = paper.evaluate(np.radians([90.0, 30.0, -110.0, -40.0]), np.zeros(4)).p
    assert np.linalg.norm(run["points"][0, -1] - p_paper[:2]) > 0.01


def test_the_consumers_read_the_folders_configuration(probe_run, tmp_path):
    """A config.yaml changed after the run changes what plots and metrics take: they read
    it, not the params file."""
    import shutil

    from ric_bringup.analysis.metrics import metrics_from_recording
    from ric_bringup.analysis.plots import load_run

    out, m = probe_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    data = yaml.safe_load((copy / run_config.CONFIG_FILE).read_text())
    data["nodes"][contract.CONTROLLER_NODE]["values"]["crank.radius"] = 0.2
    data["nodes"][contract.CONTROLLER_NODE]["values"]["max_torque_step"] = 1e-9
    (copy / run_config.CONFIG_FILE).write_text(yaml.safe_dump(data))
    assert load_run(copy)["radius"] == 0.2
    assert load_run(out)["radius"] == 0.15
    # the torque-step limit the stability verdict takes is the config's: a step limit
    # of 1e-9 Nm holds every step at it
    again, changed = metrics_from_recording(out), metrics_from_recording(copy)
    assert _differing(again, m) == []
    assert again["torque_rate_limited_fraction"] < 0.5
    assert changed["torque_rate_limited_fraction"] > 0.9


def _differing(a: dict, b: dict) -> list[str]:
    """The metrics that differ between ``a`` and ``b``, but those of the wall clock."""
    import json

    skip = {"wall_time_s", "realtime_factor", "startup_s", "out", "recording_bytes", "health"}
    return sorted(k for k in (set(a) & set(b)) - skip if json.dumps(a[k]) != json.dumps(b[k]))
