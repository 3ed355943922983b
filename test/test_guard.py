"""The controller's guard (ric_controller/guard.py): its detectors on signals whose answer
is known by construction, its reaction against pybullet's dynamics, ~/recover's refusals;
then real in-process runs: a diverging loop trips it within 100 ms and the arm is held, no
shipped scenario trips it in any mode, and ``ric run`` exits 4 on the diverging run."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import ROOT
from helpers import IIWA_EE, IIWA_URDF, BulletArm
from node_harness import Q0

import ric_msgs_py as contract
from ric_controller.guard import ERR_MOVING, ERR_NOT_TRIPPED, Guard, task_axes
from ric_controller.model import RobotModel
from ric_controller.node_params import guard_params
from ric_msgs_py.diagnostics import ERROR, OK

P = {s.name: s.default for s in guard_params()}
DT_NS = 1_000_000  # 1 kHz


def feed(guard, taus, sent=None, dx=None, p=P):
    """Observe torques ``taus`` (K, m), one per ms; the time of the trip [s] or None."""
    dx = np.zeros(2) if dx is None else dx
    for k, tau in enumerate(taus):
        at_limit = sent is not None and bool(np.any(sent[k] != tau))
        trip = guard.observe(p, k * DT_NS, tau, at_limit, dx, bool(np.all(np.isfinite(tau))))
        if trip is not None:
            return trip.t_ns * 1e-9
    return None


def window_rms(tau, w=20):
    """Independently: the rms of the worst joint's second difference per window of w
    steps, as the guard's windows fall (the first one starts at step 2)."""
    d2 = np.abs(np.diff(tau, n=2, axis=0)).max(axis=1)
    return np.array([math.sqrt(np.mean(d2[i : i + w + 1] ** 2)) for i in range(0, len(d2), w + 1)])


def test_a_growing_ripple_trips_the_guard_and_a_kick_a_decaying_ring_or_a_loud_steady_one_do_not():
    t = np.arange(2000) * 1e-3
    osc = np.sin(2 * np.pi * 80 * t)
    # grows x4 per 20 ms window: trips once its ripple is 5 Nm loud
    growing = (0.5 * np.exp(math.log(4) / 0.02 * t) * osc)[:, None] * np.ones(2)
    when = feed(Guard([1], [0], 2), growing[:400])
    assert when is not None
    # independently: the first window at least guard.ripple_floor_nm loud ends the trip
    rms = window_rms(growing[:400])
    first_loud = int(np.argmax(rms >= P["guard.ripple_floor_nm"]))
    assert abs(when - (2 + 21 * (first_loud + 1) - 1) * 1e-3) < 1.5e-3, (when, first_loud)
    g = Guard([1], [0], 2)
    assert g.tripped is None and feed(g, growing[:400]) is not None
    assert g.tripped.cause == "ripple_growth" and g.trips == 1
    # one kick of 200 Nm in a smooth torque, a ring that decays, a loud ring that lasts
    kick = np.zeros((2000, 2))
    kick[500:] = 200.0
    decaying = (400 * np.exp(-t / 0.05) * osc)[:, None] * np.ones(2)
    steady = (300 * osc)[:, None] * np.ones(2)  # 100 Nm of ripple, growing by nothing
    for tau in (kick, decaying, steady):
        assert feed(Guard([1], [0], 2), tau) is None


def test_a_state_answered_twice_is_observed_once():
    t = np.arange(400) * 1e-3
    growing = (0.5 * np.exp(math.log(4) / 0.02 * t) * np.sin(2 * np.pi * 80 * t))[:, None]
    once = feed(Guard([1], [0], 1), growing)
    g = Guard([1], [0], 1)
    twice = None
    for k, tau in enumerate(growing):  # the simulator re-sends a state: same stamp
        for _ in range(2):
            trip = g.observe(P, k * DT_NS, tau, False, np.zeros(2), True)
            twice = twice if trip is None else trip.t_ns * 1e-9
        if twice is not None:
            break
    assert once is not None and twice == once


def test_a_torque_held_at_its_limits_trips_after_the_window_and_one_that_touches_them_does_not():
    law = np.full((1000, 2), 150.0)
    sent = np.full((1000, 2), 100.0)  # clamped at every step
    when = feed(Guard([1], [0], 2), law, sent)
    assert when == pytest.approx(P["guard.saturation_window_s"] + 1e-3, abs=1e-9)
    # at the limit 2 steps in 5 (40 %): counts down more than up, never trips
    on = np.array([k % 5 < 2 for k in range(1000)])
    part = np.where(on[:, None], sent, law)
    assert feed(Guard([1], [0], 2), law, part) is None
    # 3 in 5 (60 %): one step up per period of 5; the count (in steps: the first has
    # no time before it) passes 50 at the first step where it reaches 51
    on = [k % 5 < 3 for k in range(1000)]
    part = np.where(np.array(on)[:, None], sent, law)
    count, expected = 0, None
    for k, at in enumerate(on):
        count = count + (k > 0) if at else max(0, count - 1)
        if count > 50:
            expected = k * 1e-3
            break
    assert expected is not None
    assert feed(Guard([1], [0], 2), law, part) == pytest.approx(expected, abs=1e-9)


def test_a_task_error_beyond_its_bound_or_a_non_finite_internal_trips_at_once():
    z = np.zeros((1, 4))
    for dx, cause in (
        (np.array([math.radians(P["guard.max_rotation_error_deg"] + 0.1), 0.0]), "task_error"),
        (np.array([0.0, P["guard.max_position_error_m"] + 1e-4]), "task_error"),
    ):
        g = Guard(*task_axes("polar"), 4)
        assert feed(g, z, dx=dx) == 0.0 and g.tripped.cause == cause
    g = Guard(*task_axes("polar"), 4)
    near = np.array([math.radians(P["guard.max_rotation_error_deg"] - 0.1), 0.4])
    assert feed(g, np.zeros((50, 4)), dx=near) is None
    g = Guard(*task_axes("pose"), 7)
    assert feed(g, np.full((1, 7), math.nan), dx=np.zeros(6)) == 0.0
    assert g.tripped.cause == "non_finite"
    # disabled: nothing trips
    off = {**P, "guard.enabled": False}
    assert feed(Guard([1], [0], 4), np.full((1, 4), math.nan), p=off) is None


@pytest.fixture(scope="module")
def iiwa():
    return RobotModel(IIWA_URDF, IIWA_EE, friction=0.0)


def test_the_hold_is_gravity_compensation_and_damping_ramped_in_from_the_last_command(iiwa):
    rng = np.random.default_rng(3)
    arm = BulletArm(IIWA_URDF)
    try:
        for _ in range(5):
            q, dq = rng.uniform(-1.5, 1.5, 7), rng.uniform(-1, 1, 7)
            M, g = iiwa.hold_terms(q)
            # pybullet: M a + g at rest, with a = -zeta dq
            zeta = P["guard.hold_damping_per_s"]
            want = arm.inverse_dynamics(q, np.zeros(7), -zeta * dq)
            guard = Guard(*task_axes("pose"), 7)
            feed(guard, np.full((1, 7), math.nan), dx=np.zeros(6))  # trips at t = 0
            last = rng.uniform(-50, 50, 7)
            guard.start_reaction(last)
            ramp_ns = round(P["guard.ramp_s"] * 1e9)
            np.testing.assert_allclose(guard.reaction(P, 0, dq, M, g), last)
            np.testing.assert_allclose(
                guard.reaction(P, ramp_ns // 2, dq, M, g), (last + want) / 2, rtol=1e-6, atol=1e-6
            )
            np.testing.assert_allclose(
                guard.reaction(P, ramp_ns, dq, M, g), want, rtol=1e-6, atol=1e-6
            )
            zero = {**P, "guard.reaction": "zero"}
            assert not np.any(guard.reaction(zero, ramp_ns, dq, M, g))
    finally:
        arm.close()


def test_recover_is_refused_while_the_arm_moves_or_the_cause_persists_and_accepted_after():
    limits = np.full(4, 100.0)
    g = Guard(*task_axes("polar"), 4)
    assert g.recover_refusal(P, np.zeros(4), np.zeros(2), np.zeros(4), limits) == ERR_NOT_TRIPPED
    feed(g, np.full((100, 4), 150.0), np.full((100, 4), 100.0))  # held at the limits
    assert g.tripped.cause == "saturation"
    moving = np.array([0.0, 0.3, 0.0, 0.0])
    why = g.recover_refusal(P, moving, np.zeros(2), np.zeros(4), limits)
    assert why == ERR_MOVING.format(speed=0.3, limit=P["guard.recover_max_joint_speed"])
    # at rest, but the law still asks for more than the limits: the cause is there
    why = g.recover_refusal(P, np.zeros(4), np.zeros(2), np.full(4, 120.0), limits)
    assert why.startswith("the law's torque is still beyond the torque limits")
    assert g.recover_refusal(P, np.zeros(4), np.zeros(2), np.full(4, 20.0), limits) is None
    trip = g.recover(200 * DT_NS)
    assert trip.cause == "saturation" and g.tripped is None
    assert [e.kind for e in g.take_events()] == ["trip", "recover"]
    # a task error trip: refused while the error is still beyond the bound
    g = Guard(*task_axes("polar"), 4)
    far = np.array([math.radians(120.0), 0.0])
    feed(g, np.zeros((1, 4)), dx=far)
    assert "task error is still beyond" in g.recover_refusal(
        P, np.zeros(4), far, np.zeros(4), limits
    )
    assert g.recover_refusal(P, np.zeros(4), np.zeros(2), np.zeros(4), limits) is None


# -- real runs, in-process --------------------------------------------------------------

# The paper's run commands at most 35.4 Nm (docs/results.md, factor 1, ric): a diverging
# run's torque leaving that range is the onset its trip is timed from.
PAPER_PEAK_NM = 35.4
X30 = {  # the paper's joints 1 and 4 thirty times stiffer (as ric sweep's factor 30)
    "M_j_des": [0.03, 1e-4, 1e-4, 0.03],
    "B_j_des": [2 * math.sqrt(30), 0.2, 0.2, 2 * math.sqrt(30)],
    "K_j_des": [30000.0, 100.0, 100.0, 30000.0],
}
UNCLAMPED = {"torque_limits": [1e6] * 4, "max_torque_step": 0.0}


def _series(out):
    from ric_bringup.record.recording import deserialize, read_recording

    topics, _ = read_recording(out)
    t, sent = [], []
    for r in deserialize(topics, contract.EFFORT_COMMANDS):
        t.append(contract.stamp_to_ns(r[-1].header.stamp) * 1e-9)
        sent.append(np.array(r[-1].effort))
    states = [
        (contract.stamp_to_ns(r[-1].header.stamp) * 1e-9, np.array(r[-1].velocity[:4]))
        for r in deserialize(topics, contract.JOINT_STATES)
    ]
    diags = [
        st
        for r in deserialize(topics, contract.DIAGNOSTICS)
        for st in r[-1].status
        if st.name.startswith(contract.CONTROLLER_NODE)
    ]
    return topics, np.array(t), np.array(sent), states, diags


def _run(tmp_path, name, params, duration):
    from ric_bringup.analysis.run_metrics import run

    return run(
        scenario="paper",
        mode="ric",
        transport="inproc",
        out=tmp_path / name,
        params=params,
        duration=duration,
    )


def test_a_diverging_loop_trips_the_guard_within_100_ms_and_the_arm_is_held(tmp_path):
    from ric_bringup.analysis.control_verdict import guard_events

    sim_unclamped = {"effort_limits": [1e6] * 4}
    twin = _run(
        tmp_path,
        "unguarded",
        {"ric_controller": {**X30, **UNCLAMPED, "guard.enabled": False}, "ric_sim": sim_unclamped},
        0.5,
    )
    _, t0, sent0, _, _ = _series(tmp_path / "unguarded")
    assert np.abs(sent0).max() > 1000.0  # unguarded, the loop diverges
    onset = t0[np.argmax(np.abs(sent0).max(axis=1) > PAPER_PEAK_NM)]
    assert twin["guard"]["trips"] == 0
    m = _run(
        tmp_path,
        "guarded",
        {"ric_controller": {**X30, **UNCLAMPED}, "ric_sim": sim_unclamped},
        0.5,
    )
    g = m["guard"]
    assert g["trips"] == 1 and g["tripped_at_end"]
    trip = g["first_trip_s"]
    assert onset <= trip <= onset + 0.1, (onset, trip)
    topics, t, sent, states, diags = _series(tmp_path / "guarded")
    # after the trip: the hold, within the arm's own 100 Nm limits (the clamps were lifted)
    after = t > trip
    assert np.abs(sent[after]).max() <= 100.0
    speed = np.array([np.abs(v).max() for s, v in states if s > trip])
    assert speed[-1] < 1e-3 and speed[-1] < 0.01 * speed[0]
    # the event: in the bag, in the metrics, in the controller's diagnostics (ERROR)
    events = guard_events(topics)
    assert [e["event"] for e in events] == ["trip"] and events[0]["t_s"] == trip
    assert events[0]["cause"] == g["first_cause"]
    assert not m["control_ok"] and any("guard tripped" in p for p in m["control_problems"])
    last = diags[-1]
    assert last.level == ERROR and "guard tripped" in last.message


def test_the_unfiltered_force_loop_trips_the_guard_and_no_torque_passes_the_limits(tmp_path):
    m = _run(tmp_path, "unfiltered", {"ric_controller": {"force_filter_tau_s": 0.0}}, 0.3)
    g = m["guard"]
    assert g["trips"] == 1 and g["first_trip_s"] < 0.1
    _, t, sent, states, _ = _series(tmp_path / "unfiltered")
    assert np.abs(sent).max() <= 100.0
    speed = np.array([np.abs(v).max() for s, v in states if s > g["first_trip_s"]])
    assert speed[-1] < 1e-3 and speed[-1] < 0.01 * speed[0]


# Every shipped scenario in every mode, over what decides it: the paper's turn (its
# burst); conventional's circles into the stretch where its null space hits the joint
# stops again and again (from 2.7 s: 56 Nm of ripple, the loudest after the wall), the
# push and after; the wall's approach and contact (90 Nm of ripple under conventional);
# the other laws' circles over their start (the first command's jump) and the push and
# its release. Without /ric_controller/* (the guard does not depend on them): twice as fast.
SHIPPED = {  # scenario: (conventional's duration, the others') [s]
    "paper": (2.2, 2.2),
    "iiwa_circle": (3.5, 1.5),
    "iiwa_elbow_push": (3.2, 2.5),
    "iiwa_wall": (3.0, 3.0),
    "panda_circle": (1.0, 1.0),
    "panda_circle_drives": (1.0, 1.0),
}


@pytest.mark.parametrize("mode", ["conventional", "ric", "consistent"])
@pytest.mark.parametrize("scenario", sorted(SHIPPED))
def test_no_shipped_scenario_trips_the_guard(tmp_path, scenario, mode):
    from ric_bringup.analysis.run_metrics import run

    m = run(
        scenario=scenario,
        mode=mode,
        transport="inproc",
        out=tmp_path / "run",
        duration=SHIPPED[scenario][mode != "conventional"],
        params={"ric_controller": {"publish_internals": False}},
    )
    assert m["guard"]["trips"] == 0, m["guard"]["first_trip"]
    assert m["guard"]["events"] == []
    pk = m["guard"]["peaks"]  # what it saw, from the controller's last /diagnostics
    assert 0 < pk["rotation_error_deg"] < P["guard.max_rotation_error_deg"]
    assert pk["saturation_s"] <= P["guard.saturation_window_s"]


def _ric(args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "ric_bringup.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=300,
    )


def test_ric_run_of_a_diverging_run_exits_4_saying_so_and_the_paper_run_exits_0(tmp_path):
    cfg = {"ric_controller": {"ros__parameters": {**X30, **UNCLAMPED}}}
    cfg["ric_sim"] = {"ros__parameters": {"effort_limits": [1e6] * 4}}
    path = tmp_path / "diverging.yaml"
    path.write_text(yaml.safe_dump(cfg))
    common = ["run", "--transport", "inproc", "--no-plot", "--duration", "0.5"]
    r = _ric([*common, "--scenario", "paper", "--config", str(path), "--out", str(tmp_path / "a")])
    assert r.returncode == 4, r.stderr
    assert "ric run: the controller failed: " in r.stderr and "guard tripped" in r.stderr
    assert "run healthy; control: CONTROLLER FAILED: not stable" in r.stdout
    r = _ric([*common, "--scenario", "paper", "--out", str(tmp_path / "b")])
    assert r.returncode == 0, r.stderr
    assert "run healthy; control: stable, task error max" in r.stdout


# -- ~/recover over the real service ----------------------------------------------------


def test_recover_over_the_service_is_refused_while_the_cause_persists_and_accepted_after(
    controller,
):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    # states that do not follow the torques: the arm stalls, the law's torque is held at
    # the 100 Nm limits while the crank's target moves on
    h = controller(guard__enabled=True)
    events = h.record(DiagnosticArray, contract.GUARD_EVENTS, contract.GUARD_QOS)
    k = [0]

    def next_state(dq=np.zeros(4)):
        k[0] += 1
        h.state(k[0] * 1_000_000, dq=dq)
        n = len(h.commands)
        return h.spin_until(lambda: len(h.commands) > n)

    while not events and k[0] < 1000:
        assert next_state()
    assert len(events) == 1, k[0]
    status = events[0].status[0]
    assert status.level == ERROR and status.name == contract.GUARD_STATUS
    values = {kv.key: kv.value for kv in status.values}
    assert values["event"] == "trip" and values["cause"] == "saturation"
    trip_ns = contract.stamp_to_ns(events[0].header.stamp)
    assert trip_ns == round(float(values["t_s"]) * 1e9)
    for _ in range(30):  # the hold: no gravity on this arm, at rest: zero torque, ramped
        assert next_state()
    after = [c for c in h.commands if contract.stamp_to_ns(c.header.stamp) > trip_ns]
    assert max(abs(e) for c in after for e in c.effort) <= 100.0
    assert list(h.commands[-1].effort) == [0.0] * 4
    assert h.spin_until(
        lambda: any(
            st.level == ERROR and "guard tripped" in st.message
            for d in h.diags
            for st in d.status
            if st.name.startswith(contract.CONTROLLER_NODE)
        ),
        timeout=5.0,
    )
    client = h.probe.create_client(Trigger, f"/{contract.CONTROLLER_NODE}/recover")
    assert client.wait_for_service(timeout_sec=5.0)

    def call():
        fut = client.call_async(Trigger.Request())
        assert h.spin_until(fut.done)
        return fut.result()

    assert next_state(dq=np.array([0.0, 0.3, 0.0, 0.0]))
    r = call()
    assert not r.success
    assert r.message == ERR_MOVING.format(speed=0.3, limit=P["guard.recover_max_joint_speed"])
    assert next_state()
    r = call()
    assert not r.success and r.message.startswith("the law's torque is still beyond")
    assert len(events) == 1 and h.ctl.core.guard.tripped is not None
    # the cause gone (limits the law's torque fits in): accepted
    assert h.ctl.set_parameters([Parameter("torque_limits", value=[1e5] * 4)])[0].successful
    assert next_state()
    r = call()
    assert r.success and r.message.startswith("recovered at t = "), r.message
    assert h.spin_until(lambda: len(events) == 2)
    assert events[1].status[0].level == OK
    assert {kv.key: kv.value for kv in events[1].status[0].values}["event"] == "recover"
    assert h.ctl.core.guard.tripped is None and h.ctl.core.guard.trips == 1
    # the law again, toward X held where the arm was: a displaced joint is pushed back
    # (the hold, at rest and without gravity, would command nothing)
    k[0] += 1
    n = len(h.commands)
    h.state(k[0] * 1_000_000, q=Q0 + np.array([0.0, 0.01, 0.0, 0.0]))
    assert h.spin_until(lambda: len(h.commands) > n)
    assert h.commands[-1].effort[1] < -0.1


def test_a_ros_run_that_diverges_publishes_records_and_exits_4_as_the_inproc_run(tmp_path):
    from procs import RIC, ros_env

    from ric_bringup.analysis.control_verdict import guard_events
    from ric_bringup.record.recording import read_recording

    cfg = {"ric_controller": {"ros__parameters": {**X30, **UNCLAMPED}}}
    cfg["ric_sim"] = {"ros__parameters": {"effort_limits": [1e6] * 4}}
    path = tmp_path / "diverging.yaml"
    path.write_text(yaml.safe_dump(cfg))
    runs = {}
    for transport in ("ros", "inproc"):
        out = tmp_path / transport
        r = subprocess.run(
            [RIC, "run", "--scenario", "paper", "--config", str(path), "--duration", "0.5"]
            + ["--no-plot", "--transport", transport, "--out", str(out)],
            capture_output=True,
            text=True,
            env=ros_env(),
            timeout=300,
        )
        assert r.returncode == 4, (transport, r.stdout, r.stderr)
        m = json.loads((out / "metrics.json").read_text())
        runs[transport] = (m, guard_events(read_recording(out)[0]))
    (ros, ros_events), (inproc, inproc_events) = runs["ros"], runs["inproc"]
    assert ros["guard"]["trips"] == 1 and ros["healthy"]
    # the node trips at the state the in-process core trips at, for the same cause
    assert ros["guard"]["first_trip_s"] == inproc["guard"]["first_trip_s"]
    assert ros["guard"]["first_cause"] == inproc["guard"]["first_cause"] == "ripple_growth"
    assert [e["event"] for e in ros_events] == ["trip"]
    assert ros_events[0]["message"] == inproc_events[0]["message"]


def test_recover_on_a_diverging_run_is_refused_while_the_arm_moves_then_it_trips_again():
    """In-process, step by step: the paper x30 (clamped) trips; ~/recover at once is
    refused (the joints still move), once the hold has stopped them it is accepted, and
    with the gains that diverged still set the loop diverges and trips again, counted."""
    from ric_bringup.running.inproc import build
    from ric_bringup.running.scenarios import prepare_config
    from ric_sim.ft_output import ft_output

    cfg = prepare_config(scenario="paper", params={"ric_controller": X30})
    sim, sim_p, ctl, _ = build(cfg)
    ft = ft_output(sim_p)
    try:

        def step():
            ns, s = sim.stamp_ns, sim.state
            force, torque = ft.wrench(ns, s.force, s.torque)
            ctl.add_wrench(ns, sim.world.wrench_frame, force, torque)
            out = ctl.step(ns, s.q, s.dq)
            sim.answer(sim.clamp(out.tau))
            return ns, s

        while ctl.guard.tripped is None and sim.stamp_ns < 1_000_000_000:
            step()
        trip = ctl.guard.tripped
        assert trip is not None and trip.t_ns < 300_000_000
        ok, why = ctl.recover()
        assert not ok and why.startswith("the arm still moves")
        while True:  # held until the joints are at rest
            _, s = step()
            if np.abs(s.dq).max() < P["guard.recover_max_joint_speed"]:
                break
        ok, why = ctl.recover()
        assert ok, why
        assert ctl.guard.tripped is None and ctl.guard.trips == 1
        start = sim.stamp_ns
        while ctl.guard.tripped is None and sim.stamp_ns < start + 1_000_000_000:
            step()
        assert ctl.guard.trips == 2  # the same gains, the same loop: tripped again
        assert [e.kind for e in ctl.guard.take_events()] == ["trip", "recover", "trip"]
    finally:
        sim.world.close()
