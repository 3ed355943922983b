"""The controller's targets on plain values (ControllerCore, no ROS): trajectory.kind
circle | hold, a move to a target pose (quintic, from the current X_d without a jump,
within the speed limits), a desired contact wrench fed forward, a joint posture by name,
and every bad target refused, counted and the last good one kept."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pinocchio as pin
import pytest
from helpers import IIWA_EE

from ric_controller.core import ControllerCore, check_params, computed_defaults
from ric_controller.law import ControlState, compute_torque
from ric_controller.node_params import controller_params, model_from_params, shared_params
from ric_controller.pose_task import orientation_error
from ric_controller.trajectory import CircleTrajectory

Q0_DEG = [0.0, 40.0, 0.0, -80.0, 0.0, 50.0, 0.0]
STEP_NS = 1_000_000


class Counted(Counter):
    def add(self, kind, why):
        self[kind] += 1
        self.last = why


def build(**over):
    """A ControllerCore for the iiwa as the node builds it (defaults, computed defaults,
    checked), ``over`` overriding parameters (``__`` for ``.``); (core, errors)."""
    over = {k.replace("__", "."): v for k, v in over.items()}
    base = {
        "urdf_path": "pybullet_data/kuka_iiwa/model.urdf",
        "ee_link": IIWA_EE,
        "initial_joint_angles_deg": Q0_DEG,
        "task": "pose",
        "trajectory.kind": "hold",
    }
    base.update(over)
    p = {
        s.name: (list(s.default) if isinstance(s.default, list) else s.default)
        for s in shared_params()
    }
    p.update({k: v for k, v in base.items() if k in p})
    model = model_from_params(p)
    specs = {s.name: s for s in controller_params(model.m)}
    params = {
        s.name: (list(s.default) if isinstance(s.default, list) else s.default)
        for s in specs.values()
    }
    params.update({k: v for k, v in base.items() if k in params})
    params.update(p)
    for name, value in computed_defaults(model, params).items():
        params[name] = params[name] or [float(v) for v in value]
    errors = check_params(specs, params)
    if errors:
        return None, errors
    return ControllerCore(model, params, "world", None, Counted()), []


def core_for(**over) -> ControllerCore:
    core, errors = build(**over)
    assert not errors, errors
    return core


def run(core, t_s):
    """One step at ``t_s`` at the initial posture, at rest, no force."""
    core.add_wrench(round(t_s * 1e9), "world", np.zeros(3))
    out = core.step(round(t_s * 1e9), core.q0, np.zeros(core.model.m))
    assert out is not None
    return out


def initial_pose(core):
    t = core.model.evaluate(core.q0, np.zeros(core.model.m))
    return t.p, t.R


# -- trajectories ------------------------------------------------------------------------
def test_hold_keeps_the_initial_pose_at_rest():
    core = core_for()
    p0, R0 = initial_pose(core)
    out = run(core, 1.0)
    np.testing.assert_allclose(out.target.x_d[:3], p0, atol=1e-15)
    np.testing.assert_allclose(pin.exp3(out.target.x_d[3:]), R0, atol=1e-12)
    np.testing.assert_array_equal(out.target.dx_d, np.zeros(6))
    np.testing.assert_allclose(out.parts.dx, 0.0, atol=1e-12)  # at the target: no error


def test_the_circle_starts_at_rest_at_the_initial_point_and_turns_about_its_centre():
    offset, normal = [0.0, 0.1, 0.0], [1.0, 0.0, 0.0]
    core = core_for(
        trajectory__kind="circle",
        circle__centre_offset=offset,
        circle__normal=normal,
        trajectory__t_f=4.0,
        trajectory__turns=1.0,
    )
    p0, R0 = initial_pose(core)
    c = core.trajectory
    assert isinstance(c, CircleTrajectory)
    np.testing.assert_allclose(c.centre, p0 + offset)
    x, v, a = c.sample(0.0)
    np.testing.assert_allclose(x[:3], p0, atol=1e-15)
    np.testing.assert_array_equal(np.concatenate((v, a)), np.zeros(12))
    np.testing.assert_allclose(c.sample(4.0)[0][:3], p0, atol=1e-12)  # one turn
    np.testing.assert_allclose(c.sample(2.0)[0][:3], p0 + 2 * np.array(offset), atol=1e-12)
    h = 1e-6
    for t in np.linspace(0.1, 3.9, 9):
        x, v, a = c.sample(t)
        assert np.linalg.norm(x[:3] - c.centre) == pytest.approx(0.1, abs=1e-12)
        assert abs(np.dot(x[:3] - p0, normal)) < 1e-12  # in the plane
        np.testing.assert_allclose(pin.exp3(x[3:]), R0, atol=1e-12)  # orientation held
        np.testing.assert_allclose(
            v, (c.sample(t + h)[0] - c.sample(t - h)[0]) / (2 * h), atol=1e-7
        )
        np.testing.assert_allclose(
            a, (c.sample(t + h)[1] - c.sample(t - h)[1]) / (2 * h), atol=1e-6
        )
    # counter-clockwise about the normal: at the start it moves along n × (p0 − c)
    v = c.sample(0.5)[1][:3]
    assert np.dot(v, np.cross(normal, p0 - c.centre)) > 0


def test_start_turn_restarts_the_circle_from_its_point_and_refuses_a_hold():
    core = core_for(trajectory__kind="circle", trajectory__t_f=1.0, trajectory__turns=0.25)
    centre = core.trajectory.centre
    run(core, 2.0)  # a quarter turn done
    x_end = core.trajectory.sample(2.0)[0]
    core.start_turn()
    c = core.trajectory
    np.testing.assert_array_equal(c.centre, centre)
    np.testing.assert_allclose(c.sample(2.0)[0], x_end, atol=1e-15)
    # the second quarter: a half turn from the start in all, opposite the start point
    np.testing.assert_allclose(c.sample(3.0)[0][:3], 2 * centre - core.x_initial[:3], atol=1e-12)
    with pytest.raises(ValueError, match="no turn"):
        core_for().start_turn()


@pytest.mark.parametrize(
    "over, name",
    [
        (dict(trajectory__kind="crank"), "trajectory.kind"),
        (dict(task="polar", trajectory__kind="hold"), "trajectory.kind"),
        (dict(M_e=[1.0, 1.0, 1.0]), "M_e"),
        (dict(task="position", K_e=[1.0] * 6), "K_e"),
        (
            dict(trajectory__kind="circle", circle__centre_offset=[0.1, 0.1, 0.0]),
            "circle.centre_offset",
        ),
        (dict(trajectory__kind="circle", circle__normal=[0.0, 0.0, 0.0]), "circle.normal"),
    ],
)
def test_parameters_that_do_not_fit_the_task_are_refused_naming_them(over, name):
    core, errors = build(**over)
    assert core is None and errors[0][0] == name, errors


def test_the_task_gains_default_per_task():
    for task, l in (("position", 3), ("pose", 6)):
        core = core_for(task=task)
        assert core.gains.l == l and core.task.dim == l
    core = core_for(task="position")
    np.testing.assert_array_equal(np.diag(core.gains.K_e), [800.0] * 3)


# -- a move to a target pose ---------------------------------------------------------------
def _pose_goal(core, dp, rot):
    p0, R0 = initial_pose(core)
    R1 = pin.exp3(np.asarray(rot, float)) @ R0
    q = pin.Quaternion(R1)
    return p0 + dp, R1, (q.x, q.y, q.z, q.w)


@pytest.mark.parametrize(
    "dp, rot, linear, angular",
    [
        ([0.1, -0.05, 0.08], [0.0, 0.4, 0.3], 0.1, 0.5),  # the linear limit sets the duration
        ([0.01, 0.0, 0.0], [0.0, 1.2, 0.0], 0.25, 0.3),  # the angular one does
    ],
)
def test_a_target_pose_is_reached_along_a_quintic_within_the_speed_limits(dp, rot, linear, angular):
    core = core_for(
        target__duration_s=0.5, target__max_linear_speed=linear, target__max_angular_speed=angular
    )
    run(core, 0.0)
    p1, R1, quat = _pose_goal(core, dp, rot)
    assert core.target_pose("world", p1, quat)
    move = core.trajectory
    # a slow limit makes the move longer than target.duration_s (a rest-to-rest quintic
    # peaks at 15/8 of its mean speed)
    slowest = max(np.linalg.norm(dp) / linear, np.linalg.norm(rot) / angular)
    assert move.T >= 1.875 * slowest * (1 - 1e-9) > 0.5
    speeds, turns = [], []
    for t in np.linspace(0.0, move.T, 301):
        _, v, _ = move.sample(t)
        speeds.append(np.linalg.norm(v[:3]))
        turns.append(np.linalg.norm(v[3:]))
    assert max(speeds) <= linear * (1 + 1e-6) and max(turns) <= angular * (1 + 1e-6)
    x, v, a = move.sample(move.T + 0.1)
    np.testing.assert_allclose(x[:3], p1, atol=1e-12)
    np.testing.assert_allclose(orientation_error(pin.exp3(x[3:]), R1), 0.0, atol=1e-9)
    np.testing.assert_array_equal(np.concatenate((v, a)), np.zeros(12))


def test_a_new_target_during_a_move_starts_from_the_current_target_without_a_jump():
    core = core_for(target__duration_s=1.0)
    run(core, 0.0)
    _, _, quat = _pose_goal(core, [0.05, 0.05, 0.0], [0.3, 0.0, 0.0])
    assert core.target_pose("world", initial_pose(core)[0] + [0.05, 0.05, 0.0], quat)
    run(core, 0.4)
    before = core.trajectory.sample(0.4)
    _, _, quat = _pose_goal(core, [-0.05, 0.0, 0.05], [0.0, -0.3, 0.2])
    assert core.target_pose("world", initial_pose(core)[0] + [-0.05, 0.0, 0.05], quat)
    after = core.trajectory.sample(0.4)
    # the same X_d (the orientation as a rotation), Ẋ_d and Ẍ_d where the new move starts
    np.testing.assert_allclose(after[0][:3], before[0][:3], atol=1e-12)
    np.testing.assert_allclose(
        orientation_error(pin.exp3(after[0][3:]), pin.exp3(before[0][3:])), 0.0, atol=1e-12
    )
    np.testing.assert_allclose(after[1], before[1], atol=1e-9)
    np.testing.assert_allclose(after[2], before[2], atol=1e-5)  # ω̇ by a central difference
    assert np.linalg.norm(before[1]) > 0.01  # it was moving


def test_a_target_stamped_ahead_starts_from_where_the_circle_is_at_its_stamp():
    """Taken while X_d draws a circle, a target stamped at 1 s leaves the circle there
    (X_d, Ẋ_d, Ẍ_d continuous), not where the circle was when the target came."""
    core = core_for(
        trajectory__kind="circle",
        circle__centre_offset=[0.0, 0.05, 0.0],
        circle__normal=[1.0, 0.0, 0.0],
        trajectory__t_f=4.0,
    )
    circle = core.trajectory
    run(core, 0.1)
    _, _, quat = _pose_goal(core, [0.05, 0.0, 0.0], [0.0, 0.0, 0.0])
    at = 1000 * STEP_NS
    assert core.target_pose("world", initial_pose(core)[0] + [0.05, 0.0, 0.0], quat, stamp_ns=at)
    for t in (k * STEP_NS * 1e-9 for k in range(101, 1000)):  # the circle, untouched
        np.testing.assert_array_equal(run(core, t).target.x_d, circle.sample(t)[0])
    t = at * 1e-9
    x, v, a = (run(core, t).target.x_d, *core.trajectory.sample(t)[1:])
    assert core.trajectory.t0 == t
    for got, want in zip((x, v, a), circle.sample(t)):
        np.testing.assert_allclose(got, want, atol=1e-9)
    assert np.linalg.norm(v) > 0.05  # the circle was moving there
    assert not core.rejected


def test_a_reset_drops_a_pending_target():
    core = core_for()
    x0 = run(core, 0.1).target.x_d
    assert core.target_pose(
        "world",
        initial_pose(core)[0] + [0.05, 0.0, 0.0],
        _pose_goal(core, [0.05, 0.0, 0.0], [0.0, 0.0, 0.0])[2],
        stamp_ns=200 * STEP_NS,
    )
    core.restart(0)
    for t in (0.0, 0.2, 0.3):
        np.testing.assert_array_equal(run(core, t).target.x_d, x0)


def test_the_position_task_moves_its_point_and_ignores_the_orientation():
    core = core_for(task="position")
    run(core, 0.0)
    p1 = initial_pose(core)[0] + [0.0, 0.1, -0.05]
    assert core.target_pose("world", p1, (0.0, 0.0, 0.0, 1.0))
    x, v, a = core.trajectory.sample(100.0)
    np.testing.assert_allclose(x, p1, atol=1e-12)
    assert x.shape == (3,)


@pytest.mark.parametrize(
    "frame, position, quat, why",
    [
        ("world", (math.nan, 0.0, 0.5), (0, 0, 0, 1), "non_finite"),
        ("world", (0.3, 0.0, 0.5), (0, 0, math.inf, 1), "non_finite"),
        ("tool0", (0.3, 0.0, 0.5), (0, 0, 0, 1), "frame"),
        ("world", (0.3, 0.0, 0.5), (0, 0, 0, 0.5), "quaternion"),
        ("world", (0.3, 0.0, 0.5), (0, 0, 0, 0), "quaternion"),
        ("world", (1.0, 0.8, 0.5), (0, 0, 0, 1), "reach"),
    ],
)
def test_a_bad_target_pose_is_refused_counted_and_the_last_good_one_kept(
    frame, position, quat, why
):
    core = core_for()
    run(core, 0.0)
    assert core.target_pose("lbr_iiwa_link_0", (0.3, 0.0, 0.5), (0, 0, 0, 1))  # root link
    good = core.trajectory
    assert not core.target_pose(frame, position, quat)
    assert core.rejected == {f"target_pose_{why}": 1}
    assert core.trajectory is good


def test_the_polar_task_refuses_a_target_pose():
    core = core_for(
        urdf_path="",
        ee_link="ee",
        initial_joint_angles_deg=[90.0, 30.0, -110.0, -40.0],
        task="polar",
        trajectory__kind="crank",
    )
    assert not core.target_pose("world", (0.3, 0.0, 0.0), (0, 0, 0, 1))
    assert core.rejected == {"target_pose_task": 1}


# -- desired wrench, joint posture ---------------------------------------------------------
@pytest.mark.parametrize("task", ["position", "pose"])
def test_the_impedance_answers_the_measured_force_less_the_desired_one(task):
    measured, desired = np.array([2.0, -1.0, 5.0]), np.array([0.0, 0.0, 8.0])
    torque = np.array([0.1, 0.0, -0.2])
    a = core_for(task=task, force_filter_tau_s=0.0)
    assert a.target_wrench("world", desired, torque)
    a.add_wrench(0, "world", measured)
    sa = a.step(0, a.q0, np.zeros(7))
    error = np.concatenate((measured - desired, -torque))[: a.task.dim]
    np.testing.assert_allclose(sa.parts.f_task, error, atol=1e-15)
    # τ = τ(F_ext − F_d) + Jᵀ F_d: the measured contact force is still cancelled on the arm
    t = a.model.evaluate(a.q0, np.zeros(7))
    J = np.vstack((t.J, t.J_w))[: a.task.dim]
    fd = np.concatenate((desired, torque))[: a.task.dim]
    plain = compute_torque(
        ControlState(a.q0, np.zeros(7), error), sa.target, a.gains, a.model, a.task
    )
    np.testing.assert_allclose(sa.parts.tau, plain.tau + J.T @ fd, atol=1e-9)
    np.testing.assert_array_equal(sa.force, measured)  # /ric_controller/force: measured
    assert a.target_wrench("world", np.zeros(3), np.zeros(3)) and a.f_desired is None
    assert not a.target_wrench("world", (math.nan, 0, 0), np.zeros(3))
    assert not a.target_wrench("tool0", (1.0, 0, 0), np.zeros(3))
    assert a.rejected == {"target_wrench_non_finite": 1, "target_wrench_frame": 1}


def test_a_joint_posture_by_name_is_blended_in():
    core = core_for(gain_blend_tau_s=0.05)
    run(core, 0.0)
    q_d0 = core.q_d.copy()
    assert core.joint_posture(["lbr_iiwa_joint_3", "lbr_iiwa_joint_1"], [0.4, -0.2])
    want = q_d0.copy()
    want[[2, 0]] = [0.4, -0.2]
    np.testing.assert_array_equal(core.q_d, want)
    out = run(core, 0.0)  # no time yet: still the old posture
    np.testing.assert_allclose(out.target.q_d, q_d0, atol=1e-15)
    out = run(core, 0.05)  # one time constant: 63 % of the way
    np.testing.assert_allclose(
        out.target.q_d, q_d0 + (1 - math.exp(-1)) * (want - q_d0), atol=1e-12
    )
    np.testing.assert_allclose(run(core, 2.0).target.q_d, want, atol=1e-15)
    # a later gain change does not undo it
    core.apply(core.prepare({**core.params, "K_j_des": [10.0] * 7}, {"K_j_des"}))
    np.testing.assert_array_equal(core.q_d, want)


@pytest.mark.parametrize(
    "names, positions, why",
    [
        (["elbow"], [0.1], "names"),
        (["lbr_iiwa_joint_1", "lbr_iiwa_joint_1"], [0.1, 0.2], "names"),
        ([], [], "names"),
        (["lbr_iiwa_joint_1"], [0.1, 0.2], "length"),
        (["lbr_iiwa_joint_1"], [math.nan], "non_finite"),
        (["lbr_iiwa_joint_2"], [3.0], "limit"),
    ],
)
def test_a_bad_joint_posture_is_refused_and_the_last_good_one_kept(names, positions, why):
    core = core_for()
    assert core.joint_posture(["lbr_iiwa_joint_4"], [-1.0])
    good = core.q_d.copy()
    assert not core.joint_posture(names, positions)
    assert core.rejected == {f"joint_posture_{why}": 1}
    np.testing.assert_array_equal(core.q_d, good)


# -- closed loop against Pinocchio's forward dynamics ------------------------------------
def _settle_under(core, push, steps=1500, dt=1e-3):
    """Lockstep the core against the model's own forward dynamics (aba) while the
    environment pushes the end-effector with ``push`` (3,) [N], world frame; the sensor
    reads F_ext = −push (the force the end-effector exerts on the environment, what a
    massless tool's sensor reports). The last step's output."""
    m, pm = core.model, core.model.model
    data = pm.createData()
    fid = pm.getFrameId(m.ee_frame)
    jid = pm.frames[fid].parentJoint
    q, dq = core.q0.copy(), np.zeros(m.m)
    for k in range(steps):
        ns = k * round(dt * 1e9)
        core.add_wrench(ns, "world", -np.asarray(push, float))
        out = core.step(ns, q, dq)
        pin.forwardKinematics(pm, data, q, dq)
        p = pin.updateFramePlacement(pm, data, fid).translation
        fext = [pin.Force.Zero() for _ in range(pm.njoints)]
        fext[jid] = data.oMi[jid].actInv(pin.Force(np.asarray(push, float), np.cross(p, push)))
        ddq = pin.aba(pm, data, q, dq, out.tau - m.friction * dq, fext)
        dq = dq + dt * ddq
        q = q + dt * dq
    return out, dq


@pytest.mark.parametrize("task", ["position", "pose"])
def test_pushed_the_end_effector_settles_where_the_target_stiffness_puts_it(task):
    """At rest M_e dẌ + B_e dẊ + K_e dX = −F_ext leaves dX = −K_e⁻¹ F_ext (consistent
    mode: the law's closed loop is the target impedance); with F_d = F_ext fed forward
    the same push leaves no deflection."""
    push = np.array([5.0, -3.0, 8.0])
    # joint damping an explicit 1 kHz integration of the iiwa's light wrist (link 7: a
    # few 1e-3 kg m² about its axis, in the position task's null space) keeps stable
    gains = dict(
        task=task,
        mode="consistent",
        friction=0.5,
        M_j_des=[0.0] * 7,
        B_j_des=[5.0] * 4 + [1.0, 1.0, 0.2],
        K_j_des=[50.0] * 7,
    )
    out, dq = _settle_under(core_for(**gains), push)
    assert np.abs(dq).max() < 1e-4  # at rest
    np.testing.assert_allclose(out.parts.dx[:3], push / 800.0, rtol=1e-4, atol=1e-7)
    if task == "pose":  # a force at the end-effector point turns nothing
        np.testing.assert_allclose(out.parts.dx[3:], 0.0, atol=1e-6)
    core = core_for(**gains)
    assert core.target_wrench("world", -push, np.zeros(3))
    out, _ = _settle_under(core, push)
    # none of the 10 mm deflection left, to the 1e-4 the deflection itself was checked to
    np.testing.assert_allclose(out.parts.dx, 0.0, atol=1e-4 * np.abs(push / 800.0).max())
