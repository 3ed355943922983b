"""Metrics of position / pose runs on synthetic recordings whose answers are known by
construction: the joint motion is made up, X_d is the forward kinematics of it moved by a
chosen error, the F/T reading is a chosen normal force seen in the probe's frame with the
probe's weight, and the disturbance a chosen window."""

import math

import numpy as np
import pinocchio as pin
import pytest

import ric_msgs_py as contract
from ric_bringup.analysis.metrics import (
    CONTACT_THRESHOLD_N,
    POSTURE_TOLERANCE_DEG,
    Kinematics,
    compute_metrics,
)
from ric_bringup.config import load_config
from ric_bringup.record.monitor import series_from_records
from ric_bringup.running.run_config import resolve
from ric_bringup.running.scenarios import scenario_path
from ric_controller.ft_sensor import GRAVITY
from ric_msgs_py.robot import PROBE_LINK

RATE_HZ = 1000.0
T = np.arange(3001) / RATE_HZ
NS = (T * 1e9).round().astype(int)


def scenario(name):
    """Every parameter of both nodes in the scenario ``name``, as a run resolves them."""
    params = resolve(load_config(scenario_path(name))).params()
    return params["ric_controller"], params["ric_sim"]


def joint_motion(ctl, amplitude_deg=5.0):
    """q (K, 7) [rad]: the initial posture, every joint swinging by ``amplitude_deg``."""
    q0 = np.radians(ctl["initial_joint_angles_deg"])
    swing = np.radians(amplitude_deg) * np.sin(2 * math.pi * 0.5 * T)[:, None]
    return q0 + swing * np.linspace(0.5, 1.0, len(q0))


def records(ctl, q, x_d, labels, ft=None, ft_frame=PROBE_LINK, push=None):
    names = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    m, l = len(names), len(labels)
    states = [(int(t), names, list(row), [0.0] * m, [1.0] * m) for t, row in zip(NS, q)]
    commands = [(int(t), names, [1.0] * m) for t in NS]
    task_names = [*labels, *(f"{n}_d" for n in labels), *(f"d{n}" for n in labels)]
    task = [
        (int(t), task_names, [*xd, *xd, *([0.0] * l)], [0.0] * 3 * l, [0.0] * 3 * l)
        for t, xd in zip(NS, x_d)
    ]
    sensor = [] if ft is None else [(int(t), list(w), ft_frame) for t, w in zip(NS, ft)]
    pushes = [] if push is None else [(int(t), list(w)) for t, w in zip(NS, push)]
    return series_from_records(states, commands, task, [], [], {}, sensor, pushes)


def fk(ctl, q, frame=None):
    kin = Kinematics(ctl, [f"lbr_iiwa_joint_{i}" for i in range(1, 8)])
    return kin.frames(q, frame or kin.shared["ee_link"])


def test_pose_errors_are_those_put_between_the_arm_and_x_d():
    ctl, sim = scenario("iiwa_circle")
    q = joint_motion(ctl)
    p, R = fk(ctl, q)
    # position error: a 3 mm offset along a fixed direction, 8 mm for 50 ms
    size = np.where((T > 1.0) & (T <= 1.05), 8e-3, 3e-3)
    u = np.array([1.0, 2.0, 2.0]) / 3.0
    p_d = p - size[:, None] * u
    # orientation error e = log(R R_dᵀ): 2 deg about a fixed axis, 5 deg at one stamp
    angle = np.radians(np.where(np.arange(len(T)) == 2000, 5.0, 2.0))
    axis = np.array([0.0, 0.6, 0.8])
    r_d = np.array([pin.log3(pin.exp3(-a * axis) @ Rk) for a, Rk in zip(angle, R)])
    s = records(ctl, q, np.hstack((p_d, r_d)), ["x", "y", "z", "rx", "ry", "rz"])
    m = compute_metrics(s, ctl, sim)
    assert m["task"] == "pose" and m["orientation_reference"] == "x_d"
    assert m["position_error_max_mm"] == pytest.approx(8.0, abs=1e-9)
    assert m["position_error_rms_mm"] == pytest.approx(np.sqrt(np.mean((size * 1e3) ** 2)))
    assert m["orientation_error_max_deg"] == pytest.approx(5.0, abs=1e-7)
    assert m["orientation_error_rms_deg"] == pytest.approx(
        np.sqrt(np.mean(np.degrees(angle) ** 2)), abs=1e-7
    )
    # joint excursions (today's key) and the weighted joint's posture error
    exc = np.degrees(np.abs(q - q[0]).max(axis=0))
    assert list(m["joint_excursion_deg"].values()) == pytest.approx(exc)
    err3 = np.degrees(q[:, 2] - np.radians(ctl["initial_joint_angles_deg"][2]))
    assert m["posture_error_max_deg"] == {"lbr_iiwa_joint_3": pytest.approx(np.abs(err3).max())}
    assert m["posture_error_final_deg"]["lbr_iiwa_joint_3"] == pytest.approx(abs(err3[-1]))
    assert math.isnan(m["crank_tracking_max_deg"]) and m["disturbance"] is None
    assert "contact" not in m


def test_a_position_task_reports_the_orientation_drift_from_the_start():
    ctl, sim = scenario("iiwa_circle")
    ctl = {**ctl, "task": "position", "M_e": [2.0] * 3, "B_e": [89.4] * 3, "K_e": [1000.0] * 3}
    q = joint_motion(ctl)
    p, R = fk(ctl, q)
    s = records(ctl, q, p, ["x", "y", "z"])
    m = compute_metrics(s, ctl, sim)
    drift = [np.degrees(np.linalg.norm(pin.log3(Rk @ R[0].T))) for Rk in R]
    assert m["position_error_max_mm"] == pytest.approx(0.0, abs=1e-9)
    assert m["orientation_reference"] == "initial"
    assert m["orientation_error_max_deg"] == pytest.approx(max(drift))
    assert max(drift) > 1.0  # the joints' swing turned the hand: there is a drift to see


def wall_reading(ctl, sim, q, fn):
    """The F/T reading (probe frame) of a normal force ``fn`` (K,) into the wall."""
    _, R = fk(ctl, q, PROBE_LINK)
    n = np.array(sim["wall.normal"])
    along = np.cross(n, [0.0, 0.3, 0.4])  # some friction along the surface
    F_ext = -fn[:, None] * n + along
    f = np.einsum("kji,kj->ki", R, F_ext - ctl["probe.mass"] * GRAVITY)  # Rᵀ(F_ext − m g)
    return np.hstack((f, np.zeros_like(f)))


@pytest.mark.parametrize("normal", [None, [0.0, 0.0, 1.0]], ids=["wall", "floor"])
def test_the_contact_force_is_the_normal_force_the_probe_presses_with(normal):
    """The scenario's wall (the probe's weight across the normal), and a floor (the
    weight along it: the reading holds the probe up, F_ext = R f + m g)."""
    ctl, sim = scenario("iiwa_wall")
    sim = {**sim, "wall.normal": normal or sim["wall.normal"]}
    q = joint_motion(ctl, amplitude_deg=0.5)
    p, R = fk(ctl, q)
    # out of contact for 1 s, a ramp to 10 N, one 4 ms loss of contact, 10 N ± 0.2 N
    fn = np.clip((T - 1.0) / 0.2, 0.0, 1.0) * 10.0 + 0.2 * np.sin(2 * math.pi * 7 * T) * (T > 1.2)
    fn[(T > 1.5) & (T <= 1.504)] = 0.0
    r = np.array([pin.log3(Rk) for Rk in R])
    # X_d: the probe's front 10 mm behind the surface (x_d = wall + (radius − 10 mm) n)
    n = np.array(sim["wall.normal"])
    x_d = np.tile(np.array(sim["wall.point"]) + (ctl["probe.radius"] - 0.010) * n, (len(T), 1))
    s = records(
        ctl,
        q,
        np.hstack((x_d, r)),
        ["x", "y", "z", "rx", "ry", "rz"],
        ft=wall_reading(ctl, sim, q, fn),
    )
    c = compute_metrics(s, ctl, sim)["contact"]
    last = T >= T[-1] - 1.0 + 1e-9
    assert c["force_mean_n"] == pytest.approx(fn[last].mean(), abs=1e-9)
    assert c["force_std_n"] == pytest.approx(fn[last].std(), abs=1e-9)
    assert c["force_min_n"] == pytest.approx(0.0, abs=1e-9)
    assert c["losses"] == 1
    first = T[np.argmax(fn > CONTACT_THRESHOLD_N)]
    assert c["start_s"] == pytest.approx(first)
    assert c["expected_force_n"] == pytest.approx(1000.0 * 0.010)


def test_a_reading_in_the_world_frame_of_a_massless_tool_is_taken_as_it_is():
    ctl, sim = scenario("iiwa_wall")
    ctl = {**ctl, "probe.parent_link": "", "ee_link": "lbr_iiwa_link_7"}
    q = joint_motion(ctl, amplitude_deg=0.5)
    p, R = fk(ctl, q)
    n = np.array(sim["wall.normal"])
    ft = np.tile(np.concatenate((-7.0 * n, np.zeros(3))), (len(T), 1))
    s = records(
        ctl,
        q,
        np.hstack((p, [pin.log3(Rk) for Rk in R])),
        ["x", "y", "z", "rx", "ry", "rz"],
        ft=ft,
        ft_frame=contract.WORLD_FRAME,
    )
    c = compute_metrics(s, ctl, sim)["contact"]
    assert c["force_mean_n"] == pytest.approx(7.0) and c["losses"] == 0


def test_the_disturbance_window_and_the_recovery_after_it():
    ctl, sim = scenario("iiwa_elbow_push")
    q0 = np.radians(ctl["initial_joint_angles_deg"])
    # joint 3 swings out 5 deg while pushed (1-2 s), then decays with 0.1 s: back within
    # the tolerance 0.1 s · ln(5 / tolerance) after the release
    dev = np.where((T > 1.0) & (T <= 2.0), 5.0, 0.0) + np.where(
        T > 2.0, 5.0 * np.exp(-(T - 2.0) / 0.1), 0.0
    )
    q = np.tile(q0, (len(T), 1))
    q[:, 2] += np.radians(dev)
    p, R = fk(ctl, q)
    size = np.where((T > 1.0) & (T <= 2.0), 4e-3, 1e-3)  # the hand held 4 mm off
    push = np.zeros((len(T), 6))
    push[(T >= 1.0) & (T < 2.0), 1] = 20.0
    s = records(
        ctl,
        q,
        np.hstack((p - size[:, None] * [0.0, 1.0, 0.0], [pin.log3(Rk) for Rk in R])),
        ["x", "y", "z", "rx", "ry", "rz"],
        push=push,
    )
    d = compute_metrics(s, ctl, sim)["disturbance"]
    assert d["link"] == "lbr_iiwa_link_4"
    assert (d["start_s"], d["end_s"]) == pytest.approx((1.0, 1.999))
    assert d["peak_force_n"] == pytest.approx(20.0)
    assert d["position_error_max_mm"] == pytest.approx(4.0)
    assert d["posture_deviation_max_deg"] == pytest.approx(5.0)
    back = 2.0 + 0.1 * math.log(5.0 / POSTURE_TOLERANCE_DEG)
    assert d["recovery_s"] == pytest.approx(back - 1.999, abs=1.5e-3)


def test_a_posture_never_recovered_says_so():
    ctl, sim = scenario("iiwa_elbow_push")
    q = np.tile(np.radians(ctl["initial_joint_angles_deg"]), (len(T), 1))
    q[T > 1.0, 2] += np.radians(2.0)  # pushed away and left there
    p, R = fk(ctl, q)
    push = np.zeros((len(T), 6))
    push[(T >= 1.0) & (T < 2.0), 1] = 20.0
    s = records(
        ctl,
        q,
        np.hstack((p, [pin.log3(Rk) for Rk in R])),
        ["x", "y", "z", "rx", "ry", "rz"],
        push=push,
    )
    assert math.isnan(compute_metrics(s, ctl, sim)["disturbance"]["recovery_s"])
