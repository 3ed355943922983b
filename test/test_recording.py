"""The MCAP recording: schemas, counts and values read back with an independent decoder,
and a readable file however the run ends."""

import json
import signal
import struct
from pathlib import Path

import pytest
import rclpy
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import DataEnd, Footer
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from procs import (
    clean_exit_codes,
    fastdds_files_of,
    kill_the_controller,
    left_behind,
    node_children,
    start_ric_run,
    wait_for,
)
from sensor_msgs.msg import JointState

import ric_msgs_py as contract
from ric_bringup.record.monitor import Monitor
from ric_bringup.record.recording import McapRecorder, read_recording


def decoded(path):
    """({topic: schema}, {topic: [message, ...]}) decoded by the ``mcap`` package's own
    reader and ``mcap_ros2``, strictly: a file that does not end in its footer and magic,
    has no summary or fails a CRC raises instead of giving what was before the damage."""
    with open(path, "rb") as f:
        records = list(StreamReader(f, skip_magic=False, validate_crcs=True).records)
    assert isinstance(records[-1], Footer), f"{path} ends in {type(records[-1]).__name__}"
    assert any(isinstance(r, DataEnd) for r in records), f"{path} has no data end"
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None, f"{path} has no summary"
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        for _, channel, _, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(msg)
    return schemas, out


def test_round_trip_of_published_messages(tmp_path, domain_id):
    rec = McapRecorder(tmp_path / "run.mcap", {"duration_s": 1.0})
    monitor = Monitor(domain_id, rec)
    pub_ctx = rclpy.Context()
    rclpy.init(context=pub_ctx, domain_id=domain_id)
    node = rclpy.create_node("publisher", context=pub_ctx)
    pub = node.create_publisher(JointState, contract.JOINT_STATES, contract.STATE_PUB_QOS)
    try:
        assert wait_for(lambda: (monitor.spin(0.02), pub.get_subscription_count() > 0)[1], 10)
        sent = [
            contract.joint_state_msg(
                k * 1_000_000,
                ["joint1", "joint2"],
                [0.1 * k, -0.2 * k],
                [k, k + 0.5],
                [1e-3 * k, 7.0],
            )
            for k in range(200)
        ]
        for msg in sent:
            pub.publish(msg)
        assert wait_for(
            lambda: (monitor.spin(0.02), monitor.count[contract.JOINT_STATES] == 200)[1], 10
        )
    finally:
        node.destroy_node()
        pub_ctx.try_shutdown()
        monitor.close()
        rec.close()
    schemas, got = decoded(tmp_path / "run.mcap")
    assert schemas[contract.JOINT_STATES].name == "sensor_msgs/msg/JointState"
    assert schemas[contract.JOINT_STATES].encoding == "ros2msg"
    assert set(schemas) == set(monitor.types)  # every topic has its channel and schema
    states = got[contract.JOINT_STATES]
    assert len(states) == len(sent)
    for a, b in zip(states, sent):
        assert (a.header.stamp.sec, a.header.stamp.nanosec) == (
            b.header.stamp.sec,
            b.header.stamp.nanosec,
        )
        assert list(a.name) == list(b.name)
        assert list(a.position) == list(b.position)
        assert list(a.velocity) == list(b.velocity)
        assert list(a.effort) == list(b.effort)


def run_file(out):
    """The MCAP file of the rosbag2 bag a run writes into its folder ``out``."""
    return out / f"{out.name}_0.mcap"


def start_run(tmp_path, seconds=60):
    p = start_ric_run(
        "--mode", "ric", "--duration", str(seconds), "--out", str(tmp_path), "--no-plot"
    )
    kids = node_children(p.pid)
    assert kids, "ric run did not start its nodes"
    # wait until the run is under way: the recording grows past its first flushes
    assert wait_for(
        lambda: (run_file(tmp_path)).exists() and (run_file(tmp_path)).stat().st_size > 300_000, 60
    )
    return p, kids, fastdds_files_of([p.pid, *kids])


@pytest.mark.parametrize("how", ["sigint", "sigterm"])
def test_interrupted_run_leaves_a_readable_recording_and_its_metrics(tmp_path, how):
    p, kids, shm_files = start_run(tmp_path)
    p.send_signal(signal.SIGINT if how == "sigint" else signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert not any(Path(f"/proc/{pid}").exists() for pid in kids), "a node or a zombie is left"
    # both nodes stopped on a signal they handle, none was killed (SIGKILL: -9)
    assert json.loads((tmp_path / "exit_codes.json").read_text()) == clean_exit_codes()
    assert left_behind(shm_files) == [], "the run left Fast DDS files in /dev/shm"
    topics, meta = read_recording(run_file(tmp_path))
    assert meta["duration_s"] == 60.0
    assert len(topics[contract.JOINT_STATES][1]) > 100
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["ended_early"] and m["steps"] > 100
    _, got = decoded(run_file(tmp_path))  # the file is complete: summary and all
    assert len(got[contract.JOINT_STATES]) == len(topics[contract.JOINT_STATES][1])


def test_recording_survives_a_killed_controller(tmp_path):
    p, kids, shm_files = start_run(tmp_path)
    out, err, _ = kill_the_controller(p, kids)
    assert p.returncode == 1 and "ric_controller" in err
    # ric run removed the files the killed node left in /dev/shm
    assert shm_files and left_behind(shm_files) == [], "Fast DDS files were left in /dev/shm"
    _, got = decoded(run_file(tmp_path))  # complete, summary and all
    n_states, n_cmds = len(got[contract.JOINT_STATES]), len(got[contract.EFFORT_COMMANDS])
    assert n_states > 100 and n_cmds > 100
    topics, _ = read_recording(run_file(tmp_path))
    assert len(topics[contract.JOINT_STATES][1]) == n_states
    assert len(topics[contract.EFFORT_COMMANDS][1]) == n_cmds
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["ended_early"] and m["steps"] > 100


def test_the_strict_decoder_refuses_a_truncated_recording(tmp_path):
    """What the checks above rely on: ``decoded`` fails on a file cut short, where
    ``read_recording`` gives what came before the cut."""
    rec = McapRecorder(tmp_path / "run.mcap", {"duration_s": 1.0})
    rec.add_topic(contract.JOINT_STATES, "sensor_msgs/msg/JointState")
    from rclpy.serialization import serialize_message

    for k in range(2000):
        rec.write(
            contract.JOINT_STATES,
            serialize_message(
                contract.joint_state_msg(k * 1_000_000, ["joint1"], [0.1 * k], [0.0], [0.0])
            ),
            k * 1_000_000,
        )
    rec.close()
    data = (tmp_path / "run.mcap").read_bytes()
    _, got = decoded(tmp_path / "run.mcap")
    assert len(got[contract.JOINT_STATES]) == 2000
    for cut in (len(data) - 1, len(data) - 40, len(data) // 2):
        (tmp_path / "cut.mcap").write_bytes(data[:cut])
        read_recording(tmp_path / "cut.mcap")  # takes what it can, without a word
        with pytest.raises((McapError, EOFError, struct.error, AssertionError)):
            decoded(tmp_path / "cut.mcap")
