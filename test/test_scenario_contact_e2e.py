"""The contact and disturbance scenarios end to end (lockstep, in one process: the same
run as over ROS, bit for bit, test_inproc_arms.py), asserting physics derived from the
scenario's own parameters, not recorded results (docs/scenarios.md gives the derivations
and the three modes' tables).

- iiwa_wall: at rest the normal force is K_e along the wall's normal times the 10 mm the
  target lies behind the surface, within 5 %, without chatter and without a loss of
  contact.
- ``ric`` at the wall: its force at rest differs from that by the normal part of the leak
  M_e J M⁻¹ τ_joint (computed from the recorded torques), a 0.6 % the 5 % admit.
- the tool's weight: pressing down on a floor, the probe's weight lies along the normal;
  only with ``tool.mass`` = the probe's mass does the controller take it out of the
  F/T reading, so that the force at rest is the one the target asks for.
- iiwa_elbow_push: the push is applied as the scenario says, the end-effector deflects by
  the amount the impedance's response to the push's acceleration J M⁻¹ J_elᵀ f predicts,
  the elbow yields and the arm is back at θ_d within 2 s of the release.
"""

import numpy as np
import pinocchio as pin
import pytest

import ric_msgs_py as contract
from ric_bringup.analysis.metrics import chatter
from ric_bringup.analysis.run_metrics import run
from ric_bringup.config import node_params
from ric_bringup.running.scenarios import prepare_config
from ric_controller.node import model_from_params, shared_params


def _run(tmp_path, name, mode, params=None):
    # in one process: the physics is the subject, and the in-process run is the ROS run bit
    # for bit (test_inproc_arms.py: iiwa_wall, its contact, probe and disturbance)
    m = run(
        scenario=name, mode=mode, out=tmp_path / f"{name}-{mode}", transport="inproc", params=params
    )
    assert m["healthy"], m["health_problems"]
    assert m["stable"]
    return m


def _controller(name):
    """The scenario's controller parameters and its robot model (as the node builds it)."""
    ctl = node_params(prepare_config(scenario=name), "ric_controller")
    shared = {s.name: ctl.get(s.name, s.default) for s in shared_params()}
    return ctl, model_from_params(shared)


def _no_chatter(c):
    # A chattering contact bounces: its force swings by about its mean, down to zero, at
    # every reversal. At rest it must move by less than 1 % of the force (std), swing
    # less than 2 % peak to peak, and never reverse by more than 1 % of it.
    assert c["force_std_n"] < 0.01 * c["expected_force_n"]
    assert c["force_ptp_n"] < 0.02 * c["expected_force_n"]
    assert c["force_reversals"] == 0


def test_chatter_counts_the_swings_of_a_bouncing_contact_not_the_ripple():
    t = np.arange(1000) * 1e-3
    bounce = chatter(10.0 + 5.0 * np.sin(2 * np.pi * 5.0 * t))  # 5 Hz: 10 reversals
    assert bounce["force_reversals"] == 10
    assert bounce["force_ptp_n"] == pytest.approx(10.0, rel=1e-3)
    assert chatter(10.0 + 1e-6 * np.sin(2 * np.pi * 50.0 * t))["force_reversals"] == 0


def test_the_probe_presses_the_wall_with_the_force_the_target_asks_for(tmp_path):
    c = _run(tmp_path, "iiwa_wall", "consistent")["contact"]
    ctl, _ = _controller("iiwa_wall")
    assert c["expected_force_n"] == pytest.approx(ctl["K_e"][0] * 0.010)  # 10 mm deep
    assert c["force_mean_n"] == pytest.approx(c["expected_force_n"], rel=0.05)
    _no_chatter(c)
    assert c["losses"] == 0


def _series(out):
    from ric_bringup.record.monitor import DISTURBANCE, STEP_TOPICS, series_from_messages
    from ric_bringup.record.recording import deserialize, read_recording

    topics, _ = read_recording(out)
    return series_from_messages(
        {t: deserialize(topics, t) for t in (*STEP_TOPICS, contract.DIAGNOSTICS, DISTURBANCE)}
    )


def test_ric_presses_with_the_target_force_less_the_normal_part_of_its_leak(tmp_path):
    # At rest (dẊ = dẌ = 0) ric's closed loop is K_e dX = -F_ext + M_e J M⁻¹ τ_joint: the
    # projection of eq. (16) is not dynamically consistent, so τ_joint reaches the task.
    c = _run(tmp_path, "iiwa_wall", "ric")["contact"]
    ctl, model = _controller("iiwa_wall")
    sim = node_params(prepare_config(scenario="iiwa_wall"), "ric_sim")
    s = _series(tmp_path / "iiwa_wall-ric")
    t = model.evaluate(s["q"][-1], np.zeros(model.m))
    assert s["torque_t"][-1] == s["state_t"][-1] == s["task_t"][-1]
    leak = np.asarray(ctl["M_e"]) * (np.vstack((t.J, t.J_w)) @ t.Minv @ s["tau_joint"][-1])
    n = -np.asarray(sim["wall.normal"]) / np.linalg.norm(sim["wall.normal"])  # into it
    F = (-np.asarray(ctl["K_e"]) * s["dx"][-1] + leak)[:3]  # on the wall, at rest
    assert abs(leak[:3] @ n) > 0.03  # 0.062 N: there is a leak, and it is seen
    assert c["force_mean_n"] == pytest.approx(F @ n, abs=0.005)
    assert c["force_mean_n"] == pytest.approx(c["expected_force_n"], rel=0.05)
    assert c["losses"] == 0


# The floor: from (0, 50, 0, -70, 0, 60, 0) deg the probe points straight down, its centre
# at (0.6681, 0, 0.2790) m; the floor's surface 30 mm below its front (normal +z), the
# target 10 mm below the surface. A 0.5 kg tool: its weight (4.9 N) along the normal.
FLOOR_POINT = [0.6681, 0.0, 0.2290]
FLOOR = {
    "/**": {"initial_joint_angles_deg": [0.0, 50.0, 0.0, -70.0, 0.0, 60.0, 0.0], "probe.mass": 0.5},
    "ric_sim": {"wall.point": FLOOR_POINT, "wall.normal": [0.0, 0.0, 1.0]},
    "ric_controller": {"tool.mass": 0.5, "tool.com": [0.0, 0.0, 0.0]},
    "ric_run": {
        "target_pose.position": [0.6681, 0.0, 0.2390],
        "target_pose.orientation": [0.0, 1.0, 0.0, 0.0],
    },
}


def test_the_tool_weight_along_the_normal_is_taken_out_of_the_contact_force(tmp_path):
    # The sensor reads F_ext - m R^T g: the flange also holds the probe up. Taken as F_ext,
    # the weight would be a force the impedance answers: at rest the contact force would
    # be off by (I - M_e Λ⁻¹) m g, 2.7 N (27 %) here (Λ_zz = 5.8 kg, M_e = 2 kg).
    c = _run(tmp_path, "iiwa_wall", "consistent", FLOOR)["contact"]
    assert c["expected_force_n"] == pytest.approx(10.0, rel=1e-3)
    assert c["force_mean_n"] == pytest.approx(c["expected_force_n"], rel=0.05)
    _no_chatter(c)


def push_deflection(name):
    """The end-effector's quasi-static deflection (6,) [m, rad] under the scenario's push
    at its initial posture, with an exact model: the push f on the link's origin
    accelerates the end-effector by a = J M⁻¹ J_elᵀ f in every mode (the F/T sensor does
    not see it), and the closed loop M_e dẌ + B_e dẊ + K_e dX = M_e a (+ the leak
    M_e J M⁻¹ τ_joint of ``ric``) settles at dX = K_e⁻¹ M_e a. Critically damped, each
    coordinate's response to a step of a rises to that value without overshoot."""
    ctl, model = _controller(name)
    sim = node_params(prepare_config(scenario=name), "ric_sim")
    q = np.radians(ctl["initial_joint_angles_deg"])
    t = model.evaluate(q, np.zeros(model.m))
    pm, data = model.model, model.data
    pin.computeJointJacobians(pm, data, q)
    pin.framesForwardKinematics(pm, data, q)
    J_el = pin.getFrameJacobian(
        pm, data, pm.getFrameId(sim["disturbance.link"]), pin.LOCAL_WORLD_ALIGNED
    )[:3]
    a = np.vstack((t.J, t.J_w)) @ t.Minv @ J_el.T @ np.asarray(sim["disturbance.force"])
    return np.asarray(ctl["M_e"]) * a / np.asarray(ctl["K_e"])


def test_the_elbow_push_moves_the_hand_as_the_impedance_predicts_and_the_arm_comes_back(tmp_path):
    m = _run(tmp_path, "iiwa_elbow_push", "consistent")
    d = m["disturbance"]
    assert d["link"] == "lbr_iiwa_link_4"
    assert d["peak_force_n"] == pytest.approx(20.0)
    assert d["start_s"] == pytest.approx(1.0, abs=2e-3)
    assert d["end_s"] == pytest.approx(2.0, abs=2e-3)
    # the hand: the impedance's answer to the push's acceleration (0.98 mm); the elbow's
    # yield of 0.46 deg changes M and J by too little to move it by 5 %
    bound = np.linalg.norm(push_deflection("iiwa_elbow_push")[:3]) * 1e3
    assert d["position_error_max_mm"] == pytest.approx(bound, rel=0.05)
    # the elbow yields (it moves 0.002 mm in the second before the push) and comes back
    assert d["link_displacement_max_mm"] > 0.5
    assert d["recovery_fraction_s"] <= 2.0
    assert d["recovery_s"] <= 2.0
    assert m["posture_error_final_deg"]["lbr_iiwa_joint_3"] < 0.01
