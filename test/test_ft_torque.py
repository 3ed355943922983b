"""``ft.use_torque``: the F/T sensor's torque reaches the pose task's law as the moment of
F_ext about the end-effector point. Checked against Pinocchio's placements of the
sensor and the end-effector computed here (not through the controller's model), against
the law called with that wrench, and end to end in an in-process press on the wall."""

import numpy as np
import pinocchio as pin
import pytest

from ric_bringup.running.inproc import build
from ric_bringup.running.scenarios import prepare_config
from ric_controller.core import ERR_USE_TORQUE, check_params
from ric_controller.ft_sensor import GRAVITY
from ric_controller.law import ControlState, compute_torque

# a sensor at the flange, 70 mm behind the end-effector point (the probe's centre): a
# wrench may come in any link frame of the URDF
SENSOR = "lbr_iiwa_link_7"
F_S = np.array([3.0, -4.0, 12.0])  # a reading in the sensor's frame [N]
T_S = np.array([0.3, 0.5, -0.2])  # [Nm], about the sensor's origin


def cores(**ctl):
    """The iiwa_wall scenario's cores, the controller's parameters ``ctl`` over it."""
    cfg = prepare_config(
        scenario="iiwa_wall", params={"ric_controller": {"force_filter_tau_s": 0.0, **ctl}}
    )
    sim, _, core, params = build(cfg)
    return sim, core, params


@pytest.fixture(scope="module")
def placements():
    """(R_s, o_s, p_ee) at the initial posture, from Pinocchio and the world's URDF text."""
    sim, core, params = cores()
    try:
        model = pin.buildModelFromXML(sim.world.config.urdf_text)
        data = model.createData()
        q = pin.neutral(model)
        for name, v in zip(sim.world.joint_names, sim.state.q):
            q[model.idx_qs[model.getJointId(name)]] = v
        pin.framesForwardKinematics(model, data, q)
        s = data.oMf[model.getFrameId(SENSOR)]
        e = data.oMf[model.getFrameId(params["ee_link"])]
        return s.rotation.copy(), s.translation.copy(), e.translation.copy(), sim.state.q.copy()
    finally:
        sim.world.close()


def test_the_moment_is_the_sensors_torque_carried_to_the_end_effector_point(placements):
    R, o_s, p_ee, q = placements
    mass, com = 0.4, np.array([0.01, -0.02, 0.03])
    sim, core, _ = cores(**{"ft.use_torque": True, "tool.mass": mass, "tool.com": com.tolist()})
    sim.world.close()
    # the reading: the contact, plus the tool held up (in the sensor frame)
    f_tool = -mass * R.T @ GRAVITY
    core.add_wrench(7, SENSOR, F_S + f_tool, T_S + np.cross(com, f_tool))
    force = core.paired_force(7, q)
    f_w = R @ F_S
    np.testing.assert_allclose(force, f_w, rtol=0, atol=1e-12)
    np.testing.assert_allclose(core.moment, R @ T_S + np.cross(o_s - p_ee, f_w), rtol=0, atol=1e-12)
    # the lever arm counts here: 70 mm from the flange to the probe's centre
    assert np.linalg.norm(o_s - p_ee) == pytest.approx(0.07, abs=0.01)
    # a wrench in the world frame: its torque is about the world's origin (ROS's
    # WrenchStamped: about its frame's origin), carried to p the same way
    f_tool_w = -mass * GRAVITY  # the tool held up, read in the world frame
    core.add_wrench(8, "world", F_S + f_tool_w, T_S + np.cross(com, f_tool_w))
    np.testing.assert_allclose(core.paired_force(8, q), F_S, rtol=0, atol=1e-12)
    np.testing.assert_allclose(core.moment, T_S + np.cross(-p_ee, F_S), rtol=0, atol=1e-12)


def test_the_law_takes_the_wrench_with_its_moment_and_without_it_takes_none(placements):
    R, o_s, p_ee, q = placements
    dq = np.zeros_like(q)
    for use in (True, False):
        sim, core, _ = cores(**{"ft.use_torque": use, "tool.mass": 0.0})
        sim.world.close()
        core.add_wrench(0, SENSOR, F_S, T_S)
        step = core.step(0, q, dq)
        f_w = R @ F_S
        want_m = R @ T_S + np.cross(o_s - p_ee, f_w) if use else np.zeros(3)
        np.testing.assert_allclose(step.force, f_w, rtol=0, atol=1e-12)
        # the first sample of a low-pass with tau 0 is the sample itself
        np.testing.assert_allclose(step.moment, want_m, rtol=0, atol=1e-12)
        f_ext = np.concatenate((step.force, step.moment)) if use else step.force
        parts = compute_torque(
            ControlState(q, dq, f_ext), step.target, core.gains, core.model, core.task
        )
        np.testing.assert_allclose(step.parts.tau, parts.tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(step.parts.f_task[3:], want_m, rtol=0, atol=1e-12)


def test_a_task_without_rotation_refuses_the_torque_naming_it():
    sim, core, params = cores()
    sim.world.close()
    from ric_controller.node_params import controller_params

    specs = {s.name: s for s in controller_params(core.model.m)}
    for task, kind in (("position", "hold"), ("polar", "crank")):
        p = {**params, "ft.use_torque": True, "task": task, "trajectory.kind": kind}
        p.update({k: params[k][:3] for k in ("M_e", "B_e", "K_e")} if task == "position" else {})
        errors = dict(check_params(specs, p))
        assert errors.get("ft.use_torque") == ERR_USE_TORQUE.format(task=task), errors


TILTED = np.array([-1.0, 0.0, 1.0]) / np.sqrt(2)  # the wall's normal, 45 deg off the press


def tilted_press(tmp_path, use_torque):
    """The iiwa_wall press on a wall tilted 45 deg through the same surface point, the
    target 10 mm behind it along its normal; ``consistent`` (the task loop is the target
    impedance): its metrics and the moments it published."""
    from ric_bringup import run
    from ric_bringup.record.recording import deserialize, read_recording

    point = np.array([0.7808, 0.0, 0.3741])  # the scenario's wall.point
    target = point + (0.02 - 0.010) * TILTED  # the probe's centre: radius less 10 mm
    out = tmp_path / f"torque_{use_torque}"
    m = run(
        scenario="iiwa_wall",
        transport="inproc",
        mode="consistent",
        out=out,
        params={
            "ric_controller": {"ft.use_torque": use_torque},
            "ric_sim": {"wall.normal": TILTED.tolist()},
            "ric_run": {"target_pose.position": target.tolist()},
        },
    )
    topics, _ = read_recording(out)
    moments = np.array(
        [
            [w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z]
            for _, w in deserialize(topics, "/ric_controller/force")
        ]
    )
    return m, moments


def test_on_a_tilted_wall_the_friction_torque_taken_closes_the_press_to_k_e_times_the_depth(
    tmp_path,
):
    """On a tilted wall the probe slides a little as it loads, then friction holds it: a
    torque about the probe's centre (the end-effector point) that the force alone does not
    carry. Left out, the rotational coupling M_e Λ⁻¹ (0, τ) shifts the force at rest by
    several per cent; taken (ft.use_torque), the press is K_e x 10 mm to within 1 %."""
    with_torque, moments = tilted_press(tmp_path, True)
    without, none = tilted_press(tmp_path, False)
    for m in (with_torque, without):
        assert m["stable"] and m["healthy"] and m["contact"]["losses"] == 0, m["health_problems"]
    asked = with_torque["contact"]["expected_force_n"]
    assert asked == pytest.approx(10.0, rel=1e-6)
    assert with_torque["contact"]["force_mean_n"] == pytest.approx(asked, rel=0.01)
    assert abs(without["contact"]["force_mean_n"] / asked - 1) > 0.03, without["contact"]
    # taken and published: nonzero while in contact; zero on the topic without it
    assert np.all(np.isfinite(moments)) and np.abs(moments[-100:]).max() > 1e-3
    assert not np.any(none)
