"""``ric scenario new``, stages 3 and 4: the weighted joint (the one the null-space motion
moves most, :func:`choose_weighted`) and the gains scaled to the arm at a posture
(:func:`derive`: M_e from the task-space inertia Lambda = (J M^-1 J^T)^-1, K_e = M_e omega^2,
critical damping; the joint impedance from M_ii; the friction from M's lightest direction);
and the check of the result, the closed loop linearised at rest (:func:`closed_loop_matrix`,
:func:`slowest_eigenvalue`, :func:`rest_leak`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ric_controller.model import RobotModel

from .scenario_arm import TASK_DIMS, Arm, ScenarioError, task_jacobian
from .scenario_posture import PathCheck

DT = 1e-3  # the scenario's control period (ric_sim rate_hz 1000)
# Target bandwidths [rad/s]: the shipped iiwa's (translation 22.4 rad/s = 3.6 Hz, rotation
# 50 rad/s), far below the 1 kHz loop (omega dt <= 0.05).
OMEGA_TRANS = 22.4
OMEGA_ROT = 50.0
OMEGA_JOINT = 100.0  # the joint impedance's bandwidth, as the paper's and the iiwa's
ZETA = 1.0  # critical damping everywhere
M_E_SHARE = 0.5  # M_e = half the mean eigenvalue of Lambda's block: lighter than the arm
M_J_SHARE = 0.1  # M_j* = 10 % of M_ii; the weighted joint its own M_ww (ten times)
M_J_SHARE_WEIGHTED = 1.0
WEIGHT = 50.0  # the paper's weight of its held joints
FRICTION_MARGIN = 0.1  # dt * lambda_max(M^-1 B) of the simulator's explicit friction
FRICTION_MAX = 1.0  # [Nms/rad]
STABLE_MARGIN = 2.0  # [1/s] the linearised loop's slowest decay, at least
STABILITY_EVERY = 4  # linearised at every 4th point of the circle (12 of 48)
TORQUE_STEP = 20.0  # [Nm] the controller's default max_torque_step
ERR_WEIGHT = "--weight {name!r} is no controlled joint; controlled: {joints}"


def null_space_shares(J: np.ndarray) -> np.ndarray:
    """(m,) diagonal of the kinematic null-space projector I - J+ J: the share of each
    joint's motion the task does not see (their sum is m - l)."""
    _, s, Vt = np.linalg.svd(J)
    Z = Vt[len(s) :].T  # (m, m - l): an orthonormal basis of the null space
    return np.einsum("ij,ij->i", Z, Z)


def choose_weighted(arm: Arm, J: np.ndarray, name: str | None) -> tuple[int, np.ndarray, list]:
    """(index of the weighted joint, null-space shares (m,), joints outside the task):
    ``name`` when given (ScenarioError for a joint not controlled), else the joint the
    null space moves most among those the task sees (a joint whose Jacobian column is zero
    moves alone in the null space: holding it is decoupled from the task)."""
    shares = null_space_shares(J)
    col = np.linalg.norm(J, axis=0)
    outside = [arm.joints[i] for i in range(len(col)) if col[i] < 1e-6 * col.max()]
    if name is not None:
        if name not in arm.joints:
            raise ScenarioError(ERR_WEIGHT.format(name=name, joints=", ".join(arm.joints)))
        return arm.joints.index(name), shares, outside
    candidates = np.where(col >= 1e-6 * col.max(), shares, -1.0)
    return int(np.argmax(candidates)), shares, outside


def round_sig(x: float, digits: int = 3) -> float:
    return float(f"{x:.{digits}g}")


@dataclass
class Design:
    """Every value the scenario file carries, with what it was derived from."""

    arm: Arm
    task: str
    check: PathCheck
    radius: float
    weighted: int
    shares: np.ndarray
    outside: list
    M_e: list
    B_e: list
    K_e: list
    M_j: list
    B_j: list
    K_j: list
    weight: list
    friction: float
    lam_eigs: dict
    M_diag: np.ndarray
    M_min_path: float
    null_dir: np.ndarray | None
    gravity: np.ndarray
    max_torque_step: float
    slowest: dict = field(default_factory=dict)  # {mode: largest real part [1/s]}
    leak: tuple = (math.nan, math.nan)  # ric's task offset at rest: [m], [rad]
    stable_postures: int = 0
    postures: int = 0


def derive(arm: Arm, task: str, check: PathCheck, radius: float, weight: str | None) -> Design:
    """The gains, weighted joint and friction at the posture of ``check``
    (ric_bringup.studies.scenario_new, point 4)."""
    m = len(arm.joints)
    q0 = check.q0
    terms = arm.model.evaluate(q0, np.zeros(m))
    J = task_jacobian(np.vstack([terms.J, terms.J_w]), task)
    Lam = np.linalg.inv(J @ terms.Minv @ J.T)
    blocks = {"translation": Lam[:3, :3]}
    if task == "pose":
        blocks["rotation"] = Lam[3:, 3:]
    eigs = {k: np.linalg.eigvalsh(b) for k, b in blocks.items()}
    M_e, B_e, K_e = [], [], []
    for k, omega in (("translation", OMEGA_TRANS), ("rotation", OMEGA_ROT)):
        if k not in eigs:
            continue
        me = round_sig(M_E_SHARE * float(eigs[k].mean()))
        ke = round_sig(me * omega**2)
        be = round_sig(2 * ZETA * math.sqrt(ke * me))
        M_e += [me] * 3
        K_e += [ke] * 3
        B_e += [be] * 3
    w, shares, outside = choose_weighted(arm, J, weight)
    M_diag = np.diag(terms.M).copy()
    M_j = [round_sig((M_J_SHARE_WEIGHTED if i == w else M_J_SHARE) * M_diag[i]) for i in range(m)]
    K_j = [round_sig(mj * OMEGA_JOINT**2) for mj in M_j]
    B_j = [round_sig(2 * ZETA * math.sqrt(k * mj)) for k, mj in zip(K_j, M_j)]
    M_min = min(
        float(np.linalg.eigvalsh(arm.model.evaluate(q, np.zeros(m)).M)[0]) for q in check.path
    )
    friction = round_sig(min(FRICTION_MAX, FRICTION_MARGIN * M_min / DT), 2)
    # The first command jumps from zero to about g(q0): a rate limit below that would hold
    # it back for a few steps, a start transient the sampled loop does not recover from
    # quickly (0.10 mm instead of 0.04 on the iiwa).
    gravity = terms.h.copy()  # dq = 0, no friction: g(q0)
    step = max(TORQUE_STEP, round_sig(1.25 * float(np.abs(gravity).max()), 2))
    null_dir = None
    if m - TASK_DIMS[task] == 1:
        null_dir = np.linalg.svd(J)[2][-1]
        null_dir = null_dir / null_dir[np.argmax(np.abs(null_dir))]
    return Design(
        arm=arm,
        task=task,
        check=check,
        radius=radius,
        weighted=w,
        shares=shares,
        outside=outside,
        M_e=M_e,
        B_e=B_e,
        K_e=K_e,
        M_j=M_j,
        B_j=B_j,
        K_j=K_j,
        weight=[WEIGHT if i == w else 1.0 for i in range(m)],
        friction=friction,
        lam_eigs=eigs,
        M_diag=M_diag,
        M_min_path=M_min,
        null_dir=null_dir,
        gravity=gravity,
        max_torque_step=step,
    )


def closed_loop_matrix(d: Design, mode: str, q: np.ndarray | None = None) -> np.ndarray:
    """A (2m, 2m) [1/s, 1/s^2] of the closed loop d/dt (q, dq) = A (q, dq) under the law
    ``mode`` with the gains of ``d``, linearised at rest at posture ``q`` (default: the
    start) with X_d there and theta_d the start posture (a point of the circle as the
    law holds it), the controller's model with its friction taken as the arm: central
    differences of M^-1 (tau - h)."""
    from ric_controller.law import ControlState, Gains, Target, compute_torque
    from ric_controller.pose_task import PoseTask
    from ric_controller.task import CartesianTask

    arm, m = d.arm, len(d.arm.joints)
    model = RobotModel(arm.text, arm.ee, friction=d.friction, controlled_joints=list(arm.joints))
    task = PoseTask() if d.task == "pose" else CartesianTask(3)
    gains = Gains.from_diagonals(
        d.M_e, d.B_e, d.K_e, d.M_j, d.B_j, d.K_j, d.weight, mode=mode, damping=1e-6
    )
    q0 = d.check.q0 if q is None else q
    t0 = model.evaluate(q0, np.zeros(m))
    x0 = np.concatenate((t0.p, pin.log3(t0.R))) if d.task == "pose" else t0.p.copy()
    z = np.zeros(len(x0))
    target = Target(x0, z, z, d.check.q0, np.zeros(m), np.zeros(m))

    def ddq(q, dq):
        tau = compute_torque(ControlState(q, dq, np.zeros(6)), target, gains, model, task).tau
        terms = model.evaluate(q, dq)
        return np.linalg.solve(terms.M, tau - terms.h)

    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    eps = 1e-6
    for i in range(2 * m):
        e = np.zeros(2 * m)
        e[i] = eps
        A[m:, i] = (ddq(q0 + e[:m], e[m:]) - ddq(q0 - e[:m], -e[m:])) / (2 * eps)
    return A


def rest_leak(d: Design) -> tuple[float, float]:
    """(|translation| [m], |rotation| [rad]) of the task offset ric holds at the start
    at rest: its closed loop is M_e dX'' + B_e dX' + K_e dX = M_e J M^-1 tau_joint, so at
    rest dX = K_e^-1 M_e J M^-1 tau_joint, with tau_joint the law's at the start posture
    (the part of gravity outside the task is left to the joint impedance, eq. (5); ric's
    eq. (16) keeps it out of the task statically only). A light joint on the null-space
    motion (M^-1 large) makes it large. The rotation is 0 for a position task."""
    from ric_controller.law import ControlState, Gains, Target, compute_torque
    from ric_controller.pose_task import PoseTask
    from ric_controller.task import CartesianTask

    arm, m = d.arm, len(d.arm.joints)
    model = RobotModel(arm.text, arm.ee, friction=d.friction, controlled_joints=list(arm.joints))
    task = PoseTask() if d.task == "pose" else CartesianTask(3)
    gains = Gains.from_diagonals(
        d.M_e, d.B_e, d.K_e, d.M_j, d.B_j, d.K_j, d.weight, mode="ric", damping=1e-6
    )
    q0 = d.check.q0
    t0 = model.evaluate(q0, np.zeros(m))
    x0 = np.concatenate((t0.p, pin.log3(t0.R))) if d.task == "pose" else t0.p.copy()
    z = np.zeros(len(x0))
    target = Target(x0, z, z, q0, np.zeros(m), np.zeros(m))
    parts = compute_torque(ControlState(q0, np.zeros(m), np.zeros(6)), target, gains, model, task)
    J = task_jacobian(np.vstack([t0.J, t0.J_w]), d.task)
    dX = np.array(d.M_e) / np.array(d.K_e) * (J @ t0.Minv @ parts.tau_joint)
    return float(np.linalg.norm(dX[:3])), float(np.linalg.norm(dX[3:]))


def slowest_eigenvalue(d: Design, mode: str) -> float:
    """The largest real part of the eigenvalues of :func:`closed_loop_matrix` [1/s], at
    the start and at every STABILITY_EVERY-th point of the circle: below 0, the loop is
    stable at each; its distance from 0 is the slowest decay."""
    points = [d.check.q0, *d.check.path[STABILITY_EVERY::STABILITY_EVERY]]
    return max(float(np.linalg.eigvals(closed_loop_matrix(d, mode, q)).real.max()) for q in points)
