"""Simulator and controller on two hosts: two network namespaces joined by a veth pair,
an explicit domain id, discovery by static peer (ROS_STATIC_PEERS) with automatic
discovery still limited to each host (LOCALHOST)."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from ric_bringup.paths import DEFAULT_CONFIG
from ric_bringup.running.rosenv import reserve_domain, ros_environment

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("ip") is None,
    reason="network namespaces need root and iproute2",
)


def sh(*args):
    subprocess.run(args, check=True, capture_output=True)


@pytest.fixture
def two_hosts():
    """Namespaces A (10.213.7.1) and B (10.213.7.2) joined by a veth pair; removed after."""
    tag = str(os.getpid() % 100000)
    a, b, va, vb = f"ricA{tag}", f"ricB{tag}", f"rva{tag}", f"rvb{tag}"
    sh("ip", "netns", "add", a)
    sh("ip", "netns", "add", b)
    try:
        sh("ip", "link", "add", va, "type", "veth", "peer", "name", vb)
        sh("ip", "link", "set", va, "netns", a)
        sh("ip", "link", "set", vb, "netns", b)
        for ns, dev, addr in ((a, va, "10.213.7.1/30"), (b, vb, "10.213.7.2/30")):
            sh("ip", "-n", ns, "addr", "add", addr, "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        yield {"A": (a, "10.213.7.1"), "B": (b, "10.213.7.2")}
    finally:
        subprocess.run(["ip", "netns", "del", a], capture_output=True)
        subprocess.run(["ip", "netns", "del", b], capture_output=True)


def test_simulator_and_controller_on_two_hosts(two_hosts, tmp_path):
    res = reserve_domain()
    try:
        params = tmp_path / "params.yaml"
        params.write_text(
            DEFAULT_CONFIG.read_text() + "\nric_sim:\n  ros__parameters:\n    stop_at_s: 1.0\n"
            # held at t = 0 until the probe, once it sees the states, starts
            # it: on a loaded machine discovery can take longer than the run
            "    wait_for_start: true\n"
        )
        (a, ip_a), (b, ip_b) = two_hosts["A"], two_hosts["B"]

        def env(peer):
            e = ros_environment(res.domain_id)
            e["ROS_STATIC_PEERS"] = peer
            return e

        def start(ns, peer, *cmd, **kw):
            return subprocess.Popen(
                ["ip", "netns", "exec", ns, sys.executable, *cmd], env=env(peer), **kw
            )

        def node(ns, peer, package, log):
            """The node of ``package`` with the parameters, its output in ``log``.log."""
            out = open(tmp_path / f"{log}.log", "w")
            return start(
                ns,
                peer,
                "-m",
                package,
                "--ros-args",
                "--params-file",
                str(params),
                stdout=out,
                stderr=subprocess.STDOUT,
            )

        sim = node(a, ip_b, "ric_sim", "sim")
        ctl = node(b, ip_a, "ric_controller", "ctl")
        try:
            probe = start(
                a,
                ip_b,
                "-m",
                "ric_lab.probe",
                "1.0",
                "--start",
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            out, err = probe.communicate(timeout=120)
            assert probe.returncode == 0, f"{out}\n{err}\n" + (tmp_path / "sim.log").read_text()
            seen = json.loads(out)
            # the simulator on A stepped to t = 1 s answered by the controller on B, and the
            # crank turned (the turn is under way at t = 1 s)
            assert seen["last_stamp_s"] >= 1.0
            assert seen["commands"] >= 900
            assert abs(seen["last_crank"] - seen["first_crank"]) > 1.0
        finally:
            for p in (ctl, sim):
                p.send_signal(2)
            for p in (ctl, sim):
                p.wait(timeout=10)
        assert "controller answered at t = 0.000 s" in (tmp_path / "sim.log").read_text()
    finally:
        res.release()
        from ric_bringup.running.shm import remove_stale_fastdds_files

        remove_stale_fastdds_files()


LOOK = """import json, sys, time
import rclpy
rclpy.init()
n = rclpy.create_node("look")
end = time.monotonic() + float(sys.argv[2])
while True:
    names = sorted(x for x, _ in n.get_node_names_and_namespaces())
    if sys.argv[1] in names or time.monotonic() > end:
        break
    time.sleep(0.1)
print(json.dumps(names))
"""


def look(ns, env, name, seconds):
    """Node names seen from namespace ``ns`` once ``name`` shows up or after ``seconds``;
    the look-up process must itself have worked (exit 0, its own node in the graph)."""
    p = subprocess.run(
        ["ip", "netns", "exec", ns, sys.executable, "-c", LOOK, name, str(seconds)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, f"the look-up failed ({p.returncode}): {p.stderr}"
    names = json.loads(p.stdout)
    assert "look" in names, names
    return names


def test_without_a_static_peer_the_hosts_do_not_see_each_other(two_hosts, tmp_path):
    res = reserve_domain()
    try:
        (a, _), (b, _) = two_hosts["A"], two_hosts["B"]
        e = ros_environment(res.domain_id)
        ctl = subprocess.Popen(
            ["ip", "netns", "exec", b, sys.executable, "-m", "ric_controller"],
            env=e,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            # the controller is up and seen on its own host ...
            assert "ric_controller" in look(b, e, "ric_controller", 60)
            # ... and not from the other host (an absence: watched for 4 s)
            names = look(a, e, "ric_controller", 4)
            assert "ric_controller" not in names, names
        finally:
            ctl.send_signal(2)
            ctl.wait(timeout=10)
    finally:
        res.release()
        from ric_bringup.running.shm import remove_stale_fastdds_files

        remove_stale_fastdds_files()
