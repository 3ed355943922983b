"""The live state publisher's /tf checked against its own code, state by state.

The live node takes /joint_states with sensor-data QoS (best effort, a few deep), as
robot_state_publisher does: under load it may not get every state, and its due rule (at
most publish_frequency transforms per second of stamps) then sends at other stamps than a
run that gets them all. What it must never do is send a transform that its own code
(:class:`ric_state_publisher.core.SceneFrames`) does not give for the state of that stamp,
or send a state its due rule did not make due. :func:`replay` walks a run's recorded
states (the recorder takes them reliably) through a fresh ``SceneFrames`` beside the
node's /tf: a recorded state that is due but was not sent is one the node cannot have
received (counted as lost; it does not move the rule on), or, if the recorder's own /tf
subscription lost it, one it sent that was not recorded; a sent one must be due and must
be the code's transforms, exactly.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from ric_state_publisher.core import TARGET_FRAME, SceneFrames


def stamp_of(data: bytes) -> int:
    """The header stamp [ns] of a serialized stamped message."""
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def tf_entries(rows, store) -> dict:
    """{(stamp ns, parent, child): (x, y, z, qx, qy, qz, qw)} of recorded TFMessages."""
    out = {}
    for _, data in rows:
        msg = store.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
        for t in msg.transforms:
            stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
            tr, r = t.transform.translation, t.transform.rotation
            out[(stamp, t.header.frame_id, t.child_frame_id)] = (
                tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w,
            )  # fmt: skip
    return out


def states_by_stamp(rows, store) -> dict:
    """{stamp ns: (names, positions)} of recorded JointStates, the first of each stamp
    (the state at t = 0 is recorded several times, the same bytes)."""
    out = {}
    for _, data in rows:
        stamp = stamp_of(data)
        if stamp not in out:
            msg = store.deserialize_cdr(data, "sensor_msgs/msg/JointState")
            out[stamp] = (list(msg.name), [float(p) for p in msg.position])
    return out


def _entries(transforms, stamp: int) -> dict:
    return {
        (stamp, t.parent, t.child): (*(float(v) for v in t.translation),
                                     *(float(v) for v in t.rotation))
        for t in transforms
    }  # fmt: skip


@dataclass
class Replay:
    """What :func:`replay` found: the stamps sent, the due states not sent (``lost_*``:
    the node cannot have had them), and every way the node's /tf broke its own rule."""

    joint_stamps: list[int] = field(default_factory=list)
    task_stamps: list[int] = field(default_factory=list)
    lost_states: list[int] = field(default_factory=list)
    lost_task_states: list[int] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def lossless(self) -> bool:
        return not self.lost_states and not self.lost_task_states

    def losses(self) -> str:
        """The losses in words, for a failure message: how many, and how many of them came
        before the first stamp sent (a subscription not yet matched when the run started)."""

        def words(lost, sent, what):
            early = sum(1 for s in lost if not sent or s < sent[0])
            first = (
                f", first at {lost[0] / 1e9:.3f} s, {early} before the first sent" if lost else ""
            )
            return f"{len(lost)} due {what}{first}"

        return (
            f"{words(self.lost_states, self.joint_stamps, '/joint_states')} and "
            f"{words(self.lost_task_states, self.task_stamps, 'task states')} have no "
            "transform in the recording: the live state publisher never had them (or the "
            f"recorder never had its /tf; it sent {len(self.joint_stamps)} joint and "
            f"{len(self.task_stamps)} target stamps)"
        )


def replay(frames: SceneFrames, states: dict, task_states: dict, sent: dict) -> Replay:
    """The node's /tf ``sent`` (:func:`tf_entries`) against ``frames`` (fresh, the node's
    parameters) fed the recorded ``states`` and ``task_states`` ({stamp: (names,
    positions)}, :func:`states_by_stamp`) in stamp order."""
    out = Replay()
    target = frames.prefix + TARGET_FRAME
    by_stamp: dict[int, dict] = {}
    task_by_stamp: dict[int, dict] = {}
    for key, value in sent.items():
        (task_by_stamp if key[2] == target else by_stamp).setdefault(key[0], {})[key] = value
    for stamp in sorted(set(by_stamp) - set(states)):
        out.problems.append(f"joint transforms at {stamp} ns, where no state was recorded")
    for stamp in sorted(set(task_by_stamp) - set(task_states)):
        out.problems.append(f"a target at {stamp} ns, where no task state was recorded")
    for stamp in sorted(states):
        names, positions = states[stamp]
        got = by_stamp.get(stamp)
        if not frames.due(stamp, names):
            if got is not None:
                out.problems.append(f"joint transforms at {stamp} ns: that state was not due")
            continue
        if got is None:
            out.lost_states.append(stamp)  # due, not sent: the node never had it
            continue
        expected = _entries(frames.joint_state(stamp, names, positions) or [], stamp)
        out.joint_stamps.append(stamp)
        if got != expected:
            out.problems.append(f"joint transforms at {stamp} ns are not the code's for the state")
    for stamp in sorted(task_states):
        names, positions = task_states[stamp]
        got = task_by_stamp.get(stamp)
        before = frames.target_published_ns
        t = frames.task_state(stamp, dict(zip(names, positions)))
        if t is None:
            if got is not None:
                out.problems.append(f"a target at {stamp} ns: that task state was not due")
            continue
        if got is None:
            frames.target_published_ns = before  # the node never had it: the rule stays
            out.lost_task_states.append(stamp)
            continue
        out.task_stamps.append(stamp)
        if got != _entries([t], stamp):
            out.problems.append(f"the target at {stamp} ns is not the code's for the task state")
    return out
