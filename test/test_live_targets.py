"""The trajectory and the live targets (ric_controller.targets.LiveTargets), alone: the
initial X against the forward kinematics done here with Pinocchio (and the crank's φ = π
of its default centre), a pending target taken at its stamp and not before, the lead bound
exact to the nanosecond, F_d as each task takes it, and a joint posture that changes the
named joints only; every refusal counted under its name."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pinocchio as pin
import pytest
from test_targets import build

from ric_controller.core_params import make_task
from ric_controller.targets import TARGET_MAX_LEAD_NS, LiveTargets
from ric_controller.trajectory import Hold, QuinticPath

MS = 1_000_000  # ns
QUAT = (0.0, 0.0, 0.0, 1.0)


class Counted(Counter):
    def add(self, kind, why):
        self[kind] += 1


def targets_for(**over):
    """A LiveTargets built here from a core's model and parameters (``over`` as in
    test_targets.build), with its own count of refusals."""
    core, errors = build(**over)
    assert not errors, errors
    p = core.params
    task = make_task(core.model, p)
    return LiveTargets(core.model, task, p, core.q0, "world", Counted()), core.model, p, core.q0


def ee_point(model, q):
    """The end-effector point (3,), world frame, by Pinocchio's forward kinematics."""
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, q)
    return data.oMf[model.model.getFrameId(model.ee_frame)].translation.copy()


def test_the_initial_x_of_each_task_is_the_initial_posture_s():
    t, model, p, q0 = targets_for(task="position")
    assert np.allclose(t.x_initial, ee_point(model, q0), atol=1e-12)
    assert isinstance(t.trajectory, Hold) and t.phi_initial is None
    t, model, p, q0 = targets_for(task="pose")
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, q0)
    R = data.oMf[model.model.getFrameId(model.ee_frame)].rotation
    assert np.allclose(t.x_initial[:3], ee_point(model, q0), atol=1e-12)
    assert np.allclose(pin.exp3(t.x_initial[3:]), R, atol=1e-12)


def test_the_crank_starts_at_phi_pi_of_its_default_centre():
    t, _, p, _ = targets_for(
        urdf_path="",
        ee_link="ee",
        initial_joint_angles_deg=[90.0, 30.0, -110.0, -40.0],
        task="polar",
        trajectory__kind="crank",
    )
    # the default centre is the initial point + (r, 0): the point is at angle π about it
    assert t.phi_initial == pytest.approx(math.pi, abs=1e-12)
    assert np.allclose(t.x_initial, [math.pi, p["crank.radius"]])
    assert t.trajectory.sample(0.0)[0] == pytest.approx(t.x_initial, abs=1e-12)


def test_a_pending_target_starts_its_move_at_its_stamp_and_not_before():
    t, model, p, q0 = targets_for(task="position")
    x0 = t.x_initial.copy()
    goal = x0 + [0.05, 0.0, 0.0]
    assert t.target_pose(p, "world", goal, QUAT, stamp_ns=50 * MS, now_ns=10 * MS)
    assert t.pending_target is not None and isinstance(t.trajectory, Hold)
    x, _, _ = t.sample(p, 50 * MS - 1)
    assert np.array_equal(x, x0) and t.pending_target is not None
    x, v, _ = t.sample(p, 50 * MS)
    assert t.pending_target is None and isinstance(t.trajectory, QuinticPath)
    assert t.trajectory.t0 == pytest.approx(0.05, abs=1e-15)
    assert np.allclose(x, x0, atol=1e-15) and np.allclose(v, 0.0, atol=1e-15)  # no jump
    T = t.trajectory.T
    assert np.allclose(t.trajectory.sample(0.05 + T)[0], goal, atol=1e-12)


def test_a_target_may_lead_the_last_state_by_the_bound_and_not_a_nanosecond_more():
    t, _, p, _ = targets_for(task="position")
    now = 3 * MS
    goal = t.x_initial + [0.02, 0.0, 0.0]
    assert t.target_pose(p, "world", goal, QUAT, now + TARGET_MAX_LEAD_NS, now)
    assert not t.target_pose(p, "world", goal, QUAT, now + TARGET_MAX_LEAD_NS + 1, now)
    assert t.rejected == {"target_pose_future_stamp": 1}
    assert t.pending_target[0] == now + TARGET_MAX_LEAD_NS  # the last good one kept


@pytest.mark.parametrize(
    "frame, position, quat, why",
    [
        ("elsewhere", None, QUAT, "target_pose_frame"),
        ("world", [math.nan, 0.0, 0.0], QUAT, "target_pose_non_finite"),
        ("world", None, (0.0, 0.0, 0.0, 1.01), "target_pose_quaternion"),
        ("world", [9.0, 0.0, 0.0], QUAT, "target_pose_reach"),
    ],
)
def test_a_bad_target_pose_is_refused_under_its_name_and_the_trajectory_kept(
    frame, position, quat, why
):
    t, _, p, _ = targets_for(task="pose")
    before = t.trajectory
    position = t.x_initial[:3] + 0.01 if position is None else position
    assert not t.target_pose(p, frame, position, quat, 0, 0)
    assert t.rejected == {why: 1} and t.trajectory is before and t.pending_target is None


def test_the_desired_wrench_is_a_wrench_for_the_pose_task_and_a_force_for_the_others():
    w = ([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    for task, want in (("pose", [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]), ("position", [1.0, 2.0, 3.0])):
        t, model, p, _ = targets_for(task=task)
        assert t.desired_wrench() is None
        assert t.target_wrench(model.root_link, *w)  # the root link is a frame it takes
        assert np.array_equal(t.desired_wrench(), want)
        assert t.target_wrench("world", [0.0] * 3, [0.0] * 3) and t.desired_wrench() is None
        assert not t.target_wrench("world", [math.inf, 0, 0], [0, 0, 0])
        assert t.rejected == {"target_wrench_non_finite": 1}


def test_a_joint_posture_changes_the_named_joints_only_and_a_bad_one_none():
    t, model, _, q0 = targets_for(task="position")
    names = list(model.joint_names)
    q_d = q0.copy()
    new = t.joint_posture([names[3], names[1]], [0.4, -0.2], q_d)
    want = q0.copy()
    want[3], want[1] = 0.4, -0.2
    assert np.array_equal(new, want) and np.array_equal(q_d, q0)  # the given one untouched
    assert t.joint_posture([names[1], names[1]], [0.1, 0.1], q_d) is None
    assert t.joint_posture([names[1]], [0.1, 0.2], q_d) is None
    far = float(model.upper_limits[2]) + 0.1
    assert t.joint_posture([names[2]], [far], q_d) is None
    assert t.rejected == {
        "joint_posture_names": 1,
        "joint_posture_length": 1,
        "joint_posture_limit": 1,
    }


def test_a_held_target_has_no_turn_to_start():
    t, _, p, _ = targets_for(task="position")
    with pytest.raises(ValueError, match="no turn to start"):
        t.start_turn(p, 0)
