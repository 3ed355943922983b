"""The check of the live state publisher's /tf (tf_replay.replay) on made-up runs: a node
that got every state passes as lossless; one that lost states passes with them counted
(not lossless: its stamps are not the full run's); one that sent a wrong transform, or a
state its rule had not made due, fails."""

from __future__ import annotations

import math

from conftest import PLANAR_URDF
from tf_replay import _entries, replay

from ric_state_publisher.core import SceneFrames, UrdfTree

NAMES = ["joint1", "joint2", "joint3", "joint4", "crank_joint"]
STEPS = 200  # 1 ms apart: 0.2 s, 11 due at 50 Hz


def frames() -> SceneFrames:
    return SceneFrames(UrdfTree(PLANAR_URDF.read_text()), 50.0, crank=(None, 0.1))


def run():
    """({stamp: (names, positions)}, task states alike) of a made-up run."""
    states, tasks = {}, {}
    for k in range(STEPS):
        s = k * 1_000_000
        states[s] = (NAMES, [0.01 * k + j for j in range(len(NAMES))])
        tasks[s] = (["phi", "phi_d", "r_d"], [0.0, math.sin(k / 50), 0.1])
    return states, tasks


def node(states, tasks, lost=(), lost_tasks=()) -> dict:
    """The /tf entries of a node (the publisher's own code) that never got ``lost``."""
    f, out = frames(), {}
    for s in sorted(states):
        if s not in lost:
            out.update(_entries(f.joint_state(s, *states[s]) or [], s))
    for s in sorted(tasks):
        names, positions = tasks[s]
        t = None if s in lost_tasks else f.task_state(s, dict(zip(names, positions)))
        out.update(_entries([t] if t else [], s))
    return out


def test_a_node_that_got_every_state_is_lossless():
    states, tasks = run()
    r = replay(frames(), states, tasks, node(states, tasks))
    assert r.lossless and r.complete and not r.problems
    assert r.joint_stamps == r.task_stamps == [k * 20_000_000 for k in range(10)]


def test_lost_states_are_counted_and_the_rule_follows_the_states_the_node_had():
    states, tasks = run()
    sent = node(states, tasks, lost={20_000_000, 21_000_000}, lost_tasks={40_000_000})
    r = replay(frames(), states, tasks, sent)
    assert not r.problems
    assert r.lost_states == [20_000_000, 21_000_000] and r.lost_task_states == [40_000_000]
    assert (
        not r.lossless and "never had 2 (first at 0.020 s, 0 before the first sent)" in r.losses()
    )
    assert not (r.unrecorded or r.unrecorded_targets or r.end_states or r.end_targets)
    # the next state it had was due, and from it on the period counts
    assert r.joint_stamps[:3] == [0, 22_000_000, 42_000_000]
    assert sent != node(states, tasks)


def test_transforms_sent_but_not_recorded_are_told_from_states_the_node_never_had():
    """The recorder lost the node's /tf at 40 ms (and the targets from 180 ms): the node's
    rule moved on, so the next stamps sent are on the 20 ms grid still."""
    states, tasks = run()
    full = node(states, tasks)
    sent = {k: v for k, v in full.items() if k[0] != 40_000_000 or k[2] == "target"}
    sent = {k: v for k, v in sent.items() if k[0] < 180_000_000 or k[2] != "target"}
    r = replay(frames(), states, tasks, sent)
    assert not r.problems and r.lossless and not r.complete
    assert r.unrecorded == [40_000_000] and r.end_targets == [180_000_000]
    assert not r.lost_states and not r.unrecorded_targets and not r.end_states
    assert r.joint_stamps == [k * 20_000_000 for k in range(10) if k != 2]
    assert replay(frames(), states, tasks, full).complete


def test_a_wrong_transform_or_a_state_not_due_fails():
    states, tasks = run()
    sent = node(states, tasks)
    key = next(k for k in sent if k[0] == 40_000_000 and k[2] != "target")
    wrong = {**sent, key: (*sent[key][:6], sent[key][6] + 1e-12)}
    assert replay(frames(), states, tasks, wrong).problems == [
        "joint transforms at 40000000 ns are not the code's for the state"
    ]
    extra = {**sent, (5_000_000, *key[1:]): sent[key]}
    assert "that state was not due" in replay(frames(), states, tasks, extra).problems[0]
    unknown = {**sent, (5_000_001, *key[1:]): sent[key]}
    assert "no state was recorded" in replay(frames(), states, tasks, unknown).problems[0]
