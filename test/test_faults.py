"""Faults and attacks on a running system: hostile publishers, parameter abuse, killed
nodes, singular postures. Every fault must end in a refusal or a brake, never in motion."""

import contextlib
import math
import os
import random
import signal
import subprocess
import time

import numpy as np
import pytest
import rclpy
from conftest import PLANAR_URDF
from geometry_msgs.msg import WrenchStamped
from helpers import param_value
from procs import RIC, alive, fastdds_files_of, left_behind, ros_env
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_bringup import run
from ric_bringup.running.orchestrator import System, prepare_config
from ric_bringup.running.shm import owned_by
from ric_controller.core import GAIN_PARAMS
from ric_controller.model import RobotModel

ARM = ["joint1", "joint2", "joint3", "joint4"]
Q0 = np.deg2rad([90.0, 30.0, -110.0, -40.0])
MARK = 77.7  # an effort no real command has: if it is ever applied, an attack got through


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    cfg = prepare_config(mode="ric", lockstep=False, params={"ric_sim": {"rate_hz": 500.0}})
    with System(cfg, tmp_path_factory.mktemp("faults")) as system:
        yield system
        _keep_what_the_nodes_sent(system.monitor)


def settle(system, wall_s):
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        system.check()
        system.monitor.spin(0.02)


def diag(system, node, key):
    return int(float(system.monitor.diagnostics.get(f"{node}: loop", {}).get(key, 0)))


def hostile_commands(now_ns):
    """(message, the simulator's rejection kind) for every hostile command variant."""

    def cmd(effort, names=ARM, stamp=now_ns):
        return contract.effort_command_msg(stamp, names, effort)

    short = cmd([MARK] * 4)
    short.effort = [MARK] * 3
    return [
        (cmd([math.nan, 0.0, 0.0, 0.0]), "non_finite"),
        (cmd([0.0, math.inf, 0.0, 0.0]), "non_finite"),
        (cmd([1e9, 0.0, 0.0, 0.0]), "out_of_range"),
        (short, "length"),
        (cmd([MARK] * 4, names=["joint1", "joint2", "joint3", "gripper"]), "names"),
        (cmd([MARK] * 4, stamp=1_000), "past_stamp"),
        (cmd([MARK] * 4, stamp=now_ns + 10**12), "future_stamp"),
    ]


def hostile_states(now_ns):
    """(message, the controller's rejection kind) for every hostile state variant. None is
    stamped as a state of the simulator can be (a multiple of its step): a command that
    answers one of them would show by its stamp."""
    names = ARM + [contract.CRANK_JOINT]

    def state(q, dq=(0.0,) * 5, names=names, stamp=now_ns + 1):
        return contract.joint_state_msg(stamp, names, q, dq, [0.0] * len(names))

    short = state([*Q0, math.pi])
    short.position = list(Q0)
    return [
        (state([math.nan, *Q0[1:], math.pi]), "state_non_finite"),
        (state([*Q0, math.pi], dq=(0.0, math.inf, 0.0, 0.0, 0.0)), "state_non_finite"),
        (state([1e9, *Q0[1:], math.pi]), "state_out_of_range"),
        (short, "state_length"),
        (state([*Q0[:3], 0.0], names=["joint1", "joint2", "joint3", "elbow"]), "state_names"),
        (state([*Q0, math.pi], stamp=1_001), "state_past_stamp"),
        (state([*Q0, math.pi], stamp=now_ns + 10**12 + 1), "state_future_stamp"),
    ]


def wait_diag(system, pred, timeout=60.0):
    """Spin until ``pred()`` holds (on diagnostics, which come once a second)."""
    end = time.monotonic() + timeout
    while not pred() and time.monotonic() < end:
        system.check()
        system.monitor.spin(0.05)
    return pred()


def steady(system, read, rounds: int = 30):
    """``read()`` once two reports of each node in a row give the same value (every message
    sent has then been taken and counted)."""
    previous = None
    for _ in range(rounds):
        value = read()
        if value == previous:
            return value
        previous = value
        system.monitor.collect_final_diagnostics(timeout=5.0)  # the next report of each node
    raise AssertionError(f"the counts never settled: {previous}")


BURSTS = 300  # of every variant on both topics: 2100 messages each
STEP_NS = round(1e9 / 500.0)


def sim_now_ns(mon) -> int:
    """Newest simulation time the controller answered [ns]: the monitor's own view of it
    (the newest /joint_states) counts the hostile states too, stamped 1000 s ahead."""
    return max(0, mon.last_stamp_ns(contract.CONTROLLER_TOPICS["torques"]))


def _keep_what_the_nodes_sent(mon) -> None:
    """Drop what the hostile publishers sent from what the monitor kept: the series the
    fixture builds at its end take every message of the control topics, and one that is
    malformed crashed them before monitor.simulator_states kept only the simulator's."""

    def ours(topic, data):
        try:
            msg = deserialize_message(data, mon.types[topic])
        except Exception:  # raw bytes that are no message
            return False
        if topic == contract.EFFORT_COMMANDS:
            e = np.array(msg.effort)
            return (
                list(msg.name) == ARM
                and e.shape == (4,)
                and np.all(np.isfinite(e))
                and np.all(np.abs(e) <= 1e5)
                and MARK not in e
            )
        ok = contract.stamp_to_ns(msg.header.stamp) % STEP_NS == 0
        if topic == contract.JOINT_STATES:
            ok = ok and list(msg.name) == ARM + [contract.CRANK_JOINT] and len(msg.position) == 5
        return ok

    mon.spin(0.5)  # what was still on its way
    for topic in (contract.JOINT_STATES, contract.WRENCH, contract.EFFORT_COMMANDS):
        mon.raw[topic][:] = [r for r in mon.raw[topic] if ours(topic, r[1])]


def test_killed_controller_lets_the_simulator_brake_the_arm(tmp_path):
    cfg = prepare_config(mode="ric", lockstep=False, params={"ric_sim": {"rate_hz": 500.0}})
    with System(cfg, tmp_path) as system:
        mon = system.monitor
        while mon.update_sim_time() < 0.8:  # mid-turn: the arm is moving
            mon.spin(0.02)
        n0 = mon.count[contract.JOINT_STATES]
        controller = system.pid(contract.CONTROLLER_NODE)
        its_files = fastdds_files_of([controller])
        assert owned_by([controller]), "the controller owns no Fast DDS file: nothing is tested"
        os.kill(controller, signal.SIGKILL)
        # The recorder's view of simulation time can lag the simulator on a loaded machine,
        # so the kill is dated by the data itself: the last command the controller got out.
        n_cmd, quiet_since = -1, time.monotonic()
        while time.monotonic() - quiet_since < 0.5:
            mon.spin(0.05)
            if mon.count[contract.EFFORT_COMMANDS] != n_cmd:
                n_cmd, quiet_since = mon.count[contract.EFFORT_COMMANDS], time.monotonic()
        cmds = [deserialize_message(d, JointState) for _, d in mon.raw[contract.EFFORT_COMMANDS]]
        t_last = max(contract.stamp_to_ns(c.header.stamp) for c in cmds) * 1e-9
        while mon.update_sim_time() < t_last + 1.5:
            mon.spin(0.02)
        rows = [deserialize_message(d, JointState) for _, d in mon.raw[contract.JOINT_STATES][n0:]]
        t = np.array([contract.stamp_to_ns(m.header.stamp) * 1e-9 for m in rows])
        eff = np.array([m.effort[:4] for m in rows])
        vel = np.array([m.velocity[:4] for m in rows])
        watchdog, step = 0.05, 1.0 / 500.0
        # A process killed half-way through a publication can reach one reader and not the
        # other: the simulator may have applied a last command the monitor never got. Each
        # new command shows as a new applied torque, so that dates it too (a command held
        # past the watchdog shows as the same torque, and is not taken for a new one).
        new = [s for s, a, b in zip(t[1:], eff[:-1], eff[1:]) if np.any(b != a) and np.any(b != 0)]
        if new:
            t_last = max(t_last, new[-1] - step)
        late = t > t_last + watchdog + 2 * step
        assert late.sum() > 500  # a second of simulation after the controller went silent
        np.testing.assert_array_equal(eff[late], 0.0)  # zero torque after the watchdog
        assert np.abs(vel[-1]).max() < 0.05, "the arm did not come to rest"
        assert int(float(mon.diagnostics[f"{contract.SIM_NODE}: loop"]["watchdog_trips"])) >= 1
        with pytest.raises(Exception, match="ric_controller stopped unexpectedly"):
            system.check()
    # None of the files the killed controller used is left unowned: its own, and those it
    # shared with its peers (a port is removed by the last process that closes it, and a
    # killed one never does). A port number another run has taken over meanwhile is its.
    assert left_behind(its_files) == []


def rows(mon, topic, since=0):
    """(stamps [ns], efforts (n, 4)) of what the monitor got on ``topic`` since row ``since``."""
    msgs = [deserialize_message(d, JointState) for _, d in mon.raw[topic][since:]]
    return (
        np.array([contract.stamp_to_ns(m.header.stamp) for m in msgs]),
        np.array([list(m.effort[:4]) for m in msgs]),
    )


def wait_until_the_simulation_goes_on_without_commands(system, lead_ns: int) -> None:
    """Until the simulation has gone on for ``lead_ns`` without a new command reaching the
    monitor: the stopped controller has stopped sending."""
    mon = system.monitor
    end = time.monotonic() + 60.0
    n_cmd, since = -1, 0
    while True:
        system.check()
        mon.spin(0.05)
        if mon.count[contract.EFFORT_COMMANDS] != n_cmd:
            n_cmd, since = (
                mon.count[contract.EFFORT_COMMANDS],
                mon.last_stamp_ns(contract.JOINT_STATES),
            )
        elif mon.last_stamp_ns(contract.JOINT_STATES) >= since + lead_ns:
            return
        assert time.monotonic() < end, "the simulator did not go on without the controller"


def run_until(system, t_s):
    """Spin the monitor, checking the nodes, until the simulation time is ``t_s`` [s]."""
    while system.monitor.update_sim_time() < t_s:
        system.check()
        system.monitor.spin(0.02)


@contextlib.contextmanager
def controller_stopped(system):
    """The controller's process stopped (SIGSTOP) in the block and continued (SIGCONT)
    after it, however the block ends."""
    ctl = system.pid(contract.CONTROLLER_NODE)
    os.kill(ctl, signal.SIGSTOP)
    try:
        yield
    finally:
        os.kill(ctl, signal.SIGCONT)


@pytest.mark.parametrize("fallback", ["zero", "hold"])
def test_hung_controller_in_lockstep_gets_the_fallback_until_it_answers_again(tmp_path, fallback):
    """SIGSTOP: each step waits ``deadline_s`` for the answer, then applies ``fallback`` (zero
    torque, or the last command applied again) and counts a missed deadline; SIGCONT: the
    controller answers again and the simulator applies its commands."""
    step_ns = 1_000_000
    cfg = prepare_config(
        mode="ric", lockstep=True, params={"ric_sim": {"deadline_s": 0.2, "fallback": fallback}}
    )
    with System(cfg, tmp_path) as system:
        mon = system.monitor
        run_until(system, 0.5)  # mid-turn: the arm is moving
        missed0 = diag(system, contract.SIM_NODE, "missed_deadlines")
        with controller_stopped(system):
            # The simulator's own count dates the stop: on a loaded machine the monitor can
            # take a backlog of states before the commands that came with them, and so see
            # the simulation "go on without commands" before the controller has missed a
            # single deadline.
            assert wait_diag(
                system,
                lambda: diag(system, contract.SIM_NODE, "missed_deadlines") - missed0 >= 5,
            ), "the simulator did not miss deadlines while the controller was stopped"
            wait_until_the_simulation_goes_on_without_commands(system, 5 * step_ns)
            n_stopped = len(mon.raw[contract.JOINT_STATES])
            s_cont = mon.last_stamp_ns(contract.JOINT_STATES)
        n_cmd = mon.count[contract.EFFORT_COMMANDS]
        while mon.count[contract.EFFORT_COMMANDS] < n_cmd + 200:  # answering again
            system.check()
            mon.spin(0.05)
        stamps, applied = rows(mon, contract.JOINT_STATES)
        cmd_t, cmd = rows(mon, contract.EFFORT_COMMANDS)
        after = {s: a for s, a in zip(stamps, applied)}  # state s: what step s - 1 applied
        command = {s: c for s, c in zip(cmd_t, cmd)}
        # the first answer after the resume, and the last command applied before the stop
        # (a controller stopped half-way through a step may send that step's answer once
        # it resumes: too late, it is not applied)
        t_resume = cmd_t[cmd_t >= s_cont].min()
        t_c = max(
            s
            for s in command
            if s < s_cont
            and s + step_ns in after
            and np.array_equal(after[s + step_ns], command[s])
        )
        last = command[t_c]
        # every state after it up to that first answer shows the fallback
        fallback_steps = [s for s in after if t_c + step_ns < s <= t_resume]
        assert len(fallback_steps) >= 3 and len(fallback_steps) == (t_resume - t_c) // step_ns - 1
        expect = last if fallback == "hold" else np.zeros(4)
        for s in fallback_steps:
            np.testing.assert_array_equal(after[s], expect)
        # counted: at least the fallback steps seen (more may come before the resume)
        assert wait_diag(
            system,
            lambda: (
                diag(system, contract.SIM_NODE, "missed_deadlines") - missed0 >= len(fallback_steps)
            ),
        )
        # and after the resume the simulator applies the controller's commands again
        answered = {s: c for s, c in zip(cmd_t, cmd) if s > t_resume}
        # (an answer that missed its deadline on a loaded machine gets the fallback instead)
        late = [s for s in sorted(answered)[-100:] if s + step_ns in after]
        assert len(late) > 50
        applied_answer = 0
        for s in late:
            fallback_now = after[s] if fallback == "hold" else np.zeros(4)
            if np.array_equal(after[s + step_ns], answered[s]):
                applied_answer += 1
            else:
                np.testing.assert_array_equal(after[s + step_ns], fallback_now)
        assert applied_answer >= 10, applied_answer
        assert n_stopped < len(mon.raw[contract.JOINT_STATES])


def test_hung_controller_in_realtime_lets_the_watchdog_brake_until_it_answers_again(tmp_path):
    """SIGSTOP: once the newest command is older than ``watchdog_s`` the simulator applies
    zero torque and reports the watchdog; SIGCONT: the controller answers again, the
    simulator applies its commands and the watchdog is released."""
    step_ns, watchdog_ns = 2_000_000, 50_000_000
    cfg = prepare_config(mode="ric", lockstep=False, params={"ric_sim": {"rate_hz": 500.0}})
    with System(cfg, tmp_path) as system:
        mon = system.monitor
        run_until(system, 0.5)
        trips0 = diag(system, contract.SIM_NODE, "watchdog_trips")
        with controller_stopped(system):
            wait_until_the_simulation_goes_on_without_commands(system, 300_000_000)
            mon.collect_final_diagnostics(timeout=5.0)
            assert mon.diagnostics[f"{contract.SIM_NODE}: loop"]["watchdog_active"] == "True"
            t_stop_seen = mon.update_sim_time()
            s_cont = mon.last_stamp_ns(contract.JOINT_STATES)
        assert wait_diag(
            system,
            lambda: mon.diagnostics[f"{contract.SIM_NODE}: loop"].get("watchdog_active") == "False",
        ), "the watchdog was not released"
        n_cmd = mon.count[contract.EFFORT_COMMANDS]
        while mon.count[contract.EFFORT_COMMANDS] < n_cmd + 100:
            system.check()
            mon.spin(0.05)
        stamps, applied = rows(mon, contract.JOINT_STATES)
        cmd_t, cmd = rows(mon, contract.EFFORT_COMMANDS)
        t_resume = cmd_t[cmd_t >= s_cont].min()  # as in lockstep: the first answer after it
        t_c = cmd_t[cmd_t < s_cont].max()  # the last before the stop (or its late answer)
        braked = (stamps > t_c + watchdog_ns + 2 * step_ns) & (stamps <= t_resume)
        assert braked.sum() > 0 and stamps[braked].max() * 1e-9 >= t_stop_seen - 1e-9
        np.testing.assert_array_equal(applied[braked], 0.0)
        assert diag(system, contract.SIM_NODE, "watchdog_trips") >= trips0 + 1
        # after the resume: every effort applied is one of the controller's commands
        resumed = stamps > t_resume + step_ns
        sent = {tuple(c) for c in cmd}
        assert resumed.sum() > 50
        assert all(tuple(a) in sent for a in applied[resumed][-50:])
        assert np.abs(applied[resumed][-50:]).max() > 0.0


def test_killed_simulator_is_reported_by_the_controller_and_ric_run(tmp_path):
    cfg = prepare_config(mode="ric", lockstep=False, params={"ric_sim": {"rate_hz": 500.0}})
    with System(cfg, tmp_path / "a") as system:
        mon = system.monitor
        while mon.update_sim_time() < 0.3:
            mon.spin(0.02)
        n_cmd = mon.count[contract.EFFORT_COMMANDS]
        os.kill(system.pid(contract.SIM_NODE), signal.SIGKILL)
        end = time.monotonic() + 60.0  # a wait for the report, not a bound on its delay
        stale = False
        while time.monotonic() < end and not stale:
            mon.spin(0.05)
            stale = (
                mon.diagnostics.get(f"{contract.CONTROLLER_NODE}: loop", {}).get("stale_state")
                == "True"
            )
        assert stale, "the controller did not report the stale state"
        sent_after = mon.count[contract.EFFORT_COMMANDS] - n_cmd
        mon.spin(1.0)
        assert mon.count[contract.EFFORT_COMMANDS] - n_cmd == sent_after  # it stopped sending
    p = subprocess.Popen(
        [RIC, "run", "--duration", "60", "--no-plot", "--out", str(tmp_path / "b")],
        env=ros_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    from procs import node_children, wait_for

    kids = node_children(p.pid)
    bag = tmp_path / "b" / "b_0.mcap"  # the MCAP file of the run's rosbag2 bag
    assert wait_for(lambda: bag.exists() and bag.stat().st_size > 200_000, 60)
    shm_files = fastdds_files_of([p.pid, *kids])
    sim = next(pid for pid, cmd in kids.items() if "ric_sim" in cmd)
    os.kill(sim, signal.SIGKILL)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 1 and "ric_sim stopped unexpectedly (killed by SIGKILL)" in err
    assert not any(alive(pid) for pid in kids)
    assert shm_files and left_behind(shm_files) == [], "Fast DDS files were left in /dev/shm"


@pytest.mark.parametrize(
    "case,params",
    [
        ("stretched arm", {"/**": {"initial_joint_angles_deg": [0.0, 0.0, 0.0, 0.0]}}),
        ("crank beyond reach", {"/**": {"crank": {"radius": 0.6}}}),
    ],
)
def test_singular_posture_and_unreachable_trajectory_keep_torques_finite(tmp_path, case, params):
    from ric_bringup.analysis.plots import load_run

    # in one process: the law's numbers are the subject, not a process's fault (the
    # in-process run is the ROS run bit for bit, test_inproc.py; a torque the node would
    # not send is the same missed command there)
    m = run(mode="ric", duration=2.5, out=tmp_path, params=params, transport="inproc")
    assert m["finite"]
    assert m["peak_torque_nm"] <= 100.0 + 1e-9
    series = load_run(tmp_path)["series"]
    assert np.all(np.isfinite(series["tau"]))
    assert np.abs(series["cmd_effort"]).max() <= 100.0 + 1e-9


def test_two_runs_in_parallel_do_not_see_each_other(tmp_path):
    cfg = prepare_config(mode="ric", lockstep=True)
    with System(cfg, tmp_path / "a") as a, System(cfg, tmp_path / "b") as b:
        assert a.domain_id != b.domain_id
        for s in (a, b):
            s.monitor.spin(0.5)
            names = [n for n, _ in s.monitor.node.get_node_names_and_namespaces()]
            assert names.count(contract.SIM_NODE) == 1, names
            assert names.count(contract.CONTROLLER_NODE) == 1, names
            assert s.monitor.node.count_publishers(contract.JOINT_STATES) == 1


# -- the shared realtime system (the module fixture ``live``) ------------------------------
# These three come last: pytest starts a module fixture at its first test and stops it at
# the end of the module, so the system runs only while they do, not (recording at 500 Hz)
# behind the killed and hung runs above, whose subject is their own timing.
def test_hostile_publisher_is_refused_counted_and_applies_nothing(live):
    settle(live, 1.0)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=live.domain_id)
    node = rclpy.create_node("hostile", context=ctx)
    pub_cmd = node.create_publisher(JointState, contract.EFFORT_COMMANDS, contract.COMMAND_QOS)
    pub_state = node.create_publisher(JointState, contract.JOINT_STATES, contract.STATE_PUB_QOS)
    pub_wrench = node.create_publisher(WrenchStamped, contract.WRENCH, contract.STATE_PUB_QOS)
    mon = live.monitor
    sim_kinds = ("non_finite", "out_of_range", "length", "names", "past_stamp", "future_stamp")
    ctl_kinds = (
        "state_non_finite",
        "state_out_of_range",
        "state_length",
        "state_names",
        "state_past_stamp",
        "state_future_stamp",
    )

    def counts():
        return (
            {k: diag(live, contract.SIM_NODE, f"rejected_{k}") for k in sim_kinds},
            {k: diag(live, contract.CONTROLLER_NODE, f"rejected_{k}") for k in ctl_kinds},
        )

    try:
        # Matched on the publisher's side is not yet matched on the nodes' side: what is
        # sent before that is lost. So a warm-up until both nodes count what comes, and the
        # counts of before the attack once they are steady.
        while pub_cmd.get_subscription_count() < 2 or pub_state.get_subscription_count() < 2:
            mon.spin(0.02)
        first = counts()
        end = time.monotonic() + 60.0
        while (
            counts()[0]["names"] == first[0]["names"]
            or counts()[1]["state_names"] == first[1]["state_names"]
        ):
            assert time.monotonic() < end, "the nodes never counted a hostile message"
            now_ns = sim_now_ns(mon)
            pub_cmd.publish(hostile_commands(now_ns)[4][0])
            pub_state.publish(hostile_states(now_ns)[4][0])
            mon.spin(0.1)
            live.check()
        sim_before, ctl_before = steady(live, counts)
        sent_cmd, sent_state = {k: 0 for k in sim_kinds}, {k: 0 for k in ctl_kinds}
        n_states0 = mon.count[contract.JOINT_STATES]
        n_torques0 = mon.count[contract.CONTROLLER_TOPICS["torques"]]
        for _ in range(BURSTS):
            now_ns = sim_now_ns(mon)
            for msg, kind in hostile_commands(now_ns):
                pub_cmd.publish(msg)
                sent_cmd[kind] += 1
            # a wrench of the hostile states' stamp first, as the simulator sends one: a
            # state taken for good would then be answered, not wait for its wrench
            pub_wrench.publish(contract.wrench_msg(now_ns + 1, (0.0, 0.0, 0.0)))
            for msg, kind in hostile_states(now_ns):
                pub_state.publish(msg)
                sent_state[kind] += 1
            mon.spin(0.01)  # about 100 bursts a second on each topic
            live.check()  # both nodes still running
        t_attack_end = sim_now_ns(mon)
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    # The simulator's command queue (COMMAND_QOS) is deeper than everything sent: it sees
    # and counts every hostile command, however slowly it is served.
    assert sum(sent_cmd.values()) < contract.COMMAND_QOS.depth

    def since_before():
        sim, ctl = counts()
        return ({k: sim[k] - sim_before[k] for k in sim}, {k: ctl[k] - ctl_before[k] for k in ctl})

    assert wait_diag(live, lambda: since_before()[0] == sent_cmd), (since_before(), sent_cmd)
    # The controller's state queue (CONTROL_QOS, 100 deep, KEEP_LAST: the newest state is
    # what matters) may drop the oldest states when a loaded machine holds the controller
    # up; what it does take is counted, once. Its counts are read once they are steady.
    previous = steady(live, lambda: since_before()[1])
    for kind, n in sent_state.items():
        assert 0 < previous[kind] <= n, f"controller counted {previous[kind]} '{kind}' of {n}"
    # both kept running: the controller answered states the simulator published after the
    # attack (a property, not a rate: on a loaded machine both may have run slowly)
    step_ns = STEP_NS
    settle(live, 0.3)
    torques = [
        deserialize_message(d, JointState)
        for _, d in mon.raw[contract.CONTROLLER_TOPICS["torques"]][n_torques0:]
    ]
    answered = np.array([contract.stamp_to_ns(m.header.stamp) for m in torques])
    assert answered.max() > t_attack_end, "the controller stopped answering"
    # it answered no refused state: every command it sent answers a state of the
    # simulator (the hostile ones are stamped between the simulator's steps, or far off)
    assert np.all(answered % step_ns == 0), answered[answered % step_ns != 0][:5]
    sent = np.array([m.effort[:4] for m in torques])
    limits = RobotModel(PLANAR_URDF).effort_limits
    assert np.all(np.isfinite(sent)) and np.all(np.abs(sent) <= limits)
    # nothing hostile was applied: every effort the simulator applied meanwhile is finite,
    # within the limits and never the mark
    applied = []
    for _, data in mon.raw[contract.JOINT_STATES][n_states0:]:
        msg = deserialize_message(data, JointState)
        if contract.stamp_to_ns(msg.header.stamp) % step_ns == 0:  # the simulator's own
            assert list(msg.name) == ARM + [contract.CRANK_JOINT]
            applied.append(msg.effort[:4])
    applied = np.array(applied)
    assert len(applied) > 0
    assert np.all(np.isfinite(applied)) and np.all(np.abs(applied) <= limits)
    assert MARK not in applied


def garbage(msg) -> list[bytes]:
    """Bytes that are no message of ``msg``'s type: ``msg`` serialized and cut short, and
    a CDR header followed by lengths that run past the end."""
    from rclpy.serialization import serialize_message

    data = serialize_message(msg)
    return [data[: len(data) // 2], data[:9], b"\x00\x01\x00\x00" + b"\xff" * 11]


def test_raw_bytes_that_are_no_message_are_refused_and_counted_as_malformed(live):
    """A raw publisher on every control topic: each node counts what it takes of it as
    ``malformed`` (and as nothing else), and goes on running."""
    mon = live.monitor
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=live.domain_id)
    node = rclpy.create_node("raw_bytes", context=ctx)
    pubs = {
        contract.EFFORT_COMMANDS: (
            node.create_publisher(JointState, contract.EFFORT_COMMANDS, contract.COMMAND_QOS),
            garbage(contract.effort_command_msg(0, ARM, [0.0] * 4)),
        ),
        contract.JOINT_STATES: (
            node.create_publisher(JointState, contract.JOINT_STATES, contract.STATE_PUB_QOS),
            garbage(
                contract.joint_state_msg(
                    0, ARM + [contract.CRANK_JOINT], [0.0] * 5, [0.0] * 5, [0.0] * 5
                )
            ),
        ),
        contract.WRENCH: (
            node.create_publisher(WrenchStamped, contract.WRENCH, contract.STATE_PUB_QOS),
            garbage(contract.wrench_msg(0, (0.0, 0.0, 0.0))),
        ),
    }
    counted = {
        contract.EFFORT_COMMANDS: (contract.SIM_NODE, "rejected_malformed"),
        contract.JOINT_STATES: (contract.CONTROLLER_NODE, "rejected_state_malformed"),
        contract.WRENCH: (contract.CONTROLLER_NODE, "rejected_wrench_malformed"),
    }

    def rejections():
        return {
            n: {k: v for k, v in mon.diagnostics[f"{n}: loop"].items() if k.startswith("rejected_")}
            for n in (contract.SIM_NODE, contract.CONTROLLER_NODE)
        }

    assert wait_diag(
        live,
        lambda: all(
            f"{n}: loop" in mon.diagnostics for n in (contract.SIM_NODE, contract.CONTROLLER_NODE)
        ),
    )
    before = rejections()

    def got(topic):
        node, key = counted[topic]
        return diag(live, node, key) - int(before[node].get(key, 0))

    sent = {t: 0 for t in pubs}
    n_torques0 = mon.count[contract.CONTROLLER_TOPICS["torques"]]
    try:
        # until each node has counted 30 of each topic's (a queue may drop some on a loaded
        # machine, and what is sent before both sides matched is lost)
        end = time.monotonic() + 120.0
        while not all(got(t) >= 30 for t in pubs):
            assert time.monotonic() < end, {t: (got(t), sent[t]) for t in pubs}
            for topic, (pub, variants) in pubs.items():
                for data in variants:
                    pub.publish(data)
                    sent[topic] += 1
            mon.spin(0.02)
            live.check()
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    steady(live, rejections)
    for topic in pubs:
        assert 30 <= got(topic) <= sent[topic], (topic, got(topic), sent[topic])
    # counted as malformed and as nothing else
    after = rejections()
    for n in after:
        changed = {k for k in after[n] if after[n][k] != before[n].get(k, "0")}
        assert changed <= {
            "rejected_commands",
            "rejected_inputs",
            "rejected_malformed",
            "rejected_state_malformed",
            "rejected_wrench_malformed",
        }, changed
    # and the controller goes on answering the simulator
    n_torques = mon.count[contract.CONTROLLER_TOPICS["torques"]]
    settle(live, 0.3)
    assert mon.count[contract.CONTROLLER_TOPICS["torques"]] > n_torques > n_torques0


def bad_values(name, current):
    """Values certainly refused for a parameter whose current value is ``current``."""
    if isinstance(current, list):
        n = len(current)
        out = [
            [math.nan] * n,
            [math.inf] + current[1:],
            current + [1.0],
            current[:-1],
            "text",
            True,
            3,
            [-1.0] + current[1:],
        ]
        if name in ("M_e", "weight"):
            out.append([0.0] + current[1:])
        if name == "q_d_deg":
            out.remove([-1.0] + current[1:])  # a negative angle is a fine angle
        return out
    if isinstance(current, str):
        return ["admittance", "", 3, [1.0]]
    if isinstance(current, bool):
        return ["yes", 1.0]
    return [math.nan, math.inf, -1.0, "text", [1.0, 2.0]]


def good_value(name, current, rng):
    if isinstance(current, list):
        return [v * rng.uniform(0.9, 1.1) for v in current]
    if isinstance(current, str):
        return rng.choice(["ric", "consistent"])
    return current * rng.uniform(0.9, 1.1)


def test_parameter_abuse_is_refused_with_reasons_and_changes_nothing(live):
    client = AsyncParameterClient(live.monitor.node, contract.CONTROLLER_NODE)
    assert client.wait_for_services(timeout_sec=10.0)

    def wait(future):
        end = time.monotonic() + 10.0
        while not future.done() and time.monotonic() < end:
            live.monitor.spin(0.005)
        assert future.done()
        return future.result()

    tunable = [
        "mode",
        *GAIN_PARAMS,
        "trajectory.t_f",
        "force_filter_tau_s",
        "gain_blend_tau_s",
        "singularity_damping",
        "max_torque_step",
        "input_timeout_s",
    ]
    every = tunable + ["urdf_path", "crank.radius", "initial_joint_angles_deg", "friction"]

    def snapshot():
        vals = wait(client.get_parameters(every)).values
        return {n: param_value(v) for n, v in zip(every, vals)}

    rng = random.Random(1234)
    refused = accepted = 0
    for i in range(300):
        before = snapshot()
        kind = rng.random()
        if kind < 0.1:
            request = [Parameter(f"no_such_parameter_{i}", value=1.0)]
        elif kind < 0.2:
            name = rng.choice(["urdf_path", "crank.radius", "friction"])  # read-only
            request = [
                Parameter(
                    name,
                    value=good_value(name, before[name], rng)
                    if name != "urdf_path"
                    else "/tmp/other.urdf",
                )
            ]
        else:
            n_bad = rng.choice([1, 1, 2])
            names = rng.sample(tunable, k=min(len(tunable), n_bad + rng.choice([0, 1, 2])))
            request = []
            for k, name in enumerate(names):
                if k < n_bad:
                    request.append(
                        Parameter(name, value=rng.choice(bad_values(name, before[name])))
                    )
                else:
                    request.append(Parameter(name, value=good_value(name, before[name], rng)))
        atomic = len(request) > 1 or rng.random() < 0.5
        if atomic:
            results = [wait(client.set_parameters_atomically(request)).result]
        else:
            results = wait(client.set_parameters(request)).results
        for r in results:
            assert not r.successful, f"request {i} was accepted: {request}"
            assert r.reason, f"request {i} refused without a reason"
        refused += 1
        assert snapshot() == before, f"request {i} changed a live value: {request}"
        live.check()
        if i % 25 == 0:  # interleave accepted changes, so the refusals meet a moving target
            name = rng.choice(tunable[1:8])
            result = wait(
                client.set_parameters([Parameter(name, value=good_value(name, before[name], rng))])
            ).results[0]
            assert result.successful, result.reason
            accepted += 1
    assert refused == 300 and accepted == 12
    settle(live, 0.5)
    assert diag(live, contract.CONTROLLER_NODE, "non_finite_torques") == 0
