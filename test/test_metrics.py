"""The run's metrics on synthetic recordings: stability judged from the torque signal, the
crank's tracking from the simulator's own crank angle, and diagnostics that never came."""

import math

import numpy as np
import pytest

import ric_msgs_py as contract
from ric_bringup.analysis.metrics import RIPPLE_LIMIT_NM, compute_metrics, torque_stability
from ric_bringup.record.monitor import series_from_records
from ric_bringup.running.run_config import resolve
from ric_bringup.running.scenarios import prepare_config

RATE_HZ = 1000.0
T = np.arange(3000) / RATE_HZ
LIMITS = np.full(4, 100.0)
JOINTS = ["joint1", "joint2", "joint3", "joint4"]
# every parameter of the paper's run, as a recorded run's configuration gives them
PAPER = resolve(prepare_config(scenario="paper")).params()
CTL, SIM = PAPER["ric_controller"], PAPER["ric_sim"]


def four(column):
    """(K, 4): ``column`` on joint 2, a smooth small torque on the others."""
    tau = np.tile(5.0 * np.sin(2 * math.pi * 0.5 * T)[:, None], (1, 4))
    tau[:, 1] = column
    return tau


def test_a_limit_cycle_held_by_the_clamp_is_unstable():
    # 125 Hz oscillation of 150 Nm clipped to ±100 Nm: the torque sits at the limit most of
    # the time and jumps between the limits, however well the crank may still track
    tau = four(np.clip(150.0 * np.sin(2 * math.pi * 125.0 * T), -100.0, 100.0))
    v = torque_stability(tau, LIMITS, max_step=0.0)
    assert v["torque_saturation_fraction"] > 0.5
    assert v["torque_ripple_rms_nm"] > RIPPLE_LIMIT_NM
    assert v["stable"] is False


def test_a_steady_lag_with_a_large_smooth_torque_is_stable():
    # a crank held back by friction: the torque rises to a large plateau, no oscillation
    tau = four(60.0 * (1.0 - np.exp(-T / 0.2)))
    v = torque_stability(tau, LIMITS, max_step=20.0)
    assert v == {
        "torque_saturation_fraction": 0.0,
        "torque_rate_limited_fraction": 0.0,
        "torque_ripple_rms_nm": pytest.approx(v["torque_ripple_rms_nm"]),
        "torque_ripple_growth": 0.0,
        "torque_ripple_unexplained_nm": pytest.approx(v["torque_ripple_unexplained_nm"]),
        "stable": True,
    }
    assert v["torque_ripple_rms_nm"] < 1e-3


def test_an_oscillation_below_every_limit_is_unstable_by_its_ripple():
    # the clamps lifted: a growing step-to-step oscillation never touches a limit
    tau = four(0.5 * np.exp(T) * (-1.0) ** np.arange(len(T)))
    v = torque_stability(tau, np.full(4, 1e6), max_step=0.0)
    assert v["torque_saturation_fraction"] == 0.0
    assert v["torque_rate_limited_fraction"] == 0.0
    assert v["torque_ripple_rms_nm"] > RIPPLE_LIMIT_NM
    assert v["stable"] is False


def test_a_torque_moved_by_the_rate_limit_in_most_steps_is_unstable():
    # a triangle wave of slope max_step per step (what the rate limiter makes of a
    # torque that wants to jump between ±50 Nm): below the limits, small second difference
    # except at the corners, yet every step is rate-limited
    step = 0.1
    tri = 50.0 - np.abs((np.arange(len(T)) * step) % 200.0 - 100.0)
    v = torque_stability(four(tri), LIMITS, max_step=step)
    assert v["torque_saturation_fraction"] == 0.0
    assert v["torque_ripple_rms_nm"] < 0.01
    assert v["torque_rate_limited_fraction"] > 0.9
    assert v["stable"] is False


def test_a_torque_pinned_at_its_limit_is_not_judged_stable():
    # smooth, but held at the clamp for half the run: what the clamp hides is unknown
    tau = four(np.minimum(200.0 * T, 100.0))
    v = torque_stability(tau, LIMITS, max_step=0.0)
    assert v["torque_ripple_rms_nm"] < 0.1
    assert v["torque_saturation_fraction"] == pytest.approx(np.mean(200.0 * T >= 100.0))
    assert v["stable"] is False


def test_a_non_finite_torque_is_unstable():
    tau = four(np.zeros(len(T)))
    tau[100, 2] = math.nan
    assert torque_stability(tau, LIMITS, max_step=20.0)["stable"] is False


def synthetic_series(crank, phi_reported, diagnostics):
    """A run whose crank joint turned along ``crank`` (rad) while the controller reported
    φ = ``phi_reported``, the target being φ_d = π + one turn in 2 s (eq. (19) aside)."""
    ns = (T * 1e9).round().astype(int)
    phi_d = math.pi + 2 * math.pi * np.clip(T / 2.0, 0.0, 1.0)
    names = [*JOINTS, contract.CRANK_JOINT]
    states = [
        (int(t), names, [0.1, 0.2, 0.3, 0.4, float(c)], [0.0] * 5, [1.0] * 5)
        for t, c in zip(ns, crank)
    ]
    commands = [(int(t), JOINTS, [1.0, 1.0, 1.0, 1.0]) for t in ns]
    task = [
        (
            int(t),
            ["phi", "r", "phi_d", "r_d", "dphi", "dr"],
            [p, 0.15, pd, 0.15, p - pd, 0.0],
            [0.0] * 6,
            [0.0] * 6,
        )
        for t, p, pd in zip(ns, phi_reported, phi_d)
    ]
    return series_from_records(states, commands, task, [], [], diagnostics), phi_d


def test_tracking_comes_from_the_simulators_crank_and_goes_beyond_half_a_turn():
    phi_d = math.pi + 2 * math.pi * np.clip(T / 2.0, 0.0, 1.0)
    # the crank stays put for 1.2 s (falls 216° behind), then turns once in 1 s and
    # catches up; the simulator reports its joint angle wrapped to (−π, π], as an angle
    # sensor may
    crank = math.pi + 2 * math.pi * np.clip((T - 1.2) / 1.0, 0.0, 1.0)
    wrapped = (crank + math.pi) % (2 * math.pi) - math.pi
    # the controller's own report says it tracked perfectly
    series, _ = synthetic_series(wrapped, phi_d, {})
    m = compute_metrics(series, CTL, SIM)
    lag = math.degrees(phi_d[T <= 1.2][-1] - math.pi)
    assert m["crank_tracking_max_deg"] == pytest.approx(lag, abs=1e-9)
    assert lag > 180.0
    assert m["crank_angle_final_deg"] == pytest.approx(360.0, abs=1e-9)


def test_diagnostics_that_never_reached_the_recording_are_said_so():
    phi_d = math.pi + 2 * math.pi * np.clip(T / 2.0, 0.0, 1.0)
    series, _ = synthetic_series(phi_d, phi_d, {})
    m = compute_metrics(series, CTL, SIM)
    assert m["diagnostics_recorded"] == {contract.SIM_NODE: False, contract.CONTROLLER_NODE: False}
    assert m["missed_deadlines"] == 0  # the default, hence the flag
    diag = {
        f"{contract.SIM_NODE}: loop": {"missed_deadlines": "3"},
        f"{contract.CONTROLLER_NODE}: loop": {"rejected_inputs": "2"},
    }
    series, _ = synthetic_series(phi_d, phi_d, diag)
    m = compute_metrics(series, CTL, SIM)
    assert m["diagnostics_recorded"] == {contract.SIM_NODE: True, contract.CONTROLLER_NODE: True}
    assert m["missed_deadlines"] == 3 and m["rejected_inputs"] == 2


def _write_run(path, epochs, events, stray=None):
    """An MCAP recording of a run whose simulator was reset: ``epochs`` [(t_end, crank rate
    [rad/s]), ...] at 100 Hz, each from t = 0; ``events`` [(epoch, after stamp [s], node,
    {name: value})] logged after that stamp's state; ``stray``: (epoch, after stamp, stamp)
    of a lone state stamped in the past. The last command of each epoch is recorded only
    after the next epoch's first state, as a late answer is."""
    from rcl_interfaces.msg import Parameter, ParameterEvent
    from rclpy.parameter import Parameter as RclpyParameter
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from ric_bringup.record.recording import McapRecorder

    cfg = {"ric_controller": {"ros__parameters": {"K_e": [22.5, 10.0], "mode": "ric"}}}
    rec = McapRecorder(path, {"duration_s": epochs[0][0], "params": cfg})
    for topic in ("/joint_states", "/effort_commands", "/ric_controller/task_state"):
        rec.add_topic(topic, "sensor_msgs/msg/JointState")
    rec.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
    log = [1_000_000_000]

    def write(topic, msg):
        log[0] += 1000
        rec.write(topic, serialize_message(msg), log[0])

    def js(stamp_ns, names, pos, eff=()):
        m = JointState(
            name=names,
            position=[float(p) for p in pos],
            velocity=[0.0] * len(pos),
            effort=[float(e) for e in eff] or [0.0] * len(pos),
        )
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        return m

    late = None
    for e, (t_end, rate) in enumerate(epochs):
        for k in range(round(t_end * 100) + 1):
            t = k * 10_000_000
            crank = math.pi + rate * t * 1e-9
            write(
                "/joint_states", js(t, [*JOINTS, contract.CRANK_JOINT], [0.1, 0.2, 0.3, 0.4, crank])
            )
            if late is not None:
                write("/effort_commands", late)
                late = None
            cmd = js(t, JOINTS, [0.0] * 4, [1.0, 1.0, 1.0, 1.0])
            if k == round(t_end * 100):
                late = cmd
            else:
                write("/effort_commands", cmd)
            write(
                "/ric_controller/task_state",
                js(
                    t,
                    ["phi", "r", "phi_d", "r_d", "dphi", "dr"],
                    [crank, 0.15, crank, 0.15, 0.0, 0.0],
                ),
            )
            for ep, after, node, changes in events:
                if ep == e and k == round(after * 100):
                    ev = ParameterEvent(node=node)
                    ev.changed_parameters = [
                        Parameter(name=n, value=RclpyParameter(n, value=v).get_parameter_value())
                        for n, v in changes.items()
                    ]
                    write("/parameter_events", ev)
            if stray is not None and stray[0] == e and k == round(stray[1] * 100):
                write(
                    "/joint_states",
                    js(round(stray[2] * 1e9), [*JOINTS, contract.CRANK_JOINT], [9.0] * 5),
                )
    if late is not None:
        write("/effort_commands", late)
    rec.close()


def test_a_reset_and_a_live_change_cut_the_run_into_segments(tmp_path):
    from ric_bringup.analysis.metrics import metrics_from_recording

    path = tmp_path / "run.mcap"
    _write_run(
        path,
        epochs=[(1.0, math.radians(90.0)), (0.5, math.radians(-60.0))],
        events=[
            (0, 0.4, "/ric_controller", {"K_e": [30.0, 10.0]}),
            (1, 0.2, "/ric_sim", {"stop_at_s": 2.0}),
            (0, 0.6, "/someone_else", {"x": 1.0}),
        ],
        stray=(0, 0.7, 0.0),
    )
    m = metrics_from_recording(path)
    assert [(e["kind"], e.get("node"), e["t_s"]) for e in m["events"]] == [
        ("parameters", "ric_controller", 0.4),
        ("reset", None, 1.0),
        ("parameters", "ric_sim", 0.2),
    ]
    # the top level: the run up to its reset, whole (the late answer included, the
    # stray state no reset)
    assert m["sim_time_s"] == pytest.approx(1.0)
    assert m["samples"]["commands"] == 101 and m["samples"]["states"] == 101
    assert m["crank_angle_final_deg"] == pytest.approx(90.0)
    segs = m["segments"]
    assert [(s["epoch"], s["started_by"], s["t_start_s"], s["t_end_s"]) for s in segs] == [
        (0, "start", 0.0, pytest.approx(0.4)),
        (0, "parameters", pytest.approx(0.4), 1.0),
        (1, "reset", 0.0, pytest.approx(0.2)),
        (1, "parameters", pytest.approx(0.2), 0.5),
    ]
    # each segment's metrics over its own stretch, with the parameters then in force
    assert segs[0]["crank_angle_final_deg"] == pytest.approx(90.0 * 0.39)
    assert segs[1]["crank_angle_final_deg"] == pytest.approx(90.0 * 0.6)
    assert segs[3]["crank_angle_final_deg"] == pytest.approx(-60.0 * 0.3)
    assert [s["samples"]["states"] for s in segs] == [40, 61, 20, 31]
    assert [s["samples"]["commands"] for s in segs] == [40, 61, 20, 31]
    assert segs[0]["parameters"]["ric_controller"]["K_e"] == [22.5, 10.0]
    assert segs[1]["changes"] == {"ric_controller": {"K_e": [30.0, 10.0]}}
    assert segs[1]["parameters"]["ric_controller"]["K_e"] == [30.0, 10.0]
    assert segs[3]["parameters"]["ric_controller"]["K_e"] == [30.0, 10.0]
    assert segs[3]["parameters"]["ric_sim"]["stop_at_s"] == 2.0


def test_a_run_without_events_has_no_segments(tmp_path):
    from ric_bringup.analysis.metrics import metrics_from_recording

    _write_run(tmp_path / "run.mcap", epochs=[(1.0, 1.0)], events=[])
    m = metrics_from_recording(tmp_path / "run.mcap")
    assert m["events"] == [] and m["segments"] == []
    assert m["samples"]["states"] == 101
