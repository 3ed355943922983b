"""The Foxglove view, as a client of its WebSocket server sees it: the channels it
advertises, the messages it sends on them, and where it listens (no ROS needed)."""

from __future__ import annotations

import json
import struct
import time

import pytest

import ric_msgs_py as contract
from ric_bringup.record.bag import typestore
from ric_bringup.record.foxglove_view import (
    TOPIC_DESCRIPTION,
    TOPIC_IMPEDANCE,
    TOPIC_SCENE,
    TOPIC_TF,
    FoxgloveView,
)
from ric_bringup.record.transforms import TransformTree, scene_from_params
from ric_bringup.running.run_config import resolve
from ric_msgs_py import cdr

pytest.importorskip("websockets")

# the topics the view makes itself (beside those it passes on from the run)
VIEW_TOPICS = {TOPIC_TF, TOPIC_SCENE, TOPIC_IMPEDANCE, TOPIC_DESCRIPTION}
# the paper's arm at its crank of radius 0.15 m: the params file every default resolves from
PAPER_CRANK = {"/**": {"ros__parameters": {"crank.radius": 0.15}}}


def listening_addresses(port: int) -> set[str]:
    """Local IPv4/IPv6 addresses with a socket listening on ``port`` (from /proc/net)."""
    out = set()
    for name in ("tcp", "tcp6"):
        try:
            lines = open(f"/proc/net/{name}").read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:  # 0A: LISTEN
                raw = bytes.fromhex(addr)
                if len(raw) == 4:
                    out.add(".".join(str(b) for b in raw[::-1]))
                else:
                    out.add(raw.hex())
    return out


@pytest.fixture
def view():
    urdf, crank = scene_from_params(resolve(PAPER_CRANK).sim.as_dict())
    v = FoxgloveView(TransformTree(urdf, crank=crank), urdf, port=0)
    v.add_topic(contract.JOINT_STATES, "sensor_msgs/msg/JointState")
    v.add_topic(contract.CONTROLLER_TOPICS["task_state"], "sensor_msgs/msg/JointState")
    v.add_topic("/tf", "tf2_msgs/msg/TFMessage")
    v.add_topic("/tf_static", "tf2_msgs/msg/TFMessage")
    yield v
    v.close()


def _drain(ws, by_id, got, until, timeout):
    """Receive message data into ``got`` ({topic: [payload]}) until ``until()`` or no
    message came for ``timeout`` s."""
    while not until():
        try:
            m = ws.recv(timeout=timeout)
        except TimeoutError:
            return
        if isinstance(m, bytes) and m[0] == 1:  # 1: message data
            sub = struct.unpack_from("<I", m, 1)[0]
            got.setdefault(by_id[sub], []).append(m[13:])


def _client(view):
    from websockets.sync.client import connect

    ws = connect(view.url, subprotocols=["foxglove.sdk.v1"])
    channels, end = {}, time.monotonic() + 10
    while time.monotonic() < end and len(channels) < 6:
        try:
            msg = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
            channels.update({c["topic"]: c for c in json.loads(msg)["channels"]})
    return ws, channels


def test_channels_are_advertised_and_their_messages_arrive(view):
    ws, channels = _client(view)
    try:
        assert {*VIEW_TOPICS, contract.JOINT_STATES} <= set(channels)
        js = channels[contract.JOINT_STATES]
        assert (js["encoding"], js["schemaName"], js["schemaEncoding"]) == (
            "cdr",
            "sensor_msgs/msg/JointState",
            "ros2msg",
        )
        assert "float64[] position" in js["schema"]
        by_id = {c["id"]: t for t, c in channels.items()}
        ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [{"id": cid, "channelId": cid} for cid in by_id],
                }
            )
        )
        names = list(view._tree.joint_names) + [contract.CRANK_JOINT]
        state = cdr.JointStateWriter(names)
        # the view draws the run's /tf: the state publisher's, made by its own code here
        from ric_bringup.record.live_tf import state_publisher_params
        from ric_bringup.record.transforms import tf_message_cdr
        from ric_state_publisher.core import frames_from_values

        frames = frames_from_values(state_publisher_params(resolve(PAPER_CRANK)))
        view.write("/tf_static", tf_message_cdr(frames.static(), 0), time.time_ns())
        task = cdr.JointStateWriter(["phi", "r", "phi_d", "r_d", "dphi", "dr"])
        # The protocol does not acknowledge a subscription: the first message on the
        # description channel (sent once a second) says the server has it.
        end = time.monotonic() + 10
        while time.monotonic() < end:
            view._sent_description = -1e9
            view.maybe_flush()
            try:
                m = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(m, bytes) and m[0] == 1:
                break
        got: dict[str, list[bytes]] = {}
        for k in range(300):
            q = [1.57 + 0.001 * k, 0.5, -1.9, -0.7, 3.1]
            view.write(
                contract.JOINT_STATES,
                bytes(state.write(k * 1_000_000, q, [0.0] * 5, [0.0] * 5)),
                time.time_ns(),
            )
            moving = frames.joint_state(k * 1_000_000, names, q)
            if moving is not None:
                view.write("/tf", tf_message_cdr(moving, k * 1_000_000), time.time_ns())
            view.write(
                contract.CONTROLLER_TOPICS["task_state"],
                bytes(
                    task.write(
                        k * 1_000_000, [3.1, 0.15, 3.2, 0.15, -0.1, 0.0], [0.0] * 6, [0.0] * 6
                    )
                ),
                time.time_ns(),
            )
            view.maybe_flush()
            _drain(ws, by_id, got, until=lambda: False, timeout=0.005)
        # a loaded machine sends late: take what is still on its way
        _drain(
            ws,
            by_id,
            got,
            timeout=30.0,
            until=lambda: len(got.get(contract.JOINT_STATES, [])) >= 300,
        )
        assert len(got[contract.JOINT_STATES]) == 300  # every state, unchanged
        assert len(got[TOPIC_TF]) >= 10  # 0.3 s at 50 Hz, less what was queued at the end
        assert got[TOPIC_SCENE]
        store = typestore()
        urdf = store.deserialize_cdr(got[TOPIC_DESCRIPTION][0], "std_msgs/msg/String").data
        assert "<robot" in urdf and 'name="joint1"' in urdf
        last = json.loads(got[TOPIC_IMPEDANCE][-1])
        assert last["task"]["phi_d"] == 3.2 and last["task"]["dphi"] == -0.1
    finally:
        ws.close()


def test_server_listens_on_loopback_only(view):
    assert listening_addresses(view.port) == {"127.0.0.1"}


def test_assets_come_from_the_urdf_folder_only():
    from conftest import PLANAR_URDF

    v = FoxgloveView(TransformTree(str(PLANAR_URDF)), str(PLANAR_URDF), port=0)
    try:
        assert v._asset(f"package://robots/{PLANAR_URDF.name}") is not None
        assert v._asset("file:///etc/passwd") is None
        assert v._asset("package://../../../../etc/passwd") is None
    finally:
        v.close()


def test_a_urdf_given_as_text_serves_the_meshes_it_names_and_nothing_else():
    import re
    from pathlib import Path

    from ric_msgs_py import robot

    params = {s.name: s.default for s in robot.SHARED_PARAMS}
    text = robot.robot_text({**params, "urdf_path": "pybullet_data/kuka_iiwa/model.urdf"})
    meshes = re.findall(r'filename="(/[^"]+)"', text)
    assert len(meshes) >= 8  # robot_text made every mesh path absolute
    v = FoxgloveView(TransformTree(text), text, port=0)
    try:
        assert v._asset(meshes[0]) == Path(meshes[0]).read_bytes()
        assert v._asset("file://" + meshes[1]) == Path(meshes[1]).read_bytes()
        folder = Path(meshes[0]).parent
        unnamed = next(f for f in folder.iterdir() if str(f) not in meshes)
        assert v._asset(str(unnamed)) is None  # beside a named mesh, but not named
        assert v._asset(meshes[0] + "/../../model.urdf") is None
        assert v._asset("file:///etc/passwd") is None
    finally:
        v.close()


def _layout_topics(node, out):
    """Every topic a Foxglove layout names (plot paths, layer and panel topics)."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "value" and isinstance(v, str) and v.startswith("/"):
                out.add(v.split(".", 1)[0])
            elif k in ("topic", "topicToRender") and isinstance(v, str) and v:
                out.add(v)
            elif k == "topics" and isinstance(v, dict):
                out.update(v)
            _layout_topics(v, out)
    elif isinstance(node, list):
        for v in node:
            _layout_topics(v, out)
    return out


def test_the_shipped_layout_names_only_topics_the_system_serves():
    from conftest import CONFIG

    from ric_bringup.record.monitor import recorded_topics

    layout = json.loads((CONFIG / "foxglove" / "ric.json").read_text())
    served = {t for t, _, _ in recorded_topics()} | VIEW_TOPICS
    named = _layout_topics(layout["configById"], set())
    assert named and named <= served, named - served

    def panels(node):
        return [node] if isinstance(node, str) else panels(node["first"]) + panels(node["second"])

    assert sorted(panels(layout["layout"])) == sorted(layout["configById"])


def tcp_listeners(pid: int) -> set[tuple[str, int]]:
    """(address, port) of every TCP socket that process ``pid`` listens on."""
    import os

    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = set()
    for name in ("tcp", "tcp6"):
        for line in open(f"/proc/{pid}/net/{name}").read().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:
                addr, port = f[1].split(":")
                raw = bytes.fromhex(addr)
                ip = ".".join(str(b) for b in raw[::-1]) if len(raw) == 4 else raw.hex()
                out.add((ip, int(port, 16)))
    return out


def test_ric_run_foxglove_serves_the_run_on_loopback_to_a_client(tmp_path):
    """`ric run --foxglove` as a user starts it: a Foxglove client connects to the address it
    prints, sees the view's channels advertised and receives messages on them; the run
    listens on 127.0.0.1 only."""
    import re
    import subprocess

    from procs import RIC, ros_env
    from websockets.sync.client import connect

    p = subprocess.Popen(
        [
            RIC,
            "run",
            "--foxglove",
            "--foxglove-port",
            "0",
            "--no-plot",
            "--no-margin",  # not this test's subject (test_margin.py's)
            "--duration",
            "6",
            "--out",
            str(tmp_path / "run"),
        ],
        env=ros_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = None
        for line in p.stdout:
            if m := re.search(r"(ws://[0-9.]+:\d+)", line):
                url = m.group(1)
                break
        assert url and url.startswith("ws://127.0.0.1:"), url
        assert {ip for ip, _ in tcp_listeners(p.pid)} == {"127.0.0.1"}
        with connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
            channels, got, end = {}, {}, time.monotonic() + 60
            while time.monotonic() < end and not ({TOPIC_TF, contract.JOINT_STATES} <= set(got)):
                try:
                    msg = ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
                    new = {c["id"]: c["topic"] for c in json.loads(msg)["channels"]}
                    channels.update(new)
                    ws.send(
                        json.dumps(
                            {
                                "op": "subscribe",
                                "subscriptions": [{"id": cid, "channelId": cid} for cid in new],
                            }
                        )
                    )
                elif isinstance(msg, bytes) and msg[0] == 1:
                    topic = channels[struct.unpack_from("<I", msg, 1)[0]]
                    got[topic] = got.get(topic, 0) + 1
        assert {*VIEW_TOPICS, contract.JOINT_STATES, contract.EFFORT_COMMANDS} <= set(
            channels.values()
        )
        assert got.get(TOPIC_TF) and got.get(contract.JOINT_STATES), got
        assert p.wait(timeout=120) == 0, p.stderr.read()
    finally:
        if p.poll() is None:
            p.send_signal(__import__("signal").SIGINT)
            p.wait(timeout=30)
