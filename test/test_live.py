"""A running system in realtime mode, inspected and retuned through the ROS 2 graph and
parameter services (the ones `ros2 node/topic/param` use)."""

import math
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import param_value
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_bringup.record.monitor import Monitor
from ric_bringup.running.orchestrator import System, node_cpus, prepare_config
from ric_controller.core import GAIN_PARAMS, gains_from

Q0_DEG = [90.0, 30.0, -110.0, -40.0]


RATE_HZ = 500.0  # a rate this 2-core machine holds in realtime while the tests run


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    # each node on a CPU of its own where the machine has two (the cpu parameter)
    cfg = prepare_config(mode="ric", lockstep=False, params=node_cpus())
    cfg["ric_sim"]["ros__parameters"]["rate_hz"] = RATE_HZ
    # The guard off: these tests switch laws and targets without a blend, and the jump can
    # hold the torques at their limits long enough for the guard to trip and hold the arm
    # (a third of the runs of the projector test did), which is test_guard.py's subject,
    # not these tests'
    cfg["ric_controller"]["ros__parameters"]["guard.enabled"] = False
    started_ns = []  # when ~/start was called, on the clock of the monitor's receive times
    start = Monitor.start_simulation

    def start_and_note(self, *args, **kwargs):
        started_ns.append(time.time_ns())
        return start(self, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Monitor, "start_simulation", start_and_note)
        with System(cfg, tmp_path_factory.mktemp("live")) as system:
            system.started_ns = started_ns[0]
            mp.undo()
            yield system


@pytest.fixture(scope="module")
def params(live):
    client = AsyncParameterClient(live.monitor.node, contract.CONTROLLER_NODE)
    assert client.wait_for_services(timeout_sec=10.0)
    return client


def wait(live, future, timeout=10.0):
    end = time.monotonic() + timeout
    while not future.done() and time.monotonic() < end:
        live.monitor.spin(0.01)
    assert future.done(), "no answer from the parameter service"
    return future.result()


def get(live, params, name):
    return wait(live, params.get_parameters([name])).values[0]


def settle(live, sim_seconds):
    t0 = live.monitor.update_sim_time()
    end = time.monotonic() + 60
    while live.monitor.update_sim_time() < t0 + sim_seconds and time.monotonic() < end:
        live.check()
        live.monitor.spin(0.02)


def torques(live, last_n):
    rows = live.monitor.raw[contract.CONTROLLER_TOPICS["torques"]][-last_n:]
    msgs = [deserialize_message(r[1], JointState) for r in rows]
    vals = np.array([m.effort for m in msgs])
    return vals[:, 12:16], vals[:, 0:4]  # tau_joint, tau sent


def test_graph_shows_both_nodes_topics_and_parameter_services(live):
    n = live.monitor.node
    settle(live, 0.1)
    names = {name for name, ns in n.get_node_names_and_namespaces()}
    assert {contract.SIM_NODE, contract.CONTROLLER_NODE} <= names
    topics = dict(n.get_topic_names_and_types())
    expected = {
        contract.CLOCK: "rosgraph_msgs/msg/Clock",
        contract.JOINT_STATES: "sensor_msgs/msg/JointState",
        contract.WRENCH: "geometry_msgs/msg/WrenchStamped",
        contract.EFFORT_COMMANDS: "sensor_msgs/msg/JointState",
        contract.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
        contract.CONTROLLER_TOPICS["task_state"]: "sensor_msgs/msg/JointState",
        contract.CONTROLLER_TOPICS["force"]: "geometry_msgs/msg/WrenchStamped",
        contract.CONTROLLER_TOPICS["torques"]: "sensor_msgs/msg/JointState",
        contract.CONTROLLER_TOPICS["compute_time"]: "std_msgs/msg/Float64",
    }
    for topic, type_name in expected.items():
        assert topics.get(topic) == [type_name], (topic, topics.get(topic))
    for node in (contract.SIM_NODE, contract.CONTROLLER_NODE):
        services = {s for s, _ in n.get_service_names_and_types_by_node(node, "/")}
        for srv in (
            "get_parameters",
            "set_parameters",
            "set_parameters_atomically",
            "describe_parameters",
            "list_parameters",
            "get_parameter_types",
        ):
            assert f"/{node}/{srv}" in services, (node, srv)
    assert f"/{contract.SIM_NODE}/reset" in {
        s for s, _ in n.get_service_names_and_types_by_node(contract.SIM_NODE, "/")
    }
    assert f"/{contract.CONTROLLER_NODE}/start_turn" in {
        s for s, _ in n.get_service_names_and_types_by_node(contract.CONTROLLER_NODE, "/")
    }


def test_states_come_one_step_apart_and_never_ahead_of_the_wall_clock(live):
    """Realtime: each state on its tick of a fixed schedule that a late tick only delays,
    so no state's simulated time runs ahead of the wall time since the start (a property a
    slow machine keeps; how close to the rate it gets is ``ric bench``'s business)."""
    rows = live.monitor.raw[contract.JOINT_STATES]
    settle(live, 1.0)
    period_ns = round(1e9 / RATE_HZ)
    received = np.array([r[0] for r in rows])
    stamps = np.array(
        [contract.stamp_to_ns(deserialize_message(r[1], JointState).header.stamp) for r in rows]
    )
    assert stamps.max() >= 1_000_000_000
    # state k + 1 goes out at tick k, T0 + k periods or later, T0 after ~/start (the states
    # stamped 0 are the one held before it)
    ahead = (stamps - period_ns - (received - live.started_ns))[stamps > 0]
    assert ahead.max() <= 0, f"a state {ahead.max() * 1e-6:.1f} ms ahead of the wall clock"
    running = np.unique(stamps[stamps > 0])  # after the hold at t = 0
    assert set(np.diff(running)) == {period_ns}  # every step, one step apart


def _allowed_cpus(pid: int) -> dict[int, str]:
    """{thread id: Cpus_allowed_list} of every thread of process ``pid``."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for line in (task / "status").read_text().splitlines():
            if line.startswith("Cpus_allowed_list:"):
                out[int(task.name)] = line.split(":", 1)[1].strip()
    return out


@pytest.mark.skipif(not node_cpus(), reason="needs two CPUs")
def test_each_node_runs_on_its_own_cpu(live):
    for node, value in node_cpus().items():
        threads = _allowed_cpus(live.pid(node))
        assert len(threads) > 3  # the control path, the executor and the DDS threads
        assert set(threads.values()) == {str(value["cpu"])}, (node, threads)


def test_every_parameter_is_described(live, params):
    names = wait(live, params.list_parameters()).result.names
    for name in (
        "mode",
        *GAIN_PARAMS,
        "q_d_deg",
        "trajectory.t_f",
        "force_filter_tau_s",
        "gain_blend_tau_s",
        "singularity_damping",
        "torque_limits",
        "input_timeout_s",
    ):
        assert name in names, name
    descs = wait(live, params.describe_parameters(list(names))).descriptors
    for d in descs:
        if d.name == "use_sim_time":
            continue
        assert d.description, f"{d.name} has no description"
    by_name = {d.name: d for d in descs}
    rng = by_name["force_filter_tau_s"].floating_point_range[0]
    assert (rng.from_value, rng.to_value) == (0.0, 10.0)
    assert "conventional" in by_name["mode"].additional_constraints


@pytest.mark.parametrize(
    "name,bad,why",
    [
        ("K_e", [math.nan, 10.0], "must be finite"),
        ("weight", [1.0, 1.0, 1.0], "needs 4 values, got 3"),
        ("K_j_des", [-1000.0, 100.0, 100.0, 1000.0], "every value must be >= 0.0"),
        ("mode", "admittance", "must be one of ['conventional', 'ric', 'consistent']"),
        ("M_e", [0.0, 0.1], "every value must be > 0.0"),
    ],
)
def test_invalid_values_are_refused_with_a_reason_and_change_nothing(live, params, name, bad, why):
    before = param_value(get(live, params, name))
    result = wait(live, params.set_parameters([Parameter(name, value=bad)])).results[0]
    assert not result.successful
    assert why in result.reason, result.reason
    assert param_value(get(live, params, name)) == before


def test_wrong_type_is_refused(live, params):
    result = wait(live, params.set_parameters([Parameter("K_e", value="stiff")])).results[0]
    assert not result.successful and result.reason


def test_atomic_request_with_one_bad_value_changes_nothing(live, params):
    before_ke = param_value(get(live, params, "K_e"))
    before_w = param_value(get(live, params, "weight"))
    result = wait(
        live,
        params.set_parameters_atomically(
            [
                Parameter("K_e", value=[30.0, 12.0]),
                Parameter("weight", value=[50.0, 1.0, -1.0, 50.0]),
            ]
        ),
    ).result
    assert not result.successful
    assert "weight" in result.reason
    assert param_value(get(live, params, "K_e")) == before_ke
    assert param_value(get(live, params, "weight")) == before_w


def joint_positions(live, since_row):
    rows = live.monitor.raw[contract.JOINT_STATES][since_row:]
    return np.array([deserialize_message(r[1], JointState).position[:4] for r in rows])


def set_ok(live, params, **values):
    result = wait(live, params.set_parameters([Parameter(k, value=v) for k, v in values.items()]))
    for r in result.results:
        assert r.successful, r.reason


def at_rest(live, timeout=10.0) -> bool:
    """Wait until the arm is at rest (every joint slower than 0.01 rad/s over the last 50
    states); False if it is not within ``timeout``: a realtime loop that a loaded machine
    keeps from its deadlines can leave the arm oscillating."""
    end = time.monotonic() + timeout
    while True:
        rows = live.monitor.raw[contract.JOINT_STATES][-50:]
        dq = np.array([deserialize_message(r[1], JointState).velocity[:4] for r in rows])
        if len(dq) == 50 and np.abs(dq).max() < 0.01:
            return True
        if time.monotonic() > end:
            return False
        settle(live, 0.1)


def loop_faults(live) -> int:
    """Missed deadlines and watchdog trips the simulator has reported, from a fresh report."""
    live.monitor.collect_final_diagnostics(timeout=2.5)
    d = live.monitor.diagnostics[f"{contract.SIM_NODE}: loop"]
    return int(d["missed_deadlines"]) + int(d["watchdog_trips"])


def largest_step(live, params, q_d):
    """Set θ_d; return (largest change of τ_joint from one command to the next over the
    next 50 commands, the largest change per control step between them, joint angles
    before and after 0.8 s, whether the loop kept every deadline meanwhile). In realtime a
    controller that fell behind skips states, and across such a gap of k steps the blend
    has moved on by k steps: per step, its change is no larger than over one step, while a
    jump stays a jump over k steps."""
    topic = contract.CONTROLLER_TOPICS["torques"]
    faults0 = loop_faults(live)
    n0 = len(live.monitor.raw[topic])
    s0 = len(live.monitor.raw[contract.JOINT_STATES])
    q_before = joint_positions(live, s0 - 1)[-1]
    set_ok(live, params, q_d_deg=q_d)
    assert param_value(get(live, params, "q_d_deg")) == q_d
    settle(live, 0.8)
    q_after = joint_positions(live, s0)[-1]
    kept = loop_faults(live) == faults0
    msgs = [
        deserialize_message(r[1], JointState) for r in live.monitor.raw[topic][n0 - 1 : n0 + 50]
    ]
    tj = np.array([m.effort for m in msgs])[:, 12:16]
    t = np.array([contract.stamp_to_ns(m.header.stamp) for m in msgs])
    steps = np.diff(t) / round(1e9 / RATE_HZ)
    assert np.all(steps >= 1)  # every command answers a newer state
    change = np.abs(np.diff(tj, axis=0)).max(axis=1)
    return change.max(), (change / steps).max(), q_before, q_after, kept


def test_valid_change_reaches_the_torques_smoothly(live, params):
    settle(live, max(0.05, 2.6 - live.monitor.update_sim_time()))  # after the turn
    rested = at_rest(live)
    # Without blending, moving θ_d by 1 degree steps the joint torque at once ...
    set_ok(live, params, gain_blend_tau_s=0.0)
    step_raw, _, q0, q1, kept = largest_step(live, params, [Q0_DEG[0] + 1.0, *Q0_DEG[1:]])
    assert step_raw > 5.0, f"tau_joint stepped by only {step_raw} Nm"
    # ... which pulls joint 1 toward it through the null space (where the arm was at rest
    # and the loop kept its deadlines: on a machine too loaded for that, the motion says
    # nothing of the law).
    assert math.degrees(q1[0] - q0[0]) > 0.5 or not (kept and rested)
    # With the blend, the same change back arrives in small steps.
    set_ok(live, params, gain_blend_tau_s=0.05)
    _, step_blended, q1, q2, kept = largest_step(live, params, list(Q0_DEG))
    assert step_blended < 0.25 * step_raw, (step_blended, step_raw)
    assert math.degrees(q2[0] - q1[0]) < -0.5 or not (kept and rested)


def expected_tau_joint(live, params, t_from, t_to, q_d_deg):
    """(τ_joint the controller published, τ_joint of eq. (7) recomputed here) for its steps
    stamped in [t_from, t_to] [s]: from the recorded state, the filtered force and the
    target of the same stamp, the controller's live gains and the projector of its mode
    (helpers.expected_torque), with θ_d = ``q_d_deg``."""
    from conftest import PLANAR_URDF
    from helpers import expected_torque

    from ric_controller.law import ControlState, Target
    from ric_controller.model import RobotModel
    from ric_controller.task import PolarTask

    names = [
        "mode",
        *GAIN_PARAMS,
        "singularity_damping",
        "task",
        "friction",
        "crank.radius",
    ]
    values = wait(live, params.get_parameters(names)).values
    assert len(values) == len(names)
    p = dict(zip(names, (param_value(v) for v in values)))
    g = gains_from(p)
    model = RobotModel(PLANAR_URDF, "ee", friction=p["friction"])
    p0 = model.evaluate(np.deg2rad(Q0_DEG), np.zeros(4)).p
    task = PolarTask(p0[:2] + np.array([p["crank.radius"], 0.0]))
    t = contract.CONTROLLER_TOPICS

    def by_stamp(topic):
        msgs = [
            deserialize_message(d, live.monitor.types[topic])
            for _, d in live.monitor.raw[topic][-2000:]
        ]
        return {
            s: m
            for m in msgs
            if t_from <= (s := contract.stamp_to_ns(m.header.stamp)) * 1e-9 <= t_to
        }

    torques = by_stamp(t["torques"])
    assert len(torques) >= 5, len(torques)
    states, forces, targets = (
        by_stamp(k) for k in (contract.JOINT_STATES, t["force"], t["task_state"])
    )
    got, expect = [], []
    for stamp, msg in torques.items():
        st, f, x = states[stamp], forces[stamp].wrench.force, targets[stamp]
        state = ControlState(
            np.array(st.position[:4]), np.array(st.velocity[:4]), np.array([f.x, f.y, f.z])
        )
        target = Target(
            np.array(x.position[2:4]),
            np.array(x.velocity[2:4]),
            np.array(x.effort[2:4]),
            np.deg2rad(q_d_deg),
            np.zeros(4),
            np.zeros(4),
        )
        got.append(np.array(msg.effort[12:16]))
        expect.append(expected_torque(model, task, state, target, g)[1])
    return np.array(got), np.array(expect)


def test_each_mode_computes_the_joint_torque_of_its_projector(live, params):
    """Live, in the transient after θ_d moved: τ_joint is eq. (7) with Γ of (16) in ``ric``,
    the dynamically consistent Γ in ``consistent``, and none at all in ``conventional``."""
    set_ok(live, params, gain_blend_tau_s=0.0)  # no blend: the law of the new values at once
    try:
        for k, mode in enumerate(["ric", "conventional", "consistent", "ric"]):
            set_ok(live, params, mode=mode)
            settle(live, 0.3)
            unset = not wait(live, params.get_parameters(["q_d_deg"])).values
            q_d_old = list(Q0_DEG) if unset else param_value(get(live, params, "q_d_deg")) or Q0_DEG
            q_d = [Q0_DEG[0] + (1.0 if k % 2 == 0 else -1.0), *Q0_DEG[1:]]
            t0 = live.monitor.update_sim_time()
            set_ok(live, params, q_d_deg=q_d)
            settle(live, 0.3)
            # the steps around the change, each computed with the old θ_d or the new one
            # (the monitor's view of the time may lag the controller's a little)
            window = (t0 - 0.05, live.monitor.update_sim_time())
            tau_joint, new = expected_tau_joint(live, params, *window, q_d_deg=q_d)
            _, old = expected_tau_joint(live, params, *window, q_d_deg=q_d_old)
            if mode == "conventional":
                np.testing.assert_array_equal(tau_joint, 0.0)
                continue
            close = lambda a, b: np.allclose(a, b, rtol=1e-6, atol=1e-9)  # noqa: E731
            with_new = [close(a, b) for a, b in zip(tau_joint, new)]
            assert all(n or close(a, o) for n, a, o in zip(with_new, tau_joint, old)), mode
            # and the new θ_d's torque is there and not small
            assert (
                sum(with_new) >= 3
                and max(np.abs(b).max() for b, n in zip(new, with_new) if n) > 0.1
            ), mode
    finally:
        set_ok(live, params, gain_blend_tau_s=0.05, mode="ric", q_d_deg=list(Q0_DEG))
