"""The experiment end to end: `ric compare` runs `ric run` once per mode (real processes,
lockstep), and writes the comparison figure and table.

The three runs go in parallel, each in its own private domain: that they do not disturb
each other is part of what is tested.
"""

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from procs import (
    RIC,
    alive,
    clean_exit_codes,
    kill_the_controller,
    left_behind,
    node_children,
    ros_env,
    start_ric_run,
    wait_for,
)

from ric_bringup.analysis.run_metrics import format_summary
from ric_bringup.record.bag import bag_file

MODES = ("conventional", "ric", "consistent")


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory):
    base = tmp_path_factory.mktemp("e2e")
    # ROS's own log files (if any process writes them) go here, not to the user's ~/.ros
    env = {**ros_env(), "ROS_HOME": str(base / "ros_home")}
    env.pop("ROS_LOG_DIR", None)
    p = subprocess.run(
        [RIC, "compare", "--out", str(base), "--jobs", "3"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, f"ric compare failed:\n{p.stdout}\n{p.stderr}"
    return base


@pytest.fixture(scope="module")
def runs(compare_dir):
    return {
        mode: {
            "metrics": json.loads((compare_dir / mode / "metrics.json").read_text()),
            "out": compare_dir / mode,
        }
        for mode in MODES
    }


@pytest.mark.parametrize("mode", MODES)
def test_every_mode_turns_the_crank_once(runs, mode):
    m = runs[mode]["metrics"]
    assert m["mode"] == mode
    assert abs(m["crank_angle_final_deg"] - 360.0) <= 1.0
    # the crank's tracking, from the simulator's own crank angle (a force-sign bug gives
    # 105-180° here). No bound on the radius error: the arm is tied to the crank, so it
    # stays below a millimetre whatever the controller does.
    assert m["crank_tracking_max_deg"] < 5.0
    # the counters below default to 0: they mean something only if the diagnostics came
    assert m["diagnostics_recorded"] == {"ric_sim": True, "ric_controller": True}
    assert m["missed_deadlines"] == 0 and m["rejected_inputs"] == 0
    assert m["stable"] and m["torque_saturation_fraction"] == 0.0
    assert m["steps"] == 3000  # 3 s at 1 kHz, one command per state
    # every topic recorded from t = 0 to the end without a hole
    assert m["complete"] and set(m["samples"].values()) == {3001}, m["samples"]
    assert m["finite"]


def test_conventional_moves_every_joint(runs):
    exc = runs["conventional"]["metrics"]["joint_excursion_deg"]
    assert all(v > 5.0 for v in exc.values()), exc


def test_ric_holds_joints_1_and_4_and_moves_2_and_3(runs):
    m = runs["ric"]["metrics"]
    exc = m["joint_excursion_deg"]
    assert exc["joint1"] < 2.0 and exc["joint4"] < 2.0, exc
    assert exc["joint2"] > 30.0 and exc["joint3"] > 30.0, exc
    assert m["crank_tracking_max_deg"] < 5.0


# the crank's own metrics in metrics.json
CRANK_METRICS = (
    "crank_angle_final_deg",
    "crank_tracking_max_deg",
    "crank_tracking_rms_deg",
    "radius_error_max_mm",
    "joint_excursion_deg",
    "ee_impedance_residual_rms",
)


def test_consistent_tracks_the_crank_exactly(runs):
    assert runs["consistent"]["metrics"]["crank_tracking_max_deg"] < 0.1


def test_metrics_hold_what_a_user_needs(runs):
    m = runs["ric"]["metrics"]
    for key in (
        *CRANK_METRICS,
        "steps",
        "missed_deadlines",
        "rejected_inputs",
        "wall_time_s",
        "realtime_factor",
        "control_latency_us",
        "mode",
        "parameters",
        "torque_saturation_fraction",
        "torque_rate_limited_fraction",
        "torque_ripple_rms_nm",
        "stable",
        "diagnostics_recorded",
    ):
        assert key in m, key
    assert set(m["control_latency_us"]) >= {"p50", "p99"}
    assert m["parameters"]["ric_controller"]["weight"] == [50.0, 1.0, 1.0, 50.0]
    # nothing was reset or changed during the run: one stretch, no segments
    assert m["events"] == [] and m["segments"] == []


def test_nodes_exit_cleanly_at_the_end(runs):
    for mode in MODES:
        codes = json.loads((runs[mode]["out"] / "exit_codes.json").read_text())
        assert codes == clean_exit_codes(), (mode, codes)


def test_what_the_nodes_log_is_in_their_run_directory_and_nowhere_else(compare_dir, runs):
    for mode in MODES:
        assert "lockstep at 1000 Hz" in (runs[mode]["out"] / "ric_sim.log").read_text()
        assert f"mode {mode}," in (runs[mode]["out"] / "ric_controller.log").read_text()
    # ROS's log files, of the orchestrator processes only (their own rclpy context)
    for f in (compare_dir / "ros_home").rglob("*.log"):
        text = f.read_text()
        assert "[ric_sim]" not in text and "[ric_controller]" not in text, f


def test_lockstep_is_deterministic(runs, tmp_path):
    p = subprocess.run(
        # the margin is not this test's subject (test_margin.py's)
        [RIC, "run", "--mode", "ric", "--lockstep", "--no-margin", "--out", str(tmp_path)],
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    # the run names what it wrote: recording, metrics and every figure
    assert f"metrics: {tmp_path}/metrics.json" in p.stdout
    assert f"recording: {tmp_path} (rosbag2 bag: metadata.yaml, {tmp_path.name}_0.mcap" in p.stdout
    figures = [
        line.split(": ", 1)[1] for line in p.stdout.splitlines() if line.startswith("figure: ")
    ]
    assert len(figures) == 5 and all(Path(f).stat().st_size > 10_000 for f in figures)
    assert Path(figures[-1]).name == "arm.gif"
    again = json.loads((tmp_path / "metrics.json").read_text())
    first = runs["ric"]["metrics"]
    for key in (
        "crank_angle_final_deg",
        "crank_tracking_max_deg",
        "crank_tracking_rms_deg",
        "joint_excursion_deg",
    ):
        assert again[key] == first[key], key


def test_killed_controller_makes_ric_run_fail_naming_it(tmp_path):
    p = start_ric_run("--mode", "ric", "--duration", "60", "--out", str(tmp_path))
    try:
        kids = node_children(p.pid)
        assert kids, "ric run did not start its two nodes"
        ctl = next(pid for pid, cmd in kids.items() if "ric_controller" in cmd)
        sim = next(pid for pid, cmd in kids.items() if "ric_sim" in cmd)
        # let it run until the controller is answering
        assert wait_for(
            lambda: (
                "t = " in (tmp_path / "ric_controller.log").read_text()
                or (tmp_path / "ric_controller.log").stat().st_size > 0
            ),
            30,
        )
        time.sleep(2.0)
        out, err, used = kill_the_controller(p, kids)
        assert used, "the controller used no Fast DDS file: nothing is tested"
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode != 0
    assert "ric_controller stopped unexpectedly (killed by SIGKILL)" in err, err
    assert not alive(sim), "the simulator outlived the orchestrator"
    assert not alive(ctl)
    # the killed process's shared-memory files were removed by the orchestrator: none is
    # left that no living process owns (only its files: other runs, of this session or
    # others, may have left theirs, or taken over a port number it used)
    assert left_behind(used) == []


def test_nodes_end_with_an_orchestrator_killed_outright(tmp_path):
    """SIGKILL gives `ric run` no chance to stop its nodes; the kernel ends them then."""
    import os

    p = start_ric_run(
        "--realtime",
        "--duration",
        "120",
        "--no-plot",
        "--out",
        str(tmp_path),
        output=subprocess.DEVNULL,
    )
    kids = node_children(p.pid)
    try:
        assert kids, "ric run did not start its two nodes"
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
        assert wait_for(lambda: not any(alive(k) for k in kids), 30), (
            "a node outlived its orchestrator"
        )
    finally:
        for k in kids or {}:
            if alive(k):
                os.kill(k, signal.SIGKILL)


def test_compare_writes_the_figure_and_a_table_of_the_runs_metrics(compare_dir, runs):
    from PIL import Image

    from ric_bringup.studies.compare import crank_rows

    with Image.open(compare_dir / "compare.png") as img:
        assert img.size[0] > 1200 and img.size[1] > 800
    table = (compare_dir / "compare.md").read_text()
    lines = {
        line.split(" | ")[0].lstrip("| "): line
        for line in table.splitlines()
        if line.startswith("| ")
    }
    for label, get, fmt in crank_rows(runs[MODES[0]]["metrics"]):
        cells = [c.strip() for c in lines[label].strip("|").split("|")[1:]]
        assert cells == [fmt.format(get(runs[m]["metrics"])) for m in MODES], label


def test_metrics_are_reproduced_from_the_recording_alone(runs, tmp_path):
    rec = runs["consistent"]["out"]  # the run's folder: a rosbag2 bag
    out = tmp_path / "m.json"
    p = subprocess.run(
        [RIC, "metrics", str(rec), "--out", str(out)], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr
    again = json.loads(out.read_text())
    first = runs["consistent"]["metrics"]
    for key in (
        *CRANK_METRICS,
        "steps",
        "samples",
        "missed_deadlines",
        "control_latency_us",
        "parameters",
    ):
        assert again[key] == first[key], key


def _independent_read(path):
    """{topic: {stamp ns: message}} of the step topics, read with the mcap package's own
    reader and the mcap_ros2 decoder (not the project's reader nor rclpy); the first
    message of each stamp (the simulator re-sends the state at t = 0 until the start)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {"/joint_states": {}, "/ric_controller/task_state": {}}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=list(out)):
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            out[channel.topic].setdefault(stamp, msg)
    return out


def test_metrics_agree_with_an_independent_read_of_the_recording(runs):
    m = runs["ric"]["metrics"]
    msgs = _independent_read(bag_file(runs["ric"]["out"]))
    end = round(m["sim_time_s"] * 1e9)
    states = [msgs["/joint_states"][t] for t in sorted(msgs["/joint_states"]) if t <= end]
    task = msgs["/ric_controller/task_state"]
    crank = [s.position[list(s.name).index("crank_joint")] for s in states]
    # crank angle turned: the simulator's crank joint, first to last state (1 kHz: no step
    # of the crank comes near π, so no unwrapping is needed)
    assert max(abs(b - a) for a, b in zip(crank, crank[1:])) < 0.1
    assert m["crank_angle_final_deg"] == pytest.approx(np.degrees(crank[-1] - crank[0]), abs=1e-9)
    # tracking: that crank angle against the target the controller published for the stamp
    stamps = [t for t in sorted(msgs["/joint_states"]) if t <= end and t in task]
    by_t = dict(zip(sorted(t for t in msgs["/joint_states"] if t <= end), crank))
    phi_d = [task[t].position[list(task[t].name).index("phi_d")] for t in stamps]
    err = [by_t[t] - pd for t, pd in zip(stamps, phi_d)]
    turns = round(-err[0] / (2 * np.pi))  # the crank joint may start at −π, φ_d at π
    err = np.degrees(np.array(err) + 2 * np.pi * turns)
    assert len(stamps) == m["steps"] + 1
    assert m["crank_tracking_max_deg"] == pytest.approx(np.abs(err).max(), abs=1e-9)
    assert m["crank_tracking_rms_deg"] == pytest.approx(np.sqrt(np.mean(err**2)), abs=1e-9)
    # the excursion of joint 1 from the same read
    q1 = [s.position[list(s.name).index("joint1")] for s in states]
    assert m["joint_excursion_deg"]["joint1"] == pytest.approx(
        np.degrees(max(abs(q - q1[0]) for q in q1)), abs=1e-9
    )


def test_a_crank_that_falls_more_than_half_a_turn_behind_is_driven_forward(tmp_path):
    """Crank centre on the other side of the end-effector: the crank falls more than 180°
    behind its target. φ continuous from the last measurement, the controller reads the
    lag and drives the crank on to its target, where the branch nearest φ_d read a 144°
    lead and wound it back to 0°; the metric, from the simulator's crank, shows the lag."""
    from ric_bringup import run
    from ric_controller.model import RobotModel
    from ric_msgs_py.robot import package_urdf

    model = RobotModel(package_urdf(), "ee")
    p0 = model.evaluate(np.deg2rad([90.0, 30.0, -110.0, -40.0]), np.zeros(4)).p
    centre = [float(p0[0]) - 0.15, float(p0[1])]
    # without the guard, which holds the arm once the crank is 90° behind: the law's own
    # answer to a lost crank is the subject here
    # in one process: the law is the subject (the in-process run is the ROS run bit for
    # bit, test_inproc.py)
    m = run(
        mode="ric",
        out=tmp_path,
        transport="inproc",
        params={"/**": {"crank.centre": centre}, "ric_controller": {"guard.enabled": False}},
    )
    assert m["crank_tracking_max_deg"] > 180.0
    assert abs(m["crank_angle_final_deg"] - 360.0) < 5.0, m["crank_angle_final_deg"]
    # ... a run that lost the crank for a while is not a stable run
    assert m["stable"] is False


def test_a_live_parameter_change_cuts_the_metrics_into_segments(tmp_path):
    """K_e changed through the controller's SetParameters service while the run runs: the
    metrics name the change and when, and give each stretch its own metrics."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    from ric_bringup import run

    state = {}

    def set_k_e(monitor):
        client = monitor.node.create_client(SetParameters, "/ric_controller/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(
            SetParameters.Request(
                parameters=[Parameter("K_e", value=[40.0, 10.0]).to_parameter_msg()]
            )
        )
        end = time.monotonic() + 10.0
        while not future.done() and time.monotonic() < end:
            monitor.executor.spin_once(timeout_sec=0.01)
        state["result"] = future.result()

    def progress(t, crank, target):
        if t > 1.0 and "result" not in state:
            set_k_e(state["system"].monitor)

    m = run(mode="ric", out=tmp_path, on_ready=lambda s: state.update(system=s), progress=progress)
    assert state["result"].results[0].successful
    (ev,) = m["events"]
    assert ev["kind"] == "parameters" and ev["node"] == "ric_controller"
    assert ev["changes"] == {"K_e": [40.0, 10.0]} and 1.0 < ev["t_s"] < 3.0
    first, second = m["segments"]
    assert (first["t_start_s"], first["t_end_s"]) == (0.0, pytest.approx(ev["t_s"]))
    assert second["t_start_s"] == pytest.approx(ev["t_s"]) and second["t_end_s"] == 3.0
    assert first["parameters"]["ric_controller"]["K_e"] == [22.5, 10.0]
    assert second["parameters"]["ric_controller"]["K_e"] == [40.0, 10.0]
    # every state in exactly one segment
    assert first["samples"]["states"] + second["samples"]["states"] == 3001
    assert "2 segments, cut at 0 resets and 1 parameter changes" in format_summary(m)


def test_plot_draws_every_figure_from_the_recording(runs, tmp_path):
    import shutil

    from PIL import Image

    # a recording in the layout of earlier versions (one run.mcap) is drawn too
    shutil.copy(bag_file(runs["ric"]["out"]), tmp_path / "run.mcap")
    p = subprocess.run([RIC, "plot", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    names = {"posture_and_joints.png", "crank.png", "torques.png", "impedance_residual.png"}
    assert {f.name for f in tmp_path.glob("*.png")} == names
    assert (tmp_path / "arm.gif").stat().st_size > 10_000
    for name in names:
        with Image.open(tmp_path / name) as img:
            assert img.size[0] >= 900 and img.size[1] >= 500, (name, img.size)
            grey_levels = np.unique(np.asarray(img.convert("L"))).size
            assert grey_levels > 20, f"{name} looks blank"


def test_a_run_is_a_rosbag2_bag_that_rosbags_reads_and_decodes_whole(runs):
    """The run's folder and its MCAP file, each opened by rosbags; every message of every
    topic decodes with rosbags' own Jazzy type store; the bag's metadata counts them."""
    import yaml
    from rosbags.rosbag2 import Reader

    from ric_bringup.record.bag import typestore

    store = typestore()
    out = runs["ric"]["out"]
    for path in (out, bag_file(out)):
        with Reader(path) as reader:
            counts: dict[str, int] = {}
            for conn, _, raw in reader.messages():
                store.deserialize_cdr(raw, conn.msgtype)  # raises on any undecodable one
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
        assert {
            "/tf",
            "/tf_static",
            "/robot_description",
            "/joint_states",
            "/effort_commands",
            "/diagnostics",
        } <= set(counts)
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in info["topics_with_message_count"]
        if t["message_count"]
    } == counts
    assert all(
        t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
        for t in info["topics_with_message_count"]
    )


def test_the_bag_passes_an_mcap_validator(runs):
    exe = Path(__import__("sys").executable).parent / "pymcap-cli"
    r = subprocess.run(
        [str(exe), "doctor", "--format", "jsonl", str(bag_file(runs["consistent"]["out"]))],
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [json.loads(line) for line in r.stdout.splitlines() if line.strip()]
    summary = [x for x in lines if x.get("type") == "summary"][0]
    assert summary["errors"] == 0 and summary["warnings"] == 0 and summary["complete"], lines
    assert r.returncode == 0


def test_recorded_transforms_put_the_arm_and_the_crank_where_model_and_simulator_have_them(runs):
    """/tf chained as tf2 would: the end-effector frame where the controller's model puts it
    for the recorded joint angles (1e-9 m), the crank handle where the simulator puts it for
    the recorded crank angle (pybullet's single precision)."""
    from conftest import PLANAR_URDF
    from rosbags.rosbag2 import Reader

    from ric_bringup.record.bag import typestore
    from ric_bringup.record.transforms import HANDLE_FRAME, Transform, compose
    from ric_controller.model import RobotModel
    from ric_sim.world import CrankWorld, WorldConfig

    store = typestore()
    out = runs["ric"]["out"]
    tfs, static, states = [], [], {}
    with Reader(out) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in ("/tf", "/tf_static"):
                msg = store.deserialize_cdr(raw, conn.msgtype)
                rows = [
                    (
                        t.header.stamp.sec * 10**9 + t.header.stamp.nanosec,
                        Transform(
                            t.header.frame_id,
                            t.child_frame_id,
                            np.array(
                                [
                                    t.transform.translation.x,
                                    t.transform.translation.y,
                                    t.transform.translation.z,
                                ]
                            ),
                            np.array(
                                [
                                    t.transform.rotation.x,
                                    t.transform.rotation.y,
                                    t.transform.rotation.z,
                                    t.transform.rotation.w,
                                ]
                            ),
                        ),
                    )
                    for t in msg.transforms
                ]
                (static if conn.topic == "/tf_static" else tfs).append(rows)
            elif conn.topic == "/joint_states":
                msg = store.deserialize_cdr(raw, conn.msgtype)
                states.setdefault(
                    msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                    (list(msg.name), np.array(msg.position)),
                )
    # the live state publisher sends its fixed frames again once it has the simulator's
    # crank centre (a tf2 listener takes the newest); the target's transforms come alone
    tfs = [rows for rows in tfs if rows[0][1].child != "target"]
    assert 1 <= len(static) <= 2
    # 3 s at 50 Hz: 151 joint stamps when the live publisher got every due state; it takes
    # them best effort (as robot_state_publisher), so under load it may not: then each
    # one sent is still its own code's, at a stamp its rule made due, and the lost counted
    r = live_tf_replay(out, store)
    assert not r.problems, f"{r.problems[:5]} ({len(r.problems)} in all); {r.losses()}"
    # (the state at t = 0 is sent again when the simulator's crank centre is set)
    stamps = {rows[0][0] for rows in tfs}
    assert len(r.joint_stamps) == len(stamps), r.losses()
    if r.lossless:  # every due state sent: recorded, or counted as not
        assert len(stamps) + len(r.unrecorded) + len(r.end_states) == 151, r.losses()
    else:
        assert len(stamps) > 151 / 2, r.losses()  # a node that misses most is broken
    model = RobotModel(str(PLANAR_URDF), "ee", friction=0.0)
    params = runs["ric"]["metrics"]["parameters"]["ric_sim"]
    world = CrankWorld(
        WorldConfig(
            urdf_path=str(PLANAR_URDF), q0=tuple(np.deg2rad(params["initial_joint_angles_deg"]))
        )
    )
    try:
        for rows in tfs[::25]:
            stamp = rows[0][0]
            names, pos = states[stamp]
            q = pos[:4]
            frames = [t for _, t in static[-1]] + [t for _, t in rows]
            p_ee, _ = compose(frames, "ee", "world")
            np.testing.assert_allclose(p_ee, model.evaluate(q, np.zeros(4)).p, atol=1e-9, rtol=0)
            world.client.resetJointState(world.crank, 0, float(pos[names.index("crank_joint")]))
            p_handle, _ = compose(frames, HANDLE_FRAME, "world")
            np.testing.assert_allclose(
                p_handle, world.handle_position(), atol=float(np.finfo(np.float32).eps), rtol=0
            )
    finally:
        world.close()


def live_tf_replay(out, store):
    """The live /tf of the run in ``out`` replayed against the state publisher's code."""
    from tf_replay import replay, states_by_stamp, tf_entries

    import ric_msgs_py as contract
    from ric_bringup.record.live_tf import state_publisher_params
    from ric_bringup.record.recording import read_recording
    from ric_bringup.running.run_config import run_config_of
    from ric_state_publisher.core import frames_from_values

    topics, meta = read_recording(out)
    task = contract.CONTROLLER_TOPICS["task_state"]
    return replay(
        frames_from_values(state_publisher_params(run_config_of(out, meta["params"]))),
        states_by_stamp(topics[contract.JOINT_STATES][1], store),
        states_by_stamp(topics[task][1], store),
        tf_entries(topics["/tf"][1], store),
    )
