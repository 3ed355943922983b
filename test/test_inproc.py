"""``ric run --transport inproc`` is the lockstep ROS run, bit for bit.

The same scenario is run over ROS (two node processes, DDS) and in one process (the
nodes' own per-step cores, :mod:`ric_bringup.running.inproc`), and the two recordings and
metrics are compared:

- every per-step message (joint states, wrenches, effort commands and the controller's
  task state, force and torque parts): the serialized bytes of each stamp, identical. A
  ROS recording holds the state at t = 0 several times (the simulator re-sends it until
  the run starts, and the controller answers each): each of those is the same bytes too;
- /clock: the same set of messages;
- every metric but those that measure the transport or the wall clock (below).

Left out, with the reason: /diagnostics (latency, achieved rate, compute-time percentiles:
wall clock; the in-process run writes one final report per node), /ric_controller/
compute_time (wall clock), /rosout (log lines with wall-clock stamps), and the metrics
``control_latency_us`` (state-to-command latency over DDS), ``wall_time_s``,
``realtime_factor``, ``startup_s``, ``low_latency_idle``, ``domain_id``, ``transport``,
``out``, ``recording``, ``recording_bytes`` and ``health`` (its signals hold the realtime
factor; ``healthy`` and ``health_problems`` are compared).
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

import ric_msgs_py as contract
from ric_bringup.analysis.run_metrics import run
from ric_bringup.record.monitor import STEP_TOPICS
from ric_bringup.record.recording import deserialize, read_recording

WALL_CLOCK_METRICS = {
    "control_latency_us",
    "wall_time_s",
    "realtime_factor",
    "startup_s",
    "low_latency_idle",
    "domain_id",
    "transport",
    "out",
    "recording",
    "recording_bytes",
    "health",
}

# The paper's run; and a run that goes through every limit: the conventional law with the
# force low-passed in world coordinates, rate-limited by the controller and clamped by the
# simulator's effort limits (the crank falls far behind: any difference would grow).
SCENARIOS = {
    "paper": {"mode": "ric"},
    "limits": {
        "mode": "conventional",
        "duration": 1.0,
        "params": {
            "ric_controller": {"force_filter_frame": "world", "max_torque_step": 0.2},
            "ric_sim": {"effort_limits": [3.0, 3.0, 3.0, 3.0], "fallback": "hold"},
        },
    },
}


def run_both(request, tmp_path_factory, kwargs) -> tuple[dict, dict]:
    """The metrics of the run of ``kwargs`` over ROS and of the same run in-process."""
    base = tmp_path_factory.mktemp(request.param)
    ros = run(out=base / "ros", transport="ros", **kwargs)
    inproc = run(out=base / "inproc", transport="inproc", **kwargs)
    return ros, inproc


@pytest.fixture(scope="module", params=list(SCENARIOS))
def both(request, tmp_path_factory):
    return run_both(request, tmp_path_factory, SCENARIOS[request.param])


def _stamp(data: bytes) -> int:
    sec, nanosec = struct.unpack_from("<iI", data, 4)  # header.stamp after the CDR header
    return sec * 1_000_000_000 + nanosec


def _first_per_stamp(rows) -> dict:
    out = {}
    for _, data in rows:
        out.setdefault(_stamp(data), data)
    return out


def assert_same_bytes(a, b, topics, steps):
    """Recordings ``a`` (ROS) and ``b`` (in-process) hold, on each of ``topics``, one
    message a 1 ms step of ``steps`` (and t = 0), the same bytes at each stamp; and the
    same /clock messages."""
    for topic in topics:
        ra, rb = _first_per_stamp(a[topic][1]), _first_per_stamp(b[topic][1])
        assert sorted(ra) == sorted(rb) == [k * 1_000_000 for k in range(steps + 1)], topic
        # every answer of the held state at t = 0, the same bytes
        assert {d for _, d in a[topic][1] if _stamp(d) == 0} == {rb[0]}, topic
        different = [k for k in ra if ra[k] != rb[k]]
        assert not different, f"{topic}: {len(different)} stamps differ, first at {different[0]}"
    assert {d for _, d in a[contract.CLOCK][1]} == {d for _, d in b[contract.CLOCK][1]}


def same_metrics(ros, inproc) -> list[str]:
    """The metrics but those of the wall clock, asserted equal as written to metrics.json
    (NaN included), key by key."""
    assert set(ros) == set(inproc)
    same = sorted(set(ros) - WALL_CLOCK_METRICS)
    differ = [
        k
        for k in same
        if json.dumps(ros[k], sort_keys=True) != json.dumps(inproc[k], sort_keys=True)
    ]
    assert not differ, {k: (ros[k], inproc[k]) for k in differ}
    return same


def test_every_state_command_and_controller_quantity_is_the_same_bytes(both):
    ros, inproc = both
    a, _ = read_recording(ros["recording"])
    b, _ = read_recording(inproc["recording"])
    steps = ros["steps"]
    assert steps > 900 and ros["healthy"] and ros["missed_deadlines"] == 0
    assert_same_bytes(a, b, STEP_TOPICS, steps)


def test_the_metrics_are_the_same_but_those_of_the_wall_clock(both):
    ros, inproc = both
    assert ros["transport"] == "ros" and inproc["transport"] == "inproc"
    same = same_metrics(ros, inproc)
    assert "crank_tracking_max_deg" in same and "joint_excursion_deg" in same


def test_the_limits_scenario_goes_through_every_limit(both):
    """The second scenario is worth its run only if the clamps and the rate limit act."""
    ros, inproc = both
    if ros["mode"] != "conventional":
        pytest.skip("the paper's scenario")
    assert inproc["torque_rate_limited_fraction"] > 0.1
    assert inproc["peak_torque_nm"] == 3.0  # the simulator clamped the commands
    from ric_bringup.record.monitor import series_from_messages

    topics, _ = read_recording(inproc["recording"])
    series = series_from_messages({t: deserialize(topics, t) for t in STEP_TOPICS})
    assert np.any(np.abs(series["cmd_effort"][:-1]) > np.abs(series["effort"][1:]) + 1e-9)


@pytest.mark.parametrize(
    "params, words",
    [
        ({"ric_controller": {"force_filter_tau_s": 20.0}}, "'force_filter_tau_s': must be in"),
        ({"ric_controller": {"gain_blend_tau_s": 1}}, "'gain_blend_tau_s': wrong type"),
        ({"ric_controller": {"weight": [50.0, 1.0, 1.0]}}, "'weight': needs 4 values"),
        ({"ric_sim": {"crank.radius": 3.0}}, "'crank.radius': must be in"),
        ({"ric_sim": {"fallback": "brake"}}, "'fallback': must be one of"),
    ],
)
def test_a_parameter_a_node_would_refuse_stops_the_inproc_run_naming_it(tmp_path, params, words):
    from ric_bringup.running.orchestrator import RunError

    with pytest.raises(RunError, match=words):
        run(out=tmp_path, transport="inproc", duration=0.1, params=params)


def test_a_step_the_controller_does_not_answer_applies_the_fallback_and_is_counted(
    tmp_path, monkeypatch
):
    """As the node: no command for a state (the law refused it, or its torque was not
    finite) is a missed deadline, and the simulator applies ``fallback`` for that step."""
    from ric_controller.core import ControllerCore

    step = ControllerCore.step
    unanswered = {k * 1_000_000 for k in range(100, 110)}
    monkeypatch.setattr(
        ControllerCore,
        "step",
        lambda self, stamp, q, dq: None if stamp in unanswered else step(self, stamp, q, dq),
    )
    m = run(
        out=tmp_path, transport="inproc", duration=0.2, params={"ric_sim": {"fallback": "hold"}}
    )
    assert m["missed_deadlines"] == 10 and not m["healthy"]
    topics, _ = read_recording(m["recording"])
    from ric_bringup.record.monitor import series_from_messages

    s = series_from_messages({t: deserialize(topics, t) for t in STEP_TOPICS})
    assert len(s["cmd_t"]) == len(s["state_t"]) - 10
    # held: the applied torque of steps 100-109 (in the states 101-110) is that of step 99
    np.testing.assert_array_equal(s["effort"][101:111], np.tile(s["effort"][100], (10, 1)))


def test_ric_run_refuses_a_realtime_inproc_run(tmp_path):
    import subprocess

    from procs import RIC

    p = subprocess.run(
        [RIC, "run", "--transport", "inproc", "--realtime", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "--realtime needs --transport ros" in p.stderr
    with pytest.raises(ValueError, match="lockstep"):
        run(out=tmp_path, transport="inproc", lockstep=False)


@pytest.mark.parametrize("transport", ["inproc", "ros"])
def test_ric_run_refuses_an_out_folder_that_holds_a_bag(tmp_path, transport):
    """A bag is never written over: ``--out`` naming an earlier run's folder is refused
    with exit 2 and the reason, before anything starts, and the folder is left as it was."""
    import subprocess

    from procs import RIC

    (tmp_path / "metadata.yaml").write_text("earlier run\n")
    p = subprocess.run(
        [RIC, "run", "--transport", transport, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "holds a bag already (metadata.yaml)" in p.stderr and "another --out" in p.stderr
    assert "Traceback" not in p.stderr
    assert sorted(f.name for f in tmp_path.iterdir()) == ["metadata.yaml"]
    assert (tmp_path / "metadata.yaml").read_text() == "earlier run\n"


def test_ric_compare_refuses_an_out_folder_that_holds_a_comparison(tmp_path):
    """The same for ``ric compare``: one mode's folder holding a bag stops it before any
    run starts (no other mode's folder is made)."""
    import subprocess

    from procs import RIC

    (tmp_path / "ric").mkdir()
    (tmp_path / "ric" / "metadata.yaml").write_text("earlier run\n")
    p = subprocess.run(
        [RIC, "compare", "--out", str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "ric compare:" in p.stderr and "holds a bag already" in p.stderr
    assert "Traceback" not in p.stderr
    assert sorted(f.name for f in tmp_path.iterdir()) == ["ric"]


def test_a_re_sent_state_is_answered_with_the_bytes_of_its_first_answer():
    """The simulator re-sends the state at t = 0 until the run starts (and after a
    missed deadline): each answer must be the first one, to the sign of every zero."""
    from ric_bringup.running.inproc import build
    from ric_bringup.running.orchestrator import prepare_config
    from ric_controller.node import InternalsWriter

    sim, _, ctl, _ = build(prepare_config())
    w = InternalsWriter(list(sim.world.joint_names), ctl.task.labels)
    try:
        for k in range(3):
            s, ns = sim.state, sim.stamp_ns
            answers = []
            for _ in range(3):
                ctl.add_wrench(ns, contract.WORLD_FRAME, s.force.copy())
                a = ctl.step(ns, s.q, s.dq)
                answers.append(
                    (
                        a.tau.tobytes(),
                        w.task_state(ns, a.parts, a.target),
                        w.force(ns, a.force),
                        w.torques(ns, a.tau, a.parts),
                    )
                )
            assert answers[1:] == answers[:1] * 2, f"step {k}"
            sim.answer(sim.clamp(a.tau))
    finally:
        sim.world.close()


def test_both_record_the_state_publishers_transforms(both):
    """/tf: every transform the live state publisher (ROS) sent is its own code's for the
    recorded state (or task state) of that stamp, at stamps its due rule made due; when it
    got every due state, the same transforms at the same stamps as the in-process run's.
    Under load it may not: it takes /joint_states best effort, as robot_state_publisher,
    and its task-state subscription may match after the run started (nothing waits for
    it), so the first targets are not sent; the failure message counts such states.
    /tf_static: the same fixed frames, the crank where the simulator has it."""
    from tf_replay import replay, states_by_stamp, tf_entries

    from ric_bringup.record.bag import typestore
    from ric_bringup.record.live_tf import state_publisher_params, tf_available
    from ric_bringup.running.run_config import run_config_of
    from ric_state_publisher.core import frames_from_values

    if not tf_available():
        pytest.skip("tf2_msgs is not installed (make venv builds it): no live /tf")
    store = typestore()
    ros, inproc = both
    a, meta = read_recording(ros["recording"])
    b, _ = read_recording(inproc["recording"])
    tf_a, tf_b = tf_entries(a["/tf"][1], store), tf_entries(b["/tf"][1], store)
    assert len(tf_b) > 100
    task = contract.CONTROLLER_TOPICS["task_state"]
    r = replay(
        frames_from_values(state_publisher_params(run_config_of(ros["recording"], meta["params"]))),
        states_by_stamp(a[contract.JOINT_STATES][1], store),
        states_by_stamp(a[task][1], store),
        tf_a,
    )
    assert not r.problems, f"{r.problems[:5]} ({len(r.problems)} in all); {r.losses()}"
    # a node that misses most states is broken, not loaded
    inproc_stamps = {k[0] for k in tf_b}
    assert len(r.joint_stamps) > len(inproc_stamps) / 2, r.losses()
    if r.lossless:  # then its /tf is the in-process run's, but for what was not recorded
        unrecorded = {*r.unrecorded, *r.end_states}, {*r.unrecorded_targets, *r.end_targets}
        expected = {k: v for k, v in tf_b.items() if k[0] not in unrecorded[k[2] == "target"]}
        differ = set(tf_a) ^ set(expected)
        differ |= {k for k in tf_a.keys() & expected.keys() if tf_a[k] != expected[k]}
        assert tf_a == expected, f"{len(differ)} entries differ, though no state was lost; " + (
            r.losses()
        )
    # the fixed frames: the last message of each (stamps differ: the node's clock at start)
    static_a = {k[1:]: v for k, v in tf_entries(a["/tf_static"][1][-1:], store).items()}
    static_b = {k[1:]: v for k, v in tf_entries(b["/tf_static"][1][-1:], store).items()}
    assert static_a == static_b
