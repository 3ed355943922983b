"""The scenarios end to end (lockstep, over ROS), asserting physics against the scenario's
own numbers, not recorded results. Skipped until the simulator and the controller declare
the scenario parameters (environment, task): the orchestrator's side is ready before
theirs.

- iiwa_wall: at rest the normal force is K_e along the wall's normal times the 10 mm the
  target lies behind the surface (the metric ``contact.expected_force_n``), within 5 %,
  without chatter (std below 1 % of it) and without a loss of contact.
- iiwa_elbow_push: the push is applied and published as the scenario says (20 N on the
  elbow link, 1.0-2.0 s); with ``consistent`` the arm is back at θ_d within 2 s of the
  release. (The bound on the end-effector's motion is still to be derived: see
  docs/scenarios.md.)

The circle scenarios (iiwa_circle, panda_circle, panda_circle_drives): see
test_scenario_circles_e2e.py.
"""

import pytest

from ric_bringup.orchestrator import run
from ric_controller.node_params import controller_params
from ric_sim.node_params import SIM_PARAMS

READY = ("environment" in {s.name for s in SIM_PARAMS}
         and "task" in {s.name for s in controller_params()})
pytestmark = pytest.mark.skipif(not READY, reason="the nodes do not declare the scenario "
                                                  "parameters (environment, task) yet")


def _run(tmp_path, name, mode):
    m = run(scenario=name, mode=mode, out=tmp_path / f"{name}-{mode}", low_latency=False)
    assert m["healthy"], m["health_problems"]
    assert m["stable"]
    return m


def test_the_probe_presses_the_wall_with_the_force_the_target_asks_for(tmp_path):
    c = _run(tmp_path, "iiwa_wall", "consistent")["contact"]
    assert c["expected_force_n"] > 1.0
    assert c["force_mean_n"] == pytest.approx(c["expected_force_n"], rel=0.05)
    assert c["force_std_n"] < 0.01 * c["expected_force_n"]
    assert c["losses"] == 0


def test_the_elbow_push_is_applied_and_the_arm_comes_back(tmp_path):
    d = _run(tmp_path, "iiwa_elbow_push", "consistent")["disturbance"]
    assert d["link"] == "lbr_iiwa_link_4"
    assert d["peak_force_n"] == pytest.approx(20.0)
    assert d["start_s"] == pytest.approx(1.0, abs=2e-3)
    assert d["end_s"] == pytest.approx(2.0, abs=2e-3)
    assert d["posture_deviation_max_deg"] > 0.5  # the elbow yielded
    assert d["recovery_s"] <= 2.0
