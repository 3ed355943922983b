"""`ric run` says when a run was not healthy: the time source of the controller cannot be
changed under it, and a run whose controller hung (realtime: the watchdog braked; lockstep:
deadlines missed) exits non-zero naming the cause, while a normal run exits 0."""

import json
import os
import re
import signal
import subprocess
import time

import pytest
import yaml
from conftest import CONFIG
from procs import RIC, node_children, ros_env

from ric_bringup.analysis.run_metrics import run_health
from ric_bringup.running.orchestrator import health_limits


def metrics(steps=3000, missed=0, answered=None, rejected=0, finite=True, factor=1.0):
    return {
        "steps": steps,
        "samples": {"states": steps + 1, "commands": steps + 1 if answered is None else answered},
        "rejected_inputs": rejected,
        "finite": finite,
        "realtime_factor": factor,
    }


def diagnostics(missed=0, watchdog=0, skipped=0, non_finite=0):
    return {
        "ric_sim: loop": {"missed_deadlines": str(missed), "watchdog_steps": str(watchdog)},
        "ric_controller: loop": {
            "skipped_late_states": str(skipped),
            "non_finite_torques": str(non_finite),
        },
    }


def test_the_issues_run_is_unhealthy_and_a_normal_one_healthy():
    rt = health_limits("realtime")
    # use_sim_time false at 1 kHz for 120 s: every state skipped, the watchdog braking
    signals, problems = run_health(
        metrics(120_000, answered=400, factor=0.97),
        diagnostics(missed=69_572, watchdog=119_000, skipped=119_500),
        rt,
    )
    assert signals["missed_deadline_share"] == pytest.approx(0.5798, abs=1e-4)
    text = "; ".join(problems)
    assert "missed deadlines: 69572 of 120000 steps (58.0 %), at most 30 %" in text
    assert "watchdog (zero torque): 119000 of 120000 steps" in text
    assert "states skipped by the controller" in text and "states answered" in text
    # 1.5 % missed, a few states skipped: the realtime run of a loaded machine
    assert (
        run_health(
            metrics(3000, answered=2900, factor=0.93), diagnostics(missed=45, skipped=60), rt
        )[1]
        == []
    )
    # lockstep misses no deadline at all; NaN anywhere is never healthy
    lock = health_limits("lockstep")
    assert run_health(metrics(), diagnostics(), lock)[1] == []
    assert "missed deadlines: 1 of 3000 steps" in run_health(metrics(), diagnostics(1), lock)[1][0]
    assert "non-finite" in run_health(metrics(finite=False), diagnostics(), lock)[1][0]
    # the user's limits replace the defaults
    assert (
        run_health(
            metrics(),
            diagnostics(1),
            health_limits("lockstep", {"max_missed_deadline_share": 0.01}),
        )[1]
        == []
    )
    with pytest.raises(ValueError, match="unknown health limits"):
        health_limits("lockstep", {"max_missed": 0.1})


def config_file(tmp_path, **sim):
    cfg = yaml.safe_load((CONFIG / "crank_task.yaml").read_text())
    cfg["ric_sim"]["ros__parameters"].update(sim)
    # The guard off: these tests are about health and its exit codes; a realtime run's
    # missed deadlines can make its loop unstable and trip the guard (exit 4, test_guard.py's
    # subject), as one of them did on a fresh clone (ripple growth at 0.866 s at 500 Hz)
    cfg["ric_controller"]["ros__parameters"]["guard.enabled"] = False
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


class RicRun:
    """`ric run` as a user starts it; its stdout read line by line as it comes."""

    def __init__(self, tmp_path, *args):
        self.out = tmp_path / "run"
        self.p = subprocess.Popen(
            [RIC, "run", "--no-plot", "--out", str(self.out), *args],
            env=ros_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines = []

    def wait_line(self, pattern, timeout=60.0):
        """The first match of ``pattern`` in the lines printed so far or next."""
        end = time.monotonic() + timeout
        for line in self.lines:
            if m := re.search(pattern, line):
                return m
        while time.monotonic() < end:
            line = self.p.stdout.readline()
            if not line:
                break
            self.lines.append(line)
            if m := re.search(pattern, line):
                return m
        raise AssertionError(f"no {pattern!r} in the output: {''.join(self.lines)}")

    def until_sim_time(self, t):
        while float(self.wait_line(r"t = +([0-9.]+) s").group(1)) < t:
            self.lines.clear()

    def finish(self, timeout=120):
        out, err = self.p.communicate(timeout=timeout)
        self.lines.append(out)
        return self.p.returncode, "".join(self.lines), err

    def metrics(self):
        return json.loads((self.out / "metrics.json").read_text())

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.communicate()


def pause_controller(run, wall_s):
    kids = node_children(run.p.pid)
    assert kids, "ric run did not start its two nodes"
    ctl = next(pid for pid, cmd in kids.items() if "ric_controller" in cmd)
    os.kill(ctl, signal.SIGSTOP)
    try:
        time.sleep(wall_s)  # the hang itself: this long without an answer
    finally:
        os.kill(ctl, signal.SIGCONT)


def run_paused(tmp_path, clock, duration, at_s, **sim):
    """`ric run` (``clock``: --realtime or --lockstep) for ``duration`` [s] with the
    simulator's parameters ``sim``, its controller paused for 1 s of wall clock from
    simulation time ``at_s`` [s] on; (exit code, stdout, stderr, metrics)."""
    r = RicRun(
        tmp_path,
        clock,
        "--duration",
        duration,
        "--config",
        str(config_file(tmp_path, **sim)),
        # no margin: not this test's subject (test_margin.py's); its exit code is health's
        # 3, which ric run returns before the control verdict (the margin's, or the
        # torque's signal rule without it) is read
        "--no-margin",
    )
    try:
        r.until_sim_time(at_s)
        pause_controller(r, 1.0)
        code, out, err = r.finish()
    finally:
        r.kill()
    return code, out, err, r.metrics()


def test_realtime_run_refuses_a_new_time_source_and_keeps_answering(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    import ric_msgs_py as contract
    from ric_bringup.analysis.plots import load_run

    # 500 Hz: a rate this 2-core machine holds in realtime while other tests run
    r = RicRun(
        tmp_path,
        "--realtime",
        "--duration",
        "3",
        "--config",
        str(config_file(tmp_path, rate_hz=500.0)),
    )
    try:
        domain = int(r.wait_line(r"ROS domain (\d+)").group(1))
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node("ros2param", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        try:
            r.until_sim_time(0.5)
            client = AsyncParameterClient(node, contract.CONTROLLER_NODE)
            assert client.wait_for_services(timeout_sec=10.0)
            # what `ros2 param set /ric_controller use_sim_time false` sends
            future = client.set_parameters([Parameter("use_sim_time", value=False)])
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            result = future.result().results[0]
            refused_at = float(r.wait_line(r"t = +([0-9.]+) s").group(1))
            assert not result.successful
            assert "use_sim_time" in result.reason and "cannot change" in result.reason
            future = client.get_parameters(["use_sim_time"])
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            assert future.result().values[0].bool_value is True
        finally:
            executor.shutdown()
            node.destroy_node()
            ctx.try_shutdown()
        code, _, err = r.finish()
    finally:
        r.kill()
    assert code in (0, 3), (code, err)  # completed (healthy or not: the wall clock's say)
    # still on simulation time: states after the refusal answered (none if accepted)
    cmd_t = load_run(r.out)["series"]["cmd_t"]
    assert (cmd_t > refused_at + 0.5).sum() > 100, cmd_t[-5:]
    m = r.metrics()
    assert m["health"]["limits"] == health_limits("realtime")
    assert m["healthy"] == (code == 0) and m["healthy"] == (not m["health_problems"])


def test_normal_lockstep_run_is_healthy_and_exits_0(tmp_path):
    # no margin: not this test's subject (test_margin.py's)
    r = RicRun(tmp_path, "--lockstep", "--duration", "1", "--no-margin")
    try:
        code, out, err = r.finish()
    finally:
        r.kill()
    m = r.metrics()
    assert code == 0, (out, err)
    assert "run healthy" in out
    assert m["healthy"] and m["health_problems"] == []
    assert m["health"]["signals"]["missed_deadlines"] == 0
    assert m["health"]["signals"]["answered_state_share"] == 1.0


def test_realtime_run_with_a_hung_controller_exits_non_zero_naming_the_watchdog(tmp_path):
    code, out, err, m = run_paused(tmp_path, "--realtime", "4", 1.0, rate_hz=500.0)
    assert code == 3, (out, err)
    assert not m["healthy"]
    assert "RUN NOT HEALTHY" in out and "watchdog (zero torque)" in err, err
    # braked for most of the pause (0.05 s watchdog): far over the 1 % allowed
    assert m["health"]["signals"]["watchdog_share"] > 0.05


def test_lockstep_run_with_a_controller_paused_past_the_deadline_exits_non_zero(tmp_path):
    # 5 s: the pause at 0.5 s lands inside the run even when its progress lines reach the
    # test late on a loaded machine
    code, out, err, m = run_paused(tmp_path, "--lockstep", "5", 0.5, deadline_s=0.1)
    assert code == 3, (out, err)
    assert re.search(r"missed deadlines: \d+ of 5000 steps .*, at most 0 %", err), err
    assert m["health"]["signals"]["missed_deadlines"] >= 1


def test_the_realtime_factor_counts_the_simulated_time_of_every_segment():
    """After a reset the simulation runs from t = 0 again: a run that kept up advanced the
    sum of its segments, not its planned duration."""
    from ric_bringup.analysis.run_metrics import simulated_span

    assert simulated_span({"segments": []}, 3.0) == 3.0
    reset_at_2 = {
        "segments": [{"t_start_s": 0.0, "t_end_s": 2.0}, {"t_start_s": 0.0, "t_end_s": 3.0}]
    }
    assert simulated_span(reset_at_2, 3.0) == 5.0
    changed_at_1 = {
        "segments": [{"t_start_s": 0.0, "t_end_s": 1.0}, {"t_start_s": 1.0, "t_end_s": 3.0}]
    }
    assert simulated_span(changed_at_1, 3.0) == 3.0
