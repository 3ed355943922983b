"""The forward_effort commands in a run's bag: `ric run --realtime` over
command_interface forward_effort records the controller's std_msgs/Float64MultiArray
commands on its command topic, and rosbags reads them back: one value per joint of
command_joints, in that order, the torques the controller computed.

A forward command carries no stamp: in the bag it has the time it reached the recorder.
"""

import numpy as np
import yaml
from test_forward_effort_e2e import forward_config
from test_run_health import RicRun

import ric_msgs_py as contract

COMMANDS = "/effort_controller/commands"
ORDER = ["joint4", "joint3", "joint2", "joint1"]  # forward_config's command_joints


def test_a_forward_effort_run_records_its_commands_and_rosbags_reads_them(tmp_path):
    from rosbags.rosbag2 import Reader

    from ric_bringup.record.bag import typestore

    config = forward_config(tmp_path)
    assert (
        yaml.safe_load(config.read_text())["ric_controller"]["ros__parameters"]["command_joints"]
        == ORDER
    )
    r = RicRun(tmp_path, "--realtime", "--config", str(config), "--duration", "0.6")
    try:
        code, out, err = r.finish(timeout=120)
    finally:
        r.kill()
    assert code in (0, 3), (code, out, err)  # completed, healthy or not
    store = typestore()
    commands, torques = [], []
    with Reader(r.out) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types[COMMANDS] == "std_msgs/msg/Float64MultiArray"
        assert contract.EFFORT_COMMANDS not in types  # nothing went there
        for conn, _, raw in reader.messages():
            if conn.topic == COMMANDS:
                commands.append(store.deserialize_cdr(raw, conn.msgtype).data)
            elif conn.topic == contract.CONTROLLER_TOPICS["torques"]:
                msg = store.deserialize_cdr(raw, conn.msgtype)
                torques.append(dict(zip(msg.name, msg.effort)))
    steps = r.metrics()["steps"]
    # realtime: most states are answered (and the state re-sent before the start too)
    assert len(commands) > 0.5 * steps, (len(commands), steps)
    info = yaml.safe_load((r.out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts[COMMANDS] == len(commands)
    assert all(len(c) == len(ORDER) and np.all(np.isfinite(c)) for c in commands)
    # each command is a torque the controller published (its total τ, by joint name), in
    # command_joints' order
    sent = {tuple(np.round([t[f"tau.{j}"] for j in ORDER], 9)) for t in torques}
    got = [tuple(np.round(c, 9)) for c in commands]
    assert sum(c in sent for c in got) >= 0.9 * len(got), (got[:3], sorted(sent)[:3])
    assert any(np.abs(c).max() > 1e-3 for c in commands)  # not zeros
    # the stability verdict is judged on the torques sent (a forward command has no stamp
    # of its own): the signals it decides on are there, not NaN
    m = r.metrics()
    for key in ("torque_ripple_rms_nm", "torque_ripple_growth", "torque_saturation_fraction"):
        assert np.isfinite(m[key]), (key, m[key])
    assert m["samples"]["commands"] > 0.5 * steps
