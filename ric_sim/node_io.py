"""The ``ric_sim`` node's messages: the state out, the commands in.

Out: the state of step k as /joint_states (:func:`state_names`' order, serialized in
place by :func:`state_bytes`), its wrench on /ft_sensor/wrench, the disturbance and
/clock. In: an effort command (a stamped JointState, or a forward command of
``command_interface: forward_effort``) is parsed and checked (:mod:`ric_msgs_py.contract`);
a bad one is dropped and counted in ``rejected`` by kind, an answer to an earlier state
counted in ``stale_commands``; a good one is clamped to the URDF's limits, timed (its
state's publication to its arrival) and handed to the stepping (``_answer`` in lockstep,
``_newest`` in realtime, applied while :meth:`SimIO._command_fresh`).

A forward command carries no stamp, so which state it answered is not in it: the
controller's stamped record of the torque it sent (/ric_controller/torques, its first
part) tells, and :class:`LateAnswers` holds a step that applied a command until that
record decides whether the command answered the step's own state (else the step is a
missed deadline, as a joint_state command of an older stamp is).

:class:`SimIO` is a part of :class:`~ric_sim.node.SimNode` (a mixin): it runs in the
control path's thread under the node's lock, on the node's ``core``, ``inputs`` and
publishers. Plain Python: no rclpy.
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque

import numpy as np
from rosgraph_msgs.msg import Clock

import ric_msgs_py as contract
from ric_msgs_py import cdr

from .ft_output import ft_output
from .world import ArmWorld, WorldState


def state_names(world: ArmWorld) -> list[str]:
    """The joints of /joint_states: the controlled joints, the held joints, then the
    crank joint (in the crank environment)."""
    crank = [contract.CRANK_JOINT] if world.crank is not None else []
    return list(world.joint_names) + list(world.held_names) + crank


def state_bytes(
    writer: cdr.JointStateWriter, stamp_ns: int, s: WorldState, crank: bool = True
) -> bytes:
    """/joint_states of the world state ``s``, serialized in the order of
    :func:`state_names`: :func:`state_lists`."""
    return writer.write(stamp_ns, *state_lists(s, crank))


def state_lists(s: WorldState, crank: bool = True) -> tuple[list, list, list]:
    """(positions, velocities, efforts) of /joint_states for the world state ``s``, in
    the order of :func:`state_names`: the controlled joints, the held joints (effort: their
    position motors' force) and, with ``crank``, the crank joint (its effort 0: nothing
    drives it)."""
    # lists, not (*array, x): iterating a numpy array costs a numpy scalar per value
    if crank and not s.held_q:  # the paper's arm in the crank
        return (
            s.q.tolist() + [s.crank_angle],
            s.dq.tolist() + [s.crank_velocity],
            s.tau.tolist() + [0.0],
        )
    q, dq, tau = s.q.tolist(), s.dq.tolist(), s.tau.tolist()
    q += s.held_q
    dq += s.held_dq
    tau += s.held_tau
    if crank:
        q.append(s.crank_angle)
        dq.append(s.crank_velocity)
        tau.append(0.0)
    return q, dq, tau


# A step a record has not decided within this many later steps is taken as answered:
# no record comes (a controller that does not publish them), the rule without records.
RECORD_HORIZON = 256


class LateAnswers:
    """Realtime over forward_effort: which steps applied the answer to a state older than
    their own (a late answer), from the controller's stamped records of what it sent.

    A step from state k that applied a command (the newest one that came in its period)
    applied k's answer exactly when the record stamped k holds that command's values
    (float64, unchanged on the way). Records come in the order of their stamps, so a
    record stamped after k with none stamped k says that k was not answered (skipped).
    A step no record decides within :data:`RECORD_HORIZON` later steps counts as
    answered. Two answers of equal torque cannot be told apart (either is on time).
    """

    def __init__(self) -> None:
        self._steps: deque = deque()  # (stamp_ns, values (m,), tick time [s]) undecided
        self._records: dict[int, np.ndarray] = {}  # stamp_ns -> the torque sent
        self._newest = -1  # stamp of the newest record

    def reset(self) -> None:
        """Time went back (~/reset): the steps and records of the run before are dropped."""
        self._steps.clear()
        self._records.clear()
        self._newest = -1

    def step(self, stamp_ns: int, values, at: float) -> list[float]:
        """A step from the state ``stamp_ns`` applied the command ``values`` (arm order,
        as sent); the tick times of the steps now decided late."""
        self._steps.append((stamp_ns, np.array(values, dtype=float), at))
        return self._decide()

    def record(self, stamp_ns: int, sent) -> list[float]:
        """The controller sent ``sent`` (arm order) answering the state ``stamp_ns``; the
        tick times of the steps now decided late."""
        if stamp_ns < self._newest:  # out of order, or of the run before a reset
            return []
        self._newest = stamp_ns
        self._records[stamp_ns] = np.array(sent, dtype=float)
        if len(self._records) > RECORD_HORIZON:  # records no step came for
            del self._records[min(self._records)]
        return self._decide()

    def _decide(self) -> list[float]:
        late = []
        while self._steps:
            stamp, values, at = self._steps[0]
            sent = self._records.get(stamp)
            if sent is None and stamp >= self._newest and len(self._steps) <= RECORD_HORIZON:
                break  # its record may still come
            self._steps.popleft()
            if sent is None:
                if stamp < self._newest:  # a later state's record came first: k unanswered
                    late.append(at)
            elif not np.array_equal(sent, values):
                late.append(at)
        if self._steps:
            for k in [k for k in self._records if k < self._steps[0][0]]:
                del self._records[k]
        return late


class SimIO:
    """The node's state out and commands in (see module docstring)."""

    def _init_io(self) -> None:
        """The writers of the state out and the wall times of its publications."""
        self._state_writer = cdr.JointStateWriter(self.state_names)
        self._wrench_writer = cdr.WrenchWriter(self.world.wrench_frame)
        self._disturbance_writer = cdr.WrenchWriter(contract.WORLD_FRAME)
        self._ft = ft_output(self.params)
        self.stale_commands = 0
        self._published_at = 0.0
        # forward_effort: the torques records and the steps they decide
        self._late_answers = LateAnswers()
        self._torques_layout: cdr.MessageLayout | None = None
        self._torques_index = np.zeros(0, dtype=np.intp)
        self._newest_sent = np.zeros(0)
        # Wall time each recent state was published, to time its command's arrival.
        self._publish_wall: OrderedDict[int, float] = OrderedDict()

    # -- state out ---------------------------------------------------------------------
    def publish_state(self, resend: bool = True) -> None:
        """State and wrench of step k (and /clock on its schedule, or when ``resend``)."""
        # the state of step k as published (after a step, a start, a reset: the core's)
        s = self.core.state
        ns = self.stamp_ns
        # Serialized in place from templates (ric_msgs_py.cdr): cheaper than building
        # message objects for rclpy to convert. The wrench first: a controller woken by
        # the state finds its wrench already in.
        self.pub_wrench.publish(
            self._wrench_writer.write(ns, *self._ft.wrench(ns, s.force, s.torque))
        )
        if self._publish_disturbance:
            self.pub_disturbance.publish(self._disturbance_writer.write(ns, s.disturbance))
        self.pub_state.publish(state_bytes(self._state_writer, ns, s, self._crank))
        if self.pub_clock is not None and (resend or self.k % self.clock_every == 0):
            self.pub_clock.publish(Clock(clock=contract.ns_to_stamp(ns)))
        self._published_at = time.monotonic()
        # The first publication of a state counts, once running: the answer to a state
        # held before the start would otherwise be timed from its first publication.
        if self.started and ns not in self._publish_wall:
            self._publish_wall[ns] = self._published_at
            if len(self._publish_wall) > 1000:
                self._publish_wall.popitem(last=False)

    # -- commands in -------------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        """One serialized effort command: validate, then use it or count why not."""
        if self.forward:
            self._on_forward_command(data)
            return
        try:
            stamp, tau = contract.parse_effort_command_cdr(data, self.arm_joints)
        except contract.ContractError as exc:
            self.rejected.add(exc.kind, str(exc))
            return
        if stamp > self.stamp_ns:
            if stamp <= self._stamp_before_reset:
                # the answer to a state from before the last ~/reset, in flight when it
                # came: not applied, and no fault of the sender's
                self.stale_commands += 1
                return
            self.rejected.add(
                "future_stamp", f"stamp {stamp} ns is ahead of the simulation ({self.stamp_ns} ns)"
            )
            return
        sent = self._publish_wall.pop(stamp, None)
        if sent is not None and self.started:
            # state published -> its command received, both on this node's wall clock
            self._record_latency((time.monotonic() - sent) * 1e6, sent)
        clamped = self.core.clamp(tau)
        if self.mode == "lockstep":
            if stamp == self.stamp_ns:
                self._answer = clamped
                self.lockstep_poll()  # step now: event-driven, no polling delay
            else:
                self.stale_commands += 1
            return
        if self._newest is not None and stamp < self._newest[0]:
            self.rejected.add(
                "past_stamp",
                f"stamp {stamp} ns is older than the newest command ({self._newest[0]} ns)",
            )
            return
        self._newest = (stamp, clamped)
        if stamp == self.stamp_ns:
            self._answered = True

    def _on_forward_command(self, data: bytes) -> None:
        """One serialized Float64MultiArray: the forward command controller's size check,
        and a message with a non-finite value dropped, both counted. It answers the newest
        state published before it came (its latency is timed from that state)."""
        try:
            values = contract.parse_forward_effort_cdr(data, len(self._command_order))
        except contract.ContractError as exc:
            self.rejected.add(exc.kind, str(exc))
            return
        now = time.monotonic()
        # the newest state published (the current one), timed by its first answer only
        sent = self._publish_wall.pop(self.stamp_ns, None)
        if sent is not None and self.started:
            self._record_latency((now - sent) * 1e6, sent)
        tau = values[self._command_inverse]
        clamped = self.core.clamp(tau)
        # labelled with the current state, which it may not answer: LateAnswers decides
        self._newest = (self.stamp_ns, clamped)
        self._newest_sent = tau
        self._newest_wall = now
        self._answered = True

    def _on_torques(self, data: bytes) -> None:
        """One serialized /ric_controller/torques of the controller: the torque it sent
        (its first part) answering the state of its stamp, for :class:`LateAnswers`. A
        record of a state not yet published (of a run before a ~/reset) is not one of
        this run's; one without the arm's joints is not used (said in the log)."""
        got = self._torques_layout.values(data) if self._torques_layout is not None else None
        if got is None:
            try:
                stamp, _, names, _, _, effort = cdr.joint_state_fields(data, "torques record")
                # names '<part>.<joint>', the torque sent the first part
                part = names[0].split(".", 1)[0] if names else ""
                index = np.array([names.index(f"{part}.{j}") for j in self.arm_joints])
                sent = np.asarray(effort)[index]
            except (contract.ContractError, ValueError, IndexError) as exc:
                self.get_logger().warning(
                    f"a torques record without the arm's joints is not used ({exc!r})",
                    throttle_duration_sec=10.0,
                )
                return
            self._torques_index = index
            # the next ones read by a view of their values: the efforts alone (a record
            # with positions or velocities too takes the full parse every time)
            layout = cdr.MessageLayout.of_joint_state(data)
            self._torques_layout = layout if layout and layout.count == len(effort) else None
        else:
            stamp, values = got
            sent = values[self._torques_index]
        if stamp > self.stamp_ns:
            return
        for at in self._late_answers.record(stamp, sent):
            self._missed_deadline(at)

    def _command_fresh(self, now: float) -> bool:
        """Realtime: the newest command may still be applied: joint_state, it answers a
        state at most watchdog_s (simulation time) old; forward_effort, it came at most
        command_timeout_s (wall clock) ago."""
        if self._newest is None:
            return False
        if self.forward:
            return now - self._newest_wall <= self.params["command_timeout_s"]
        return (self.stamp_ns - self._newest[0]) * 1e-9 <= self.params["watchdog_s"]
