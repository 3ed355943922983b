"""The scenarios end to end (lockstep, over ROS), asserting physics against the scenario's
own numbers, not recorded results (iiwa_wall and iiwa_elbow_push: in
test_scenario_contact_e2e.py). Skipped until the simulator and the controller declare
the scenario parameters (environment, task): the orchestrator's side is ready before
theirs.

- iiwa_circle: ``consistent`` tracks like ``conventional`` (the joint impedance acts in
  the null space only) while holding the weighted joint (joint 3) tighter.
- panda_circle / panda_circle_drives: gravity compensated by the controller or by the
  drives tracks alike.
"""

import pytest

from ric_bringup.orchestrator import run
from ric_controller.node import controller_params
from ric_sim.node import SIM_PARAMS

READY = ("environment" in {s.name for s in SIM_PARAMS}
         and "task" in {s.name for s in controller_params()})
pytestmark = pytest.mark.skipif(not READY, reason="the nodes do not declare the scenario "
                                                  "parameters (environment, task) yet")


def _run(tmp_path, name, mode):
    m = run(scenario=name, mode=mode, out=tmp_path / f"{name}-{mode}", low_latency=False)
    assert m["healthy"], m["health_problems"]
    assert m["stable"]
    return m


def test_consistent_tracks_like_conventional_and_holds_the_elbow_tighter(tmp_path):
    conv = _run(tmp_path, "iiwa_circle", "conventional")
    cons = _run(tmp_path, "iiwa_circle", "consistent")
    for key in ("position_error_max_mm", "orientation_error_max_deg"):
        assert cons[key] == pytest.approx(conv[key], rel=0.25, abs=0.2), key
    joint = "lbr_iiwa_joint_3"
    assert list(cons["posture_error_max_deg"]) == [joint]
    assert cons["posture_error_max_deg"][joint] < conv["posture_error_max_deg"][joint]


def test_the_panda_tracks_alike_whoever_compensates_gravity(tmp_path):
    own = _run(tmp_path, "panda_circle", "consistent")
    drives = _run(tmp_path, "panda_circle_drives", "consistent")
    for key in ("position_error_max_mm", "orientation_error_max_deg"):
        assert drives[key] == pytest.approx(own[key], rel=0.25, abs=0.2), key
