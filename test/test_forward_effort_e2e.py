"""End to end over the ros2_control command interface: `ric run --realtime` with both
nodes on command_interface forward_effort (std_msgs/Float64MultiArray on
/effort_controller/commands, no stamps) runs the paper's experiment and reaches the
paper's joint excursions.

Tolerance, and why: the lockstep run is deterministic (0.62, 64.47, 67.93, 0.52 deg);
realtime is not: the simulator applies the newest command on each tick (the answer to
the current state when it came within the period; an older one where a deadline was
missed), and on a loaded machine misses some deadlines and the controller skips some
states. Measured here at 500 Hz with the machine holding the rate,
the excursions matched the lockstep ones to 0.01 deg. On the normal scheduler with the
machine loaded by other work (load average 8 on 2 cores) the loop misses a quarter to a
half of its deadlines and the arm no longer tracks (tens of degrees off): so the nodes
run as a real-time loop runs, each on a CPU of its own at SCHED_FIFO priority, and then
missed none at that load. The bounds are those that tell RIC
from the other two laws, not the noise of one machine: joints 1 and 4 (weight 50) below
2 deg as in test_e2e (the dynamically consistent law moves them 12.9 and 5.0 deg, the
conventional one 27.8 and 20.3), joints 2 and 3 within 3 deg of the paper's (the
consistent law is 27 and 19 deg away). The run's health is the machine's say (exit 0 or
3); the physics is asserted, not the health.

The second run is the controller as on hardware: use_sim_time false and no /clock at all
(the simulator's publish_clock off), so the states' stamps, from the simulator's clock as
from a driver's, are the only time.
"""

import json

import pytest
import yaml
from conftest import CONFIG
from test_run_health import RicRun

import ric_msgs_py as contract
from ric_bringup.running.orchestrator import node_cpus

RATE_HZ = 500.0  # a rate this 2-core machine holds in realtime while other tests run
PAPER_DEG = {"joint1": 0.62, "joint2": 64.47, "joint3": 67.93, "joint4": 0.52}


def forward_config(tmp_path, driver_clock=False):
    cfg = yaml.safe_load((CONFIG / "crank_task.yaml").read_text())
    sim, ctl = cfg["ric_sim"]["ros__parameters"], cfg["ric_controller"]["ros__parameters"]
    # an effort controller's own joint order, not the URDF's: the simulator stands for
    # that controller (its joints parameter), the controller sends in its order
    order = ["joint4", "joint3", "joint2", "joint1"]
    sim.update(rate_hz=RATE_HZ, command_interface="forward_effort", command_joints=order)
    ctl.update(command_interface="forward_effort", command_joints=list(order))  # no alias
    if driver_clock:
        sim["publish_clock"] = False
        ctl["use_sim_time"] = False
    # as a real-time control loop runs (and `ric bench realtime` runs the nodes): each
    # node on a CPU of its own, at SCHED_FIFO priority (a kernel that refuses it is said
    # in the node's log and the node runs on normally)
    cfg["/**"]["ros__parameters"]["rt_priority"] = 50
    # The guard off: where a realtime run misses deadlines its loop runs with their lag,
    # which at postures of the turn makes the paper's loop unstable (one step of lag at
    # 500 Hz: ric margin -576 1/s at 1.636 s), and the guard may then trip, rightly
    # (docs/safety.md). What is tested here is the command interface, as before.
    ctl["guard.enabled"] = False
    for node, values in node_cpus().items():
        cfg[node]["ros__parameters"].update(values)
    path = tmp_path / "forward.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.parametrize("driver_clock", [False, True], ids=["sim_time", "driver_clock"])
def test_realtime_run_over_forward_effort_reaches_the_papers_excursions(tmp_path, driver_clock):
    r = RicRun(tmp_path, "--realtime", "--config", str(forward_config(tmp_path, driver_clock)))
    try:
        code, out, err = r.finish(timeout=180)
    finally:
        r.kill()
    assert code in (0, 3), (code, out, err)  # completed, healthy or not
    m = r.metrics()
    params = yaml.safe_load((r.out / "params.yaml").read_text())
    assert params["ric_controller"]["ros__parameters"]["command_interface"] == "forward_effort"
    info = yaml.safe_load((r.out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"] for t in info["topics_with_message_count"]}
    assert contract.EFFORT_COMMANDS not in topics  # nothing went on /effort_commands
    # the command series is the torque sent, stamped by the state it answers
    assert m["samples"]["commands"] == m["samples"]["torques"], m["samples"]
    assert m["health"]["signals"]["answered_state_share"] > 0.5, m["health"]
    assert m["health"]["signals"]["skipped_state_share"] < 0.3, m["health"]
    assert m["crank_angle_final_deg"] == pytest.approx(360.0, abs=1.0)
    exc = m["joint_excursion_deg"]
    assert exc["joint1"] < 2.0 and exc["joint4"] < 2.0, exc
    for j in ("joint2", "joint3"):
        assert exc[j] == pytest.approx(PAPER_DEG[j], abs=3.0), exc
    # latency by the newest state published before each command: measured, finite
    lat = m["control_latency_us"]
    assert lat["n"] > 0.5 * m["steps"] and 0 < lat["p50"] <= lat["p99"], lat
    print(
        json.dumps(
            {
                "excursions_deg": exc,
                "latency_us": lat,
                "realtime_factor": m["realtime_factor"],
                "missed_deadlines": m["missed_deadlines"],
            }
        )
    )
