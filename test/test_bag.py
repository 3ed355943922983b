"""The rosbag2 bag a run writes: opened and decoded by rosbags, one schema per type, no
validator error, and readable up to its last flush when the writer never closed it."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ric_bringup.record.bag import BagRecorder, bag_file, qos_from_rclpy, typestore
from ric_bringup.record.recording import read_recording

STORE = typestore()


def _messages():
    """(topic, type, CDR bytes) of a few standard types, serialized by rosbags as a DDS
    publisher sends them (rclpy's serialize_message returns its buffer with a few bytes
    of slack past the message's end, which no publisher puts on the wire)."""
    import numpy as np

    ts = STORE
    T, H = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    JS = ts.types["sensor_msgs/msg/JointState"]
    W, WS = ts.types["geometry_msgs/msg/Wrench"], ts.types["geometry_msgs/msg/WrenchStamped"]
    V = ts.types["geometry_msgs/msg/Vector3"]
    D = ts.types["diagnostic_msgs/msg/DiagnosticArray"]
    DS = ts.types["diagnostic_msgs/msg/DiagnosticStatus"]
    KV = ts.types["diagnostic_msgs/msg/KeyValue"]
    S = ts.types["std_msgs/msg/String"]
    none = np.zeros(0)
    out = []
    for k in range(300):
        stamp = H(stamp=T(sec=0, nanosec=k * 1_000_000), frame_id="")
        out.append(
            (
                "/joint_states",
                JS(
                    header=stamp,
                    name=["joint1", "joint2"],
                    position=np.array([0.1 * k, -0.2]),
                    velocity=np.array([float(k), 0.0]),
                    effort=np.array([1.5, 2.5]),
                ),
            )
        )
        out.append(
            (
                "/effort_commands",
                JS(
                    header=stamp,
                    name=["joint1", "joint2"],
                    position=none,
                    velocity=none,
                    effort=np.array([float(k), -float(k)]),
                ),
            )
        )
        out.append(
            (
                "/ft_sensor/wrench",
                WS(
                    header=H(stamp=stamp.stamp, frame_id="world"),
                    wrench=W(force=V(x=0.5 * k, y=0.0, z=0.0), torque=V(x=0.0, y=0.0, z=0.0)),
                ),
            )
        )
    out.append(
        (
            "/diagnostics",
            D(
                header=H(stamp=T(sec=0, nanosec=0), frame_id=""),
                status=[
                    DS(
                        level=0,
                        name="ric_sim: loop",
                        message="running",
                        hardware_id="",
                        values=[KV(key="steps", value="3")],
                    )
                ],
            ),
        )
    )
    out.append(("/robot_description", S(data="<robot/>")))
    return [(t, m.__msgtype__, bytes(ts.serialize_cdr(m, m.__msgtype__))) for t, m in out]


def _record(folder: Path, msgs, close=True, topics=None) -> BagRecorder:
    from ric_msgs_py.contract import STATE_PUB_QOS

    rec = BagRecorder(folder, {"mode": "ric", "duration_s": 3.0})
    for topic, type_name in dict((t, n) for t, n, _ in topics or msgs).items():
        rec.add_topic(topic, type_name, [qos_from_rclpy(STATE_PUB_QOS)])
    for i, (topic, _, msg) in enumerate(msgs):
        rec.write(topic, msg, 1_000_000_000 + i * 1000)
    if close:
        rec.close()
    return rec


def test_rosbags_opens_the_folder_and_decodes_every_message(tmp_path):
    from rosbags.rosbag2 import Reader

    msgs = _messages()
    _record(tmp_path / "bag", msgs)
    store = STORE
    with Reader(tmp_path / "bag") as reader:
        assert reader.message_count == len(msgs)
        got = [(c.topic, store.deserialize_cdr(raw, c.msgtype)) for c, _, raw in reader.messages()]
        hashes = {c.topic: c.digest for c in reader.connections}
    assert [t for t, _ in got] == [t for t, _, _ in msgs]
    js = [m for t, m in got if t == "/joint_states"]
    assert [list(m.position) for m in js] == [[0.1 * k, -0.2] for k in range(300)]
    assert [m.header.stamp.nanosec for m in js] == [k * 1_000_000 for k in range(300)]
    assert got[-1][1].data == "<robot/>"
    assert hashes["/joint_states"] == store.hash_rihs01("sensor_msgs/msg/JointState")
    assert hashes["/joint_states"].startswith("RIHS01_")


def test_one_schema_per_type_and_the_metadata_counts(tmp_path):
    from mcap.reader import make_reader

    msgs = _messages()
    _record(tmp_path / "run", msgs)
    assert bag_file(tmp_path / "run") == tmp_path / "run" / "run_0.mcap"
    with open(bag_file(tmp_path / "run"), "rb") as f:
        summary = make_reader(f).get_summary()
    assert sorted(s.name for s in summary.schemas.values()) == sorted({n for _, n, _ in msgs})
    assert len(summary.channels) == 5
    info = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["version"] == 9
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts == {
        "/joint_states": 300,
        "/effort_commands": 300,
        "/ft_sensor/wrench": 300,
        "/diagnostics": 1,
        "/robot_description": 1,
    }
    qos = info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    assert qos[0]["reliability"] == "reliable" and qos[0]["history"] == "keep_last"
    _, meta = read_recording(bag_file(tmp_path / "run"))
    assert meta["mode"] == "ric" and meta["duration_s"] == 3.0


def test_an_mcap_validator_finds_no_error(tmp_path):
    _record(tmp_path / "bag", _messages())
    exe = Path(sys.executable).parent / "pymcap-cli"
    r = subprocess.run(
        [str(exe), "doctor", "--format", "jsonl", str(bag_file(tmp_path / "bag"))],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [json.loads(line) for line in r.stdout.splitlines() if line.strip()]
    summary = [x for x in lines if x.get("type") == "summary"]
    findings = [x for x in lines if x.get("type") == "finding"]
    assert summary and summary[0]["errors"] == 0 and summary[0]["warnings"] == 0, findings
    assert summary[0]["complete"] and summary[0]["messages"] == len(_messages())
    assert [f for f in findings if f["severity"] in ("error", "warning")] == []
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_writer_that_never_closed_leaves_every_flushed_message(tmp_path):
    msgs = _messages()
    half = len(msgs) // 2
    rec = _record(tmp_path / "bag", msgs[:half], close=False, topics=msgs)
    rec.flush()
    for i, (topic, _, msg) in enumerate(msgs[half:]):  # written, never flushed
        rec.write(topic, msg, 2_000_000_000 + i)
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "bag", killed)  # the disk as a SIGKILL would leave it
    rec.close()
    topics, _ = read_recording(bag_file(killed))
    info = yaml.safe_load((killed / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    on_disk = {t: len(rows) for t, (_, rows) in topics.items()}
    promised = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert sum(promised.values()) == half
    assert all(on_disk.get(t, 0) >= n for t, n in promised.items()), (on_disk, promised)


def test_a_bag_is_never_written_over_but_shares_its_folder(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "params.yaml").write_text("x")  # a run's other files beside it
    _record(tmp_path / "run", _messages()[:3])
    with pytest.raises(FileExistsError, match="never written over"):
        BagRecorder(tmp_path / "run")
    assert (tmp_path / "run" / "params.yaml").read_text() == "x"


def test_a_chunk_zstd_would_not_shrink_is_stored_as_it_is_and_the_validator_passes(tmp_path):
    """Flushed after every message, each chunk holds one short line of random text, which
    zstd's frame mostly makes no smaller: such a chunk is stored uncompressed, the chunks
    read back and a validator finds no warning (it flagged such a chunk of a run's bag as
    inefficiently compressed); a chunk of many alike messages is still compressed."""
    import random

    from mcap.reader import make_reader
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    ts = typestore()
    S = ts.types["std_msgs/msg/String"]
    rng = random.Random(0)
    rec = BagRecorder(tmp_path / "bag", {"mode": "ric", "duration_s": 3.0})
    rec.add_topic("/lines", "std_msgs/msg/String")
    for i in range(8):
        text = "".join(rng.choice("abcdefghijklmnopqrstuvwxyz0123456789") for _ in range(40))
        rec.write("/lines", bytes(ts.serialize_cdr(S(data=text), S.__msgtype__)), 10**9 + i)
        rec.flush()
    same = bytes(ts.serialize_cdr(S(data="the same line " * 4), S.__msgtype__))
    for i in range(2000):
        rec.write("/lines", same, 2 * 10**9 + i)
    rec.close()
    path = bag_file(tmp_path / "bag")
    with open(path, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    import zstandard

    # each chunk compressed exactly when zstd makes it smaller, some short ones not
    for c in chunks:
        if c.compression == "":
            assert len(zstandard.compress(c.data)) >= len(c.data) == c.uncompressed_size
        else:
            assert c.compression == "zstd" and len(c.data) < c.uncompressed_size
    assert sum(c.compression == "" for c in chunks) >= 3
    assert chunks[-1].compression == "zstd"
    with open(path, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == 8 + 2000
    exe = Path(sys.executable).parent / "pymcap-cli"
    r = subprocess.run(
        [str(exe), "doctor", "--format", "jsonl", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [json.loads(line) for line in r.stdout.splitlines() if line.strip()]
    bad = [x for x in lines if x.get("type") == "finding" and x["severity"] != "info"]
    assert bad == [] and r.returncode == 0, lines
