"""The controller's model from the robot (URDF text, ee_link, reduced to the controlled
joints, gravity compensation) and its tasks behind one interface, against independent
computations: pybullet's M and h, finite differences of the end-effector's pose, and
Pinocchio's own forward dynamics (aba) under the law's torque and an external wrench."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet_data
import pytest
from helpers import IIWA_EE, IIWA_URDF, BulletArm, iiwa_pose_gains
from oracles import rotation_vector

from ric_bringup.paths import PLANAR_URDF
from ric_controller.law import MODES, ControlState, Gains, Target, compute_torque
from ric_controller.model import RobotModel
from ric_controller.node_params import model_from_params, shared_params
from ric_controller.pose_task import PoseTask, orientation_error
from ric_controller.task import CartesianTask, PolarTask
from ric_msgs_py.params import ParameterConfigError
from ric_msgs_py.robot import robot_text

RNG = np.random.default_rng(16)
PANDA_URDF = pybullet_data.getDataPath() + "/franka_panda/panda.urdf"
PANDA_ARM = tuple(f"panda_joint{i}" for i in range(1, 8))
Q_IIWA = np.array([0.1, 0.6, -0.2, -1.2, 0.3, 0.8, 0.1])


def params(**over):
    p = {
        s.name: (list(s.default) if isinstance(s.default, list) else s.default)
        for s in shared_params()
    }
    p.update({k.replace("__", "."): v for k, v in over.items()})
    return p


@pytest.fixture(scope="module")
def iiwa():
    return RobotModel(IIWA_URDF, IIWA_EE, friction=0.5)


# -- the model from the robot ---------------------------------------------------------
def test_the_model_from_the_urdf_text_is_the_model_from_its_file():
    from_file = RobotModel(str(PLANAR_URDF), "ee")
    from_text = RobotModel(PLANAR_URDF.read_text(), "ee")
    assert from_text.urdf_path == "" and from_text.urdf_text == PLANAR_URDF.read_text()
    q, dq = RNG.uniform(-2, 2, 4), RNG.uniform(-2, 2, 4)
    a, b = from_file.evaluate(q, dq), from_text.evaluate(q, dq)
    for name in ("M", "Minv", "h", "p", "J", "dJ_dq", "R", "J_w", "dJ_w_dq"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_the_panda_model_is_reduced_to_its_arm_with_the_fingers_held_at_zero():
    """The 7-joint model against pybullet's full Panda (9 joints) with the fingers at 0
    (their lower limit, 0 clipped into [0, 0.04]) and at rest: the arm block of M and the
    arm's h; the effort limits from the URDF."""
    model = RobotModel(PANDA_URDF, "panda_hand", friction=0.0, controlled_joints=PANDA_ARM)
    assert model.m == 7 and model.joint_names == PANDA_ARM
    np.testing.assert_array_equal(model.effort_limits, [87.0] * 4 + [12.0] * 3)
    arm = BulletArm(PANDA_URDF)
    try:
        assert len(arm.joints) == 9
        for _ in range(5):
            q, dq = RNG.uniform(-1.5, 1.5, 7), RNG.uniform(-2, 2, 7)
            t = model.evaluate(q, dq)
            q9, dq9 = np.concatenate((q, [0.0, 0.0])), np.concatenate((dq, [0.0, 0.0]))
            np.testing.assert_allclose(t.M, arm.mass_matrix(q9)[:7, :7], atol=1e-8, rtol=0)
            np.testing.assert_allclose(
                t.h, arm.inverse_dynamics(q9, dq9, np.zeros(9))[:7], atol=1e-8, rtol=0
            )
    finally:
        arm.close()


def test_the_iiwa_with_a_probe_matches_pybullet_loading_the_same_text(tmp_path):
    """The model from robot_text (the probe's link added behind link 7) against pybullet
    loading that very text: M and h, the probe's mass included."""
    p = params(
        urdf_path="pybullet_data/kuka_iiwa/model.urdf",
        ee_link="ric_probe",
        probe__parent_link=IIWA_EE,
        probe__mass=0.8,
        friction=0.0,
        initial_joint_angles_deg=[0.0] * 7,
    )
    model = model_from_params(p)
    path = tmp_path / "iiwa_probe.urdf"
    path.write_text(robot_text(p))
    arm = BulletArm(str(path))
    bare = RobotModel(IIWA_URDF, IIWA_EE, friction=0.0)
    try:
        for _ in range(5):
            q, dq = RNG.uniform(-2, 2, 7), RNG.uniform(-2, 2, 7)
            t = model.evaluate(q, dq)
            np.testing.assert_allclose(t.M, arm.mass_matrix(q), atol=1e-8, rtol=0)
            np.testing.assert_allclose(
                t.h, arm.inverse_dynamics(q, dq, np.zeros(7)), atol=1e-8, rtol=0
            )
        assert np.abs(t.M - bare.evaluate(q, dq).M).max() > 1e-3  # the probe weighs
    finally:
        arm.close()


def test_a_held_joint_is_locked_at_zero_clipped_into_its_limits():
    # the planar arm with joint4 limited to [0.2, 1.0]: held, it is locked at 0.2
    text = PLANAR_URDF.read_text()
    start = text.index('<joint name="joint4"')
    end = text.index("</joint>", start)
    joint4 = text[start:end]
    limited = (
        joint4.replace('lower="', 'lower_="')
        .replace('upper="', 'upper_="')
        .replace("<limit ", '<limit lower="0.2" upper="1.0" ')
    )
    text = text[:start] + limited + text[end:]
    full = RobotModel(text, "ee", friction=0.0)
    held = RobotModel(text, "ee", friction=0.0, controlled_joints=("joint1", "joint2", "joint3"))
    q = RNG.uniform(-1, 1, 3)
    np.testing.assert_allclose(held.ee_position(q), full.ee_position(np.append(q, 0.2)), atol=1e-12)
    with pytest.raises(ValueError, match="URDF's order"):
        RobotModel(text, "ee", controlled_joints=("joint2", "joint1"))


def test_gravity_compensation_false_leaves_gravity_out_of_h():
    iiwa = dict(
        urdf_path="pybullet_data/kuka_iiwa/model.urdf",
        ee_link=IIWA_EE,
        friction=0.0,
        initial_joint_angles_deg=[0.0] * 7,
    )
    on = model_from_params(params(**iiwa))
    off = model_from_params(params(**iiwa, gravity_compensation=False))
    q, dq = Q_IIWA, RNG.uniform(-1, 1, 7)
    g = on.evaluate(q, np.zeros(7)).h
    assert np.abs(g).max() > 1.0  # the iiwa's gravity torque is no small thing
    np.testing.assert_allclose(off.evaluate(q, np.zeros(7)).h, 0.0, atol=1e-12)
    np.testing.assert_allclose(off.evaluate(q, dq).h, on.evaluate(q, dq).h - g, atol=1e-9)


def test_model_from_params_takes_the_probe_and_the_ee_link_of_the_robot_text():
    p = params(
        urdf_path="pybullet_data/kuka_iiwa/model.urdf",
        ee_link="ric_probe",
        probe__parent_link=IIWA_EE,
        probe__offset=[0.0, 0.0, 0.1],
        initial_joint_angles_deg=[0.0] * 7,
    )
    model = model_from_params(p)
    assert model.urdf_text == robot_text(p) and model.ee_frame == "ric_probe"
    R, p7 = model.link_placement(Q_IIWA, IIWA_EE)
    np.testing.assert_allclose(model.ee_position(Q_IIWA), p7 + R @ [0.0, 0.0, 0.1], atol=1e-12)


@pytest.mark.parametrize(
    "over, name",
    [
        (dict(initial_joint_angles_deg=[0.0] * 6), "initial_joint_angles_deg"),
        (dict(ee_link="tool0"), "ee_link"),
        (dict(controlled_joints=["lbr_iiwa_joint_1", "elbow"]), "controlled_joints"),
        (dict(controlled_joints=["lbr_iiwa_joint_2", "lbr_iiwa_joint_1"]), "controlled_joints"),
        (dict(urdf_path="pybullet_data/no_such.urdf"), "urdf_path"),
    ],
)
def test_model_from_params_refuses_naming_the_parameter(over, name):
    p = params(
        **{
            "urdf_path": "pybullet_data/kuka_iiwa/model.urdf",
            "ee_link": IIWA_EE,
            "initial_joint_angles_deg": [0.0] * 7,
            **over,
        }
    )
    with pytest.raises(ParameterConfigError) as exc:
        model_from_params(p)
    assert exc.value.name == name, str(exc.value)


def test_the_reach_radius_bounds_every_end_effector_position(iiwa):
    centre, radius = iiwa.base_point(), iiwa.chain_length()
    far = max(
        np.linalg.norm(iiwa.ee_position(RNG.uniform(-2.9, 2.9, 7)) - centre) for _ in range(300)
    )
    assert far <= radius
    # stretched straight up it is reached (the iiwa's joints lie on one line at q = 0)
    assert np.linalg.norm(iiwa.ee_position(np.zeros(7)) - centre) == pytest.approx(radius)


# -- one interface for every task -----------------------------------------------------
def test_the_polar_tasks_terms_are_its_evaluate_bit_for_bit():
    model = RobotModel(PLANAR_URDF)
    task = PolarTask((0.3, 0.4))
    q, dq = np.deg2rad([90.0, 30.0, -110.0, -40.0]), RNG.uniform(-1, 1, 4)
    t = model.evaluate(q, dq)
    f = np.array([1.0, -2.0, 0.0])
    for x_d, x_prev, ref in (
        ((3.0, 0.1), None, (3.0, 0.1)),
        ((3.0, 0.1), (-3.0, 0.1), (-3.0, 0.1)),
    ):
        a = task.terms(t, dq, np.array(x_d), None if x_prev is None else np.array(x_prev), f)
        b = task.evaluate(t.p, t.J, t.dJ_dq, dq, reference=np.array(ref), f_world=f)
        for name in ("x", "xdot", "J", "dJ_dq", "f"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("task", [CartesianTask(3), PoseTask()], ids=["position", "pose"])
def test_task_jacobian_and_drift_against_finite_differences_of_the_pose(iiwa, task):
    """Ẋ = J dq and J̇ dq against central differences along q(t) = q + t dq of the
    end-effector's position and orientation (ω from R(t) R(−t)ᵀ = exp(2 ε ω))."""
    eps = 1e-6
    for _ in range(5):
        q, dq = Q_IIWA + RNG.uniform(-0.4, 0.4, 7), RNG.uniform(-1, 1, 7)
        tt = task.terms(iiwa.evaluate(q, dq), dq)
        plus, minus = iiwa.evaluate(q + eps * dq, dq), iiwa.evaluate(q - eps * dq, dq)
        v = (plus.p - minus.p) / (2 * eps)
        w = pin.log3(plus.R @ minus.R.T) / (2 * eps)
        rate = np.concatenate((v, w))[: task.dim]
        np.testing.assert_allclose(tt.xdot, rate, atol=1e-7)
        np.testing.assert_allclose(tt.J @ dq, rate, atol=1e-7)
        # drift: d/dt (J(q(t)) dq) at fixed dq
        Jp = task.terms(plus, dq).J @ dq
        Jm = task.terms(minus, dq).J @ dq
        np.testing.assert_allclose(tt.dJ_dq, (Jp - Jm) / (2 * eps), atol=1e-6)


def test_the_orientation_error_changes_at_the_angular_velocity_near_the_target(iiwa):
    """For R_d fixed and small e, ė = ω (the task's rotational rate) to first order in e:
    e(t) by finite differences along the motion."""
    task, eps = PoseTask(), 1e-6
    q, dq = Q_IIWA, RNG.uniform(-1, 1, 7)
    t0 = iiwa.evaluate(q, dq)
    R_d = pin.exp3(np.array([1e-4, -2e-4, 1e-4])) @ t0.R
    x_d = np.concatenate((t0.p, rotation_vector(R_d)))
    e_dot = (
        orientation_error(iiwa.evaluate(q + eps * dq, dq).R, R_d)
        - orientation_error(iiwa.evaluate(q - eps * dq, dq).R, R_d)
    ) / (2 * eps)
    tt = task.terms(t0, dq, x_d)
    np.testing.assert_allclose(tt.xdot[3:], e_dot, atol=1e-3 * np.abs(e_dot).max())
    np.testing.assert_allclose(
        tt.x - x_d, np.concatenate((np.zeros(3), orientation_error(t0.R, R_d))), atol=1e-15
    )


def pose_gains(mode):
    return iiwa_pose_gains(
        mode,
        M_e=[2.0, 2.5, 3.0, 0.05, 0.06, 0.04],
        B_e=[80.0, 60.0, 70.0, 2.0, 2.5, 1.5],
        K_e=[800.0, 600.0, 900.0, 30.0, 25.0, 35.0],
    )


def _aba_under(model: RobotModel, q, dq, tau, wrench):
    """ddq of Pinocchio's own forward dynamics (aba) under the joint torque ``tau`` and
    −``wrench`` (the environment's reaction to F_ext) at the end-effector point, world axes;
    friction as the model's h has it. Then the end-effector's (a, ω̇), (v, ω), (p, R)."""
    pm, data = model.model, model.model.createData()
    fid = model.model.getFrameId(model.ee_frame)
    pin.forwardKinematics(pm, data, q, dq)
    frame = pin.updateFramePlacement(pm, data, fid)
    jid = pm.frames[fid].parentJoint
    # the wrench on the arm, (−F, −τ) at p, as a spatial force about the world origin,
    # then in the parent joint's frame as aba takes it
    f, tq = -np.asarray(wrench[:3]), -np.asarray(wrench[3:])
    at_origin = pin.Force(f, tq + np.cross(frame.translation, f))
    fext = [pin.Force.Zero() for _ in range(pm.njoints)]
    fext[jid] = data.oMi[jid].actInv(at_origin)
    ddq = pin.aba(pm, data, q, dq, tau - model.friction * dq, fext)
    pin.forwardKinematics(pm, data, q, dq, ddq)
    frame = pin.updateFramePlacement(pm, data, fid)
    lwa = pin.LOCAL_WORLD_ALIGNED
    acc = pin.getFrameClassicalAcceleration(pm, data, fid, lwa)
    vel = pin.getFrameVelocity(pm, data, fid, lwa)
    return (
        ddq,
        np.concatenate((acc.linear, acc.angular)),
        np.concatenate((vel.linear, vel.angular)),
        frame.translation.copy(),
        frame.rotation.copy(),
    )


@pytest.mark.parametrize("mode", MODES)
def test_closed_loop_of_the_pose_task_by_pinocchios_forward_dynamics(iiwa, mode):
    """M_e dẌ + B_e dẊ + K_e dX = −F_ext + M_e J M⁻¹ τ_joint, with ddq from aba under the
    law's τ and the wrench, and X, Ẋ, Ẍ of the end-effector from Pinocchio's kinematics,
    dX = (p − p_d, log(R R_dᵀ)): the leak vanishes but for ``ric``."""
    task, g = PoseTask(), pose_gains(mode)
    leaks = []
    for _ in range(8):
        q, dq = Q_IIWA + RNG.uniform(-0.3, 0.3, 7), RNG.uniform(-1, 1, 7)
        wrench = RNG.normal(size=6) * [5, 5, 5, 0.5, 0.5, 0.5]
        t = iiwa.evaluate(q, dq)
        R_d = pin.exp3(RNG.normal(size=3) * 0.3) @ t.R
        p_d = t.p + RNG.normal(size=3) * 0.02
        target = Target(
            x_d=np.concatenate((p_d, rotation_vector(R_d))),
            dx_d=RNG.normal(size=6) * 0.1,
            ddx_d=RNG.normal(size=6) * 0.1,
            q_d=Q_IIWA,
            dq_d=np.zeros(7),
            ddq_d=np.zeros(7),
        )
        parts = compute_torque(ControlState(q, dq, wrench), target, g, iiwa, task)
        ddq, ddX, dX_rate, p, R = _aba_under(iiwa, q, dq, parts.tau, wrench)
        np.testing.assert_allclose(ddq, parts.ddq, atol=1e-7)  # the law's own prediction
        dX = np.concatenate((p - p_d, pin.log3(R @ R_d.T)))
        residual = (
            g.M_e @ (ddX - target.ddx_d) + g.B_e @ (dX_rate - target.dx_d) + g.K_e @ dX + wrench
        )
        J = np.vstack((t.J, t.J_w))
        leak = g.M_e @ J @ np.linalg.solve(t.M, parts.tau_joint)
        np.testing.assert_allclose(residual, leak, atol=1e-7)
        leaks.append(np.abs(leak).max())
    if mode == "ric":
        assert max(leaks) > 1e-3
    else:
        assert max(leaks) < 1e-7


@pytest.mark.parametrize("mode", MODES)
def test_closed_loop_of_the_position_task_by_pinocchios_forward_dynamics(iiwa, mode):
    task = CartesianTask(3)
    g = Gains.from_diagonals(
        [2.0, 2.5, 3.0],
        [80.0, 60.0, 70.0],
        [800.0, 600.0, 900.0],
        [0.01] * 7,
        [2.0] * 7,
        [50.0] * 7,
        [1, 1, 1, 10, 1, 1, 1],
        mode=mode,
    )
    for _ in range(5):
        q, dq = Q_IIWA + RNG.uniform(-0.3, 0.3, 7), RNG.uniform(-1, 1, 7)
        force = RNG.normal(size=3) * 5
        t = iiwa.evaluate(q, dq)
        target = Target(
            t.p + RNG.normal(size=3) * 0.02,
            RNG.normal(size=3) * 0.1,
            RNG.normal(size=3) * 0.1,
            Q_IIWA,
            np.zeros(7),
            np.zeros(7),
        )
        parts = compute_torque(ControlState(q, dq, force), target, g, iiwa, task)
        _, ddX, X_rate, p, _ = _aba_under(
            iiwa, q, dq, parts.tau, np.concatenate((force, np.zeros(3)))
        )
        residual = (
            g.M_e @ (ddX[:3] - target.ddx_d)
            + g.B_e @ (X_rate[:3] - target.dx_d)
            + g.K_e @ (p - target.x_d)
            + force
        )
        leak = g.M_e @ t.J @ np.linalg.solve(t.M, parts.tau_joint)
        np.testing.assert_allclose(residual, leak, atol=1e-7)
