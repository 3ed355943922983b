"""``ric run --transport inproc`` is the lockstep ROS run, bit for bit, for a 7-DOF arm
too (issue 19 point 1), a scenario's target pose included.

Each case runs over ROS (two node processes, DDS) and in one process, and compares the
two recordings and metrics as test_inproc.py does for the paper's crank:

- ``iiwa_circle``: the iiwa's pose task (l = 6 on m = 7) drawing its circle, free space;
- ``iiwa_wall``: the whole scenario as ``ric run --scenario iiwa_wall`` runs it: the
  probe held, then moved by the scenario's target pose (at 0.5 s) into the wall and
  pressing there. Both runs send the target at the start stamped 0.5 s, and the
  controller starts its move at the state of that stamp however late the message came
  (ControllerCore.target_pose), so the ROS run is the same bytes all along;
- ``iiwa_wall_press``: the iiwa_wall scenario's probe pushed into the wall by a circle
  (no target pose), with what the crank never has: the wrench of the probe's F/T joint
  in the probe's frame (noisy), the tool's weight taken off it, the elbow pushed by a
  disturbance (recorded on /ric_sim/disturbance) and one step of measurement delay.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_inproc import assert_same_bytes, run_both, same_metrics

import ric_msgs_py as contract
from ric_bringup.analysis.run_metrics import run
from ric_bringup.record.monitor import DISTURBANCE, STEP_TOPICS, TARGET_POSE
from ric_bringup.record.recording import deserialize, read_recording
from ric_bringup.running.scenarios import scenario_names

CASES = {
    "iiwa_circle": {"scenario": "iiwa_circle", "mode": "consistent", "duration": 1.5},
    "iiwa_wall": {"scenario": "iiwa_wall"},  # its mode (ric), its 4 s, its target
    "iiwa_wall_press": {
        "scenario": "iiwa_wall",
        "mode": "consistent",
        "duration": 1.2,
        "params": {
            "ric_run": {"target_pose.at_s": -1.0},
            # a 30 mm circle in the x-z plane: its far point is 30 mm
            # behind the wall's surface (the probe starts 30 mm in front)
            "ric_controller": {
                "trajectory.kind": "circle",
                "trajectory.t_f": 1.0,
                "circle.centre_offset": [0.03, 0.0, 0.0],
                "circle.normal": [0.0, 1.0, 0.0],
            },
            "ric_sim": {
                "disturbance.link": "lbr_iiwa_link_4",
                "disturbance.force": [0.0, 10.0, 0.0],
                "disturbance.start_s": 0.2,
                "disturbance.duration_s": 0.4,
                "perturb.delay_steps": 1,
                "ft.noise_std": 0.05,
                "ft.seed": 7,
            },
        },
    },
}


@pytest.fixture(scope="module", params=list(CASES))
def both(request, tmp_path_factory):
    return request.param, *run_both(request, tmp_path_factory, CASES[request.param])


def test_every_state_command_and_controller_quantity_is_the_same_bytes(both):
    case, ros, inproc = both
    a, _ = read_recording(ros["recording"])
    b, _ = read_recording(inproc["recording"])
    steps = ros["steps"]
    assert steps >= 1000 and ros["healthy"] and ros["missed_deadlines"] == 0
    topics = STEP_TOPICS + ((DISTURBANCE,) if case == "iiwa_wall_press" else ())
    assert_same_bytes(a, b, topics, steps)


def test_the_metrics_are_the_same_but_those_of_the_wall_clock(both):
    _, ros, inproc = both
    same = same_metrics(ros, inproc)
    assert "position_error_max_mm" in same and "orientation_error_max_deg" in same


def test_the_press_case_goes_through_the_contact_the_probe_and_the_disturbance(both):
    """The second case is worth its runs only if the probe touches the wall (its F/T
    joint's wrench, in its own frame, reaches the law) and the elbow is pushed."""
    case, _, inproc = both
    if case != "iiwa_wall_press":
        pytest.skip("the free-space circle")
    topics, _ = read_recording(inproc["recording"])
    wrenches = deserialize(topics, contract.WRENCH)
    assert {m.header.frame_id for _, m in wrenches} == {"ric_probe"}
    force = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in wrenches])
    assert np.max(np.linalg.norm(force, axis=1)) > 10.0  # pressed: K_e x tens of mm
    pushes = [m.wrench.force.y for _, m in deserialize(topics, DISTURBANCE)]
    assert max(pushes) == 10.0 and min(pushes) == 0.0
    assert inproc["contact"]["start_s"] < 1.0


def _x_d(topics) -> dict:
    """{stamp ns: X_d (6,)} of a recording's task state (first message per stamp)."""
    out = {}
    for _, m in deserialize(topics, contract.CONTROLLER_TOPICS["task_state"]):
        out.setdefault(contract.stamp_to_ns(m.header.stamp), np.array(m.position[6:12]))
    return out


def test_the_target_pose_of_a_scenario_starts_its_move_at_its_time(both):
    """iiwa_wall's target (at 0.5 s), sent at the start by both runs, stamped at its time
    (the same message in both recordings): X_d holds the initial pose exactly up to the
    state at 0.5 s, where the move starts at rest, and moves toward the wall from the
    next state on; the probe then touches the wall."""
    case, ros, inproc = both
    if case != "iiwa_wall":
        pytest.skip("no target pose")
    a, _ = read_recording(ros["recording"])
    b, _ = read_recording(inproc["recording"])
    # (compared as messages: the serializers leave the alignment padding after the
    # frame's name as it was in memory)
    sent = [m for _, m in deserialize(b, TARGET_POSE)]
    assert len(sent) == 1 and [m for _, m in deserialize(a, TARGET_POSE)] == sent
    target = sent[0]
    at = contract.stamp_to_ns(target.header.stamp)
    assert at == 500_000_000
    p = target.pose.position
    assert (p.x, p.y, p.z) == (0.7708, 0.0, 0.3741)
    x_d = _x_d(b)
    held = [x_d[k] for k in sorted(x_d) if k <= at]
    assert len(held) == 501 and all(np.array_equal(x, held[0]) for x in held)
    assert x_d[at + 1_000_000][0] > held[0][0]  # toward the wall (+x)
    assert 0.5 < inproc["contact"]["start_s"] < 2.5


@pytest.mark.parametrize("scenario", scenario_names())
def test_every_scenario_runs_in_process_and_records_what_its_simulator_publishes(
    tmp_path, scenario
):
    """Each scenario's in-process run records the simulator node's /joint_states (its
    joints: controlled, held, crank), its wrench in the sensor's frame and, with a
    disturbance, /ric_sim/disturbance; every state is answered."""
    from ric_bringup.running.inproc import build
    from ric_bringup.running.orchestrator import prepare_config
    from ric_sim.node import state_names

    m = run(scenario=scenario, out=tmp_path, transport="inproc", duration=0.1)
    assert m["complete"] and m["steps"] == 100 and m["missed_deadlines"] == 0
    sim, sim_p, _, _ = build(prepare_config(scenario=scenario))
    try:
        names, frame = state_names(sim.world), sim.world.wrench_frame
    finally:
        sim.world.close()
    topics, _ = read_recording(m["recording"])
    states = deserialize(topics, contract.JOINT_STATES)
    assert len(states) == 101 and all(list(s.name) == names for _, s in states)
    assert {w.header.frame_id for _, w in deserialize(topics, contract.WRENCH)} == {frame}
    pushed = deserialize(topics, DISTURBANCE) if DISTURBANCE in topics else []
    assert len(pushed) == (101 if sim_p["disturbance.link"] else 0)
