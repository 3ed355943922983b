"""`ric compare` when a run goes wrong: an unhealthy run keeps its column and makes the
comparison exit 3 naming the mode and the cause; a run that leaves no metrics makes it
exit 1 naming each such mode and what it said, with no traceback and no table. Every mode
runs to its end either way."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import yaml
from procs import RIC, alive, children, node_children, ros_env, wait_for

CONFIG = Path(__file__).resolve().parents[1] / "config" / "crank_task.yaml"
MODES = ("conventional", "ric", "consistent")


def crank_config(tmp_path, section, **params):
    cfg = yaml.safe_load(CONFIG.read_text())
    cfg.setdefault(section, {"ros__parameters": {}})["ros__parameters"].update(params)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def compare(out, *args):
    return subprocess.run(
        [RIC, "compare", "--out", str(out), "--jobs", "3", *args],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_an_unhealthy_run_keeps_its_column_and_the_comparison_exits_3_naming_it(tmp_path):
    # a health limit no lockstep run meets: 1000 times faster than real time, from the
    # params file's ric_run section as a user would set one for a slow machine
    cfg = crank_config(tmp_path, "ric_run", **{"health.min_realtime_factor": 1000.0})
    out = tmp_path / "cmp"
    # the margin is not this test's subject: --no-margin, which each run must then honour
    p = compare(out, "--config", str(cfg), "--duration", "0.3", "--no-margin")
    assert p.returncode == 3, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    table = (out / "compare.md").read_text()
    assert (out / "compare.png").exists()
    for mode in MODES:
        m = json.loads((out / mode / "metrics.json").read_text())
        assert m["stable_by"] == "signals" and not (out / mode / "margin.json").exists()
        assert not m["healthy"] and m["health"]["limits"]["min_realtime_factor"] == 1000.0
        assert f"the {mode} run was not healthy: realtime factor" in p.stderr, p.stderr
        assert f"**The `{mode}` run was not healthy**: realtime factor" in table
        assert "at least 1000" in table
        assert f"`{mode}`" in table.splitlines()[4]  # its column in the table's heading


def test_a_run_that_leaves_no_metrics_fails_the_comparison_naming_each_mode(tmp_path):
    cfg = crank_config(tmp_path, "ric_controller", urdf_path=str(tmp_path / "no_such_arm.urdf"))
    out = tmp_path / "cmp"
    p = compare(out, "--config", str(cfg), "--duration", "0.3")
    assert p.returncode == 1, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    for mode in MODES:
        assert f"the {mode} run failed (exit code" in p.stderr, p.stderr
        # each run refuses the missing URDF before its nodes start (exit 2)
        assert f"ended with exit code 2: {mode}" in p.stdout  # the progress, as it happens
    assert "no_such_arm.urdf" in p.stderr  # what the runs said: the cause
    assert not (out / "compare.md").exists()


def test_a_duration_that_is_no_positive_number_is_refused_before_any_run(tmp_path):
    for bad in ("0", "-1", "nan"):
        p = compare(tmp_path / "cmp", "--duration", bad)
        assert p.returncode == 2, (bad, p.stdout, p.stderr)
        assert "--duration" in p.stderr and "above 0" in p.stderr
        assert not (tmp_path / "cmp").exists()


def test_ctrl_c_stops_every_run_and_exits_130(tmp_path):
    """SIGINT to `ric compare` alone (not its process group, so the runs hear it from
    ric compare only): every running `ric run` is stopped with its nodes, and the
    comparison exits 130 saying so, with no table."""
    out = tmp_path / "cmp"
    p = subprocess.Popen(
        [RIC, "compare", "--out", str(out), "--jobs", "2", "--duration", "30"],
        env=ros_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # Ctrl-C's default action, whatever this suite inherited: a shell without job
        # control starts a background command with SIGINT ignored, and the child would
        # inherit that (then ignore the test's SIGINT, as it should)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        # both runs started and their nodes up: 2 ric run children with 2 nodes each
        runs = wait_for(lambda: len(children(p.pid)) == 2 and children(p.pid), 60)
        assert runs, "ric compare did not start two runs"
        nodes = {pid: node_children(pid) for pid in runs}
        assert all(nodes.values()), nodes
        time.sleep(1.0)
        os.kill(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130, err
    assert "ric compare: interrupted; runs stopped" in err and "Traceback" not in err
    left = [pid for pid in [*runs, *(k for n in nodes.values() for k in n)] if alive(pid)]
    assert not left, f"left running: {left}"
    assert not (out / "compare.md").exists()
