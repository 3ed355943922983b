"""Realtime over forward_effort, the simulator's count of late answers: a stampless
command that came in a step's period counts as that step's answer only when the
controller's stamped record of what it sent (/ric_controller/torques) says it answered
the step's own state. The count is checked against the lags
:func:`ric_bringup.analysis.command_lag.command_lags` measures from the same states and
records, as it measures them from a bag."""

from __future__ import annotations

import time

import numpy as np
import pytest
from node_harness import overrides

from ric_bringup.analysis.command_lag import command_lags
from ric_controller.node_io import part_names
from ric_msgs_py import cdr
from ric_sim.node import SimNode
from ric_sim.node_io import RECORD_HORIZON, LateAnswers

COMMAND_JOINTS = ["joint3", "joint1", "joint4", "joint2"]  # the effort controller's order


class Loop:
    """A forward_effort realtime SimNode driven by hand: commands and records handed to
    it as its control path takes them, its ticks called at their due time (no wall-clock
    race: the test decides what came in each period)."""

    def __init__(self, context) -> None:
        self.sim = SimNode(
            context=context,
            parameter_overrides=overrides(
                {
                    "mode": "realtime",
                    "rate_hz": 200.0,
                    "command_interface": "forward_effort",
                    "command_joints": COMMAND_JOINTS,
                    "command_timeout_s": 10.0,
                }
            ),
        )
        arm = self.sim.arm_joints
        self.order = np.array([arm.index(j) for j in COMMAND_JOINTS])
        self.commands = cdr.Float64ArrayWriter(len(arm))
        self.records = cdr.JointStateWriter(part_names(arm), counts=(0, 0, 4 * len(arm)))
        self.sent: dict[int, np.ndarray] = {}  # stamp -> torque, as the records say
        self.applied = [np.zeros(len(arm))]  # each state's effort: the torque applied
        self.stamps = [self.sim.stamp_ns]

    def tau(self, k: int) -> np.ndarray:
        """The controller's answer to state k (arm order): distinct for every k."""
        return np.array([0.5 + 0.01 * k, -0.3, 0.2 - 0.01 * k, 0.1])

    def command(self, k: int) -> None:
        """The forward command answering state k (it carries no stamp)."""
        self.sim._on_command(self.commands.write(self.tau(k)[self.order]))

    def record(self, k: int) -> None:
        """The controller's record of its answer to state k, stamped with k's stamp."""
        stamp = k * self.sim.step_ns
        self.sent[stamp] = self.tau(k)
        effort = np.concatenate([self.tau(k), np.zeros(3 * len(self.tau(k)))])
        self.sim._on_torques(self.records.write(stamp, effort=effort))

    def answer(self, k: int) -> None:
        self.command(k)
        self.record(k)

    def tick(self) -> None:
        now = time.monotonic()
        self.sim._next_tick = now
        self.sim._realtime_tick(now)
        self.applied.append(self.sim.core.state.tau.copy())
        self.stamps.append(self.sim.stamp_ns)

    def late_steps(self) -> int:
        """Steps whose applied command answered an older state, as a bag reads them."""
        sent = sorted(self.sent)
        lags = command_lags(
            {
                "state_t": np.array(self.stamps) * 1e-9,
                "effort": np.array(self.applied),
                "cmd_t": np.array(sent) * 1e-9,
                "cmd_effort": np.array([self.sent[s] for s in sent]),
            }
        )
        assert np.all(lags >= 0)  # every step applied a command some record has
        return int(np.count_nonzero(lags >= 1))


@pytest.fixture
def loop(ros_context):
    made = Loop(ros_context)
    yield made
    made.sim.destroy_node()


def test_a_late_answer_in_the_next_period_is_a_missed_deadline(loop):
    """States 0, 1 answered in their periods; 2's answer comes in 3's period (and 3's
    not at all); 4 answered in its period, its record a tick later. Steps 2 (nothing new
    came: 1's answer held) and 3 (2's late answer applied) applied an older answer. The
    simulator counted step 3 as answered before: 1 missed deadline, not 2."""
    loop.answer(0)
    loop.tick()  # the first answer: the run is engaged from here
    loop.answer(1)
    loop.tick()
    loop.tick()  # no command in 2's period
    loop.answer(2)  # late, in 3's period
    loop.tick()
    loop.command(4)
    loop.tick()
    loop.record(4)  # the record after the tick: the step is decided when it comes
    loop.answer(5)
    loop.tick()
    assert loop.sim.stamp_ns == 6 * loop.sim.step_ns
    assert loop.late_steps() == 2
    assert loop.sim.missed_deadlines == 2


def test_a_skipped_state_is_decided_by_the_next_record(loop):
    """The controller, busy with 1, answers it in 2's period, skips 2 and answers 3 in
    its period: step 1 held 0's answer, step 2 applied 1's. Step 2 is undecided until a
    record of a later state (3) says 2 was never answered."""
    loop.answer(0)
    loop.tick()
    loop.tick()  # nothing in 1's period
    loop.answer(1)  # late, in 2's period
    loop.tick()
    assert loop.sim.missed_deadlines == 1  # step 2 undecided: 2's record may still come
    loop.answer(3)
    loop.tick()
    assert loop.late_steps() == 2
    assert loop.sim.missed_deadlines == 2


def test_without_records_a_command_in_the_period_counts_as_its_answer():
    """A controller that publishes no records (none ever comes): a step that applied a
    command in its period is taken as answered once RECORD_HORIZON later steps passed,
    the rule without records; none is held longer."""
    late = LateAnswers()
    for k in range(RECORD_HORIZON + 50):
        assert late.step(k, [1.0 * k], float(k)) == []
    assert len(late._steps) == RECORD_HORIZON


def test_records_decide_in_stamp_order_and_a_reset_starts_over():
    late = LateAnswers()
    assert late.step(10, [1.0], 0.1) == []  # undecided
    assert late.record(10, [1.0]) == []  # its own answer: on time
    assert late.step(11, [1.0], 0.2) == []  # 10's answer held: undecided until...
    assert late.record(12, [2.0]) == [0.2]  # ...a later state's record: 11 unanswered
    assert late.record(11, [9.0]) == []  # out of order (older than 12): not used
    assert late.step(12, [3.0], 0.3) == [0.3]  # 12's record holds another torque
    late.reset()
    assert late.step(0, [4.0], 0.4) == []
    assert late.record(0, [4.0]) == []


def test_a_record_without_the_arms_joints_is_not_used(loop):
    """A torques record of other joints (another controller's) decides nothing, and a
    record with positions as well as efforts is read as the efforts' record."""
    other = cdr.JointStateWriter([f"tau.other{i}" for i in range(4)], counts=(0, 0, 4))
    loop.sim._on_torques(other.write(0, effort=np.ones(4)))
    assert loop.sim._late_answers._records == {}
    arm = loop.sim.arm_joints
    both = cdr.JointStateWriter(part_names(arm), counts=(16, 0, 16))
    for _ in range(2):  # the second one as the first: no view of the wrong values
        loop.sim._on_torques(both.write(0, position=np.full(16, 7.0), effort=np.arange(16.0)))
        np.testing.assert_array_equal(loop.sim._late_answers._records[0], np.arange(4.0))
