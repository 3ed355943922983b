"""Two complete arm systems in one ROS domain, one in /left and one in /right
(`ric run --namespace`): every topic of each is in its own namespace, no node of one
touches a topic of the other, and both reach the paper's lockstep result."""

import json
import subprocess
import time

import pytest
import rclpy
from procs import RIC, ros_env

from ric_bringup.record.live_tf import tf_available
from ric_bringup.running.orchestrator import RunError, check_namespace, in_namespace, namespace_args

PAPER_DEG = {"joint1": 0.62, "joint2": 64.47, "joint3": 67.93, "joint4": 0.52}


def test_namespace_helpers():
    assert check_namespace("left") == check_namespace("/left/") == "/left"
    assert check_namespace("") == "" and check_namespace("/arms/left") == "/arms/left"
    with pytest.raises(RunError, match="namespace"):
        check_namespace("le ft")
    cfg = {
        "/**": {"ros__parameters": {"a": 1}},
        "ric_sim": {"ros__parameters": {"b": 2}},
        "/ric_controller": {"ros__parameters": {"c": 3}},
    }
    assert in_namespace(cfg, "/left") == {
        "/**": {"ros__parameters": {"a": 1}},
        "/left/ric_sim": {"ros__parameters": {"b": 2}},
        "/left/ric_controller": {"ros__parameters": {"c": 3}},
    }
    assert namespace_args("/left") == ["-r", "__ns:=/left", "-r", "/clock:=/left/clock"]


def graph(node):
    """{topic: {namespaces of the nodes that publish or subscribe it}} (the ric nodes'
    only: the test's own probe and the monitors are in the root namespace)."""
    out = {}
    for topic, _ in node.get_topic_names_and_types():
        infos = [
            *node.get_publishers_info_by_topic(topic),
            *node.get_subscriptions_info_by_topic(topic),
        ]
        out[topic] = {
            i.node_namespace
            for i in infos
            if i.node_name in ("ric_sim", "ric_controller", "ric_state_publisher")
        }
    return out


def test_two_arm_systems_in_one_domain_keep_to_their_namespaces(tmp_path, domain_id, ros_context):
    runs = {
        ns: subprocess.Popen(
            [
                RIC,
                "run",
                "--lockstep",
                "--no-plot",
                "--no-margin",  # not this test's subject (test_margin.py's)
                "--namespace",
                ns,
                "--domain-id",
                str(domain_id),
                "--out",
                str(tmp_path / ns),
            ],
            env=ros_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for ns in ("left", "right")
    }
    probe = rclpy.create_node("probe", context=ros_context)
    seen = {}
    try:
        # while both run: each node set on its own topics, nothing in the root namespace
        end = time.monotonic() + 120
        while time.monotonic() < end and any(p.poll() is None for p in runs.values()):
            names = set(probe.get_node_names_and_namespaces())
            if {
                ("ric_sim", "/left"),
                ("ric_controller", "/left"),
                ("ric_sim", "/right"),
                ("ric_controller", "/right"),
            } <= names:
                for topic, users in graph(probe).items():
                    seen.setdefault(topic, set()).update(users)
            time.sleep(0.2)
        outs = {ns: p.communicate(timeout=120) for ns, p in runs.items()}
    finally:
        probe.destroy_node()
        for p in runs.values():
            if p.poll() is None:
                p.kill()
                p.communicate()
    for ns, p in runs.items():
        assert p.returncode == 0, (ns, outs[ns])
    assert seen, "the two systems were never up at the same time"
    for base in (
        "joint_states",
        "ft_sensor/wrench",
        "effort_commands",
        "clock",
        "ric_sim/resets",
        "ric_controller/task_state",
        "diagnostics",
        *(("tf", "tf_static") if tf_available() else ()),
    ):
        assert f"/{base}" not in seen, (base, sorted(seen))
        for ns in ("left", "right"):
            assert seen.get(f"/{ns}/{base}") == {f"/{ns}"}, (base, seen.get(f"/{ns}/{base}"))
    for topic, users in seen.items():  # no ric node on the other system's topic
        for ns in ("left", "right"):
            if topic.startswith(f"/{ns}/"):
                assert users <= {f"/{ns}"}, (topic, users)
    for ns in ("left", "right"):
        m = json.loads((tmp_path / ns / "metrics.json").read_text())
        assert m["healthy"] and m["rejected_inputs"] == 0, m["health_problems"]
        assert m["complete"], m["samples"]
        for j, deg in PAPER_DEG.items():  # lockstep: the single system's numbers
            assert m["joint_excursion_deg"][j] == pytest.approx(deg, abs=0.01), (ns, j)
    if tf_available():  # each system's frames under its own prefix: one tree, no clash
        from rosbags.rosbag2 import Reader

        from ric_bringup.record.bag import typestore

        store = typestore()
        for ns in ("left", "right"):
            frames = set()
            with Reader(tmp_path / ns) as reader:
                tf = [c for c in reader.connections if c.topic in ("/tf", "/tf_static")]
                for conn, _, raw in reader.messages(connections=tf):
                    for t in store.deserialize_cdr(raw, conn.msgtype).transforms:
                        frames |= {t.header.frame_id, t.child_frame_id}
            assert {f"{ns}/world", f"{ns}/base_link", f"{ns}/ee", f"{ns}/crank_handle"} <= frames
            assert all(f.startswith(f"{ns}/") for f in frames), sorted(frames)
