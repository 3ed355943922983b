"""The live state publisher's /tf checked against its own code, state by state.

The live node takes /joint_states with sensor-data QoS (best effort, a few deep), as
robot_state_publisher does: under load it may not get every state, and its due rule (at
most publish_frequency transforms per second of stamps) then sends at other stamps than a
run that gets them all. What it must never do is send a transform that its own code
(:class:`ric_state_publisher.core.SceneFrames`) does not give for the state of that stamp,
or send a state its due rule did not make due. :func:`replay` walks a run's recorded
states (the recorder takes them reliably) through a fresh ``SceneFrames`` beside the
node's /tf. A sent transform must be due and must be the code's, exactly. A due state
with no transform in the recording was either never had by the node (its rule stays, so
the next state it had is due at once: the stamps after the gap are off the old grid) or
sent and its /tf not recorded (the rule moved on: the next stamp sent is the one it
gives); which of the two explains the next stamp sent is the one counted.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from ric_state_publisher.core import TARGET_FRAME, SceneFrames, target_transform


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
    """What :func:`replay` found, by stamp [ns], for the moving joints' transforms and for
    the target's: the stamps sent; the due states the node never had (``lost_*``: its rule
    did not move on, the next state it had was due); the stamps the node sent but the
    recorder has no /tf of (``unrecorded_*``: its rule moved on, the next stamp sent is
    the one after them); ``end_*``: the due stamps after the last one sent (the run ended
    before the node or the recorder had them: either); and every way the node's /tf broke
    its own rule (``problems``)."""

    joint_stamps: list[int] = field(default_factory=list)
    task_stamps: list[int] = field(default_factory=list)
    lost_states: list[int] = field(default_factory=list)
    lost_task_states: list[int] = field(default_factory=list)
    unrecorded: list[int] = field(default_factory=list)
    unrecorded_targets: list[int] = field(default_factory=list)
    end_states: list[int] = field(default_factory=list)
    end_targets: list[int] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def lossless(self) -> bool:
        """The node had every due state and task state."""
        return not self.lost_states and not self.lost_task_states

    @property
    def complete(self) -> bool:
        """Nothing lost, and the recording holds every transform due."""
        return self.lossless and not (
            self.unrecorded or self.unrecorded_targets or self.end_states or self.end_targets
        )

    def losses(self) -> str:
        """The losses in words, for a failure message."""

        def words(lost, sent):
            if not lost:
                return "0"
            early = sum(1 for s in lost if not sent or s < sent[0])
            return f"{len(lost)} (first at {lost[0] / 1e9:.3f} s, {early} before the first sent)"

        return (
            f"the live state publisher never had {words(self.lost_states, self.joint_stamps)} "
            f"due /joint_states and {words(self.lost_task_states, self.task_stamps)} due task "
            f"states; the recorder has no /tf of {words(self.unrecorded, self.joint_stamps)} "
            f"joint and {words(self.unrecorded_targets, self.task_stamps)} target stamps it "
            f"sent; {len(self.end_states)} joint and {len(self.end_targets)} target stamps due "
            f"after the last sent; it sent {len(self.joint_stamps)} joint and "
            f"{len(self.task_stamps)} target stamps"
        )


class _Joints:
    """The joints' due rule of ``frames``, asked without moving it on (``due``)."""

    def __init__(self, frames: SceneFrames) -> None:
        self.frames = frames

    def due(self, stamp: int, state) -> bool:
        return self.frames.due(stamp, state[0])

    def send(self, stamp: int, state) -> dict:
        return _entries(self.frames.joint_state(stamp, *state) or [], stamp)

    def save(self):
        return dict(self.frames.last_published_ns), set(self.frames.seen)

    def restore(self, saved) -> None:
        self.frames.last_published_ns, self.frames.seen = saved


class _Targets(_Joints):
    """The target's due rule of ``frames`` (a task state without targets is never due)."""

    def due(self, stamp: int, state) -> bool:
        f, last = self.frames, self.frames.target_published_ns
        if target_transform(dict(zip(*state)), f.prefix) is None:
            return False
        period = int(1e9 / f.frequency)
        return f.ignore_timestamp or last is None or not last <= stamp < last + period

    def send(self, stamp: int, state) -> dict:
        t = self.frames.task_state(stamp, dict(zip(*state)))
        return _entries([t] if t is not None else [], stamp)

    def save(self):
        return self.frames.target_published_ns

    def restore(self, saved) -> None:
        self.frames.target_published_ns = saved


def _walk(rule, states: dict, sent: dict, what: str, problems: list) -> tuple:
    """(sent, lost, unrecorded, at the end) stamps of one stream; see :class:`Replay`."""
    stamps = sorted(states)
    done, lost, unrecorded, end = [], [], [], []
    i = 0
    while i < len(stamps):
        s = stamps[i]
        got = sent.get(s)
        if not rule.due(s, states[s]):
            if got is not None:
                problems.append(f"{what} at {s} ns: that state was not due")
            i += 1
            continue
        if got is not None:
            done.append(s)
            if got != rule.send(s, states[s]):
                problems.append(f"{what} at {s} ns are not the code's for the state")
            i += 1
            continue
        # due, not in the recording: which explains the next stamp sent, that the node
        # had these states and sent them (its rule moved on), or that it never had them?
        j = next((k for k in range(i, len(stamps)) if stamps[k] in sent), len(stamps))
        saved, chain = rule.save(), []
        for k in range(i, j):
            if rule.due(stamps[k], states[stamps[k]]):
                rule.send(stamps[k], states[stamps[k]])
                chain.append(stamps[k])
        if j == len(stamps):
            end += chain
        elif rule.due(stamps[j], states[stamps[j]]):
            unrecorded += chain
        else:
            rule.restore(saved)
            lost += stamps[i:j]
        i = j
    return done, lost, unrecorded, end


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
    out.joint_stamps, out.lost_states, out.unrecorded, out.end_states = _walk(
        _Joints(frames), states, by_stamp, "joint transforms", out.problems
    )
    out.task_stamps, out.lost_task_states, out.unrecorded_targets, out.end_targets = _walk(
        _Targets(frames), task_states, task_by_stamp, "the target", out.problems
    )
    return out
