"""``ric scenario new``: a scenario file written for an arm from its URDF alone.

Given the URDF, the end-effector link and the task (``pose``, l = 6, or ``position``,
l = 3), it

1. takes as controlled joints the movable joints on the chain from the root to the
   end-effector (every other movable joint, a gripper's, is held) and refuses a chain
   with no null space for the task (m <= l), or a link the URDF does not have;
2. picks the initial posture: random postures in the middle of the joint ranges, each
   with the circle the scenario draws (radius ``radius``, in the vertical plane facing
   the base, hanging below the start) followed by inverse kinematics (orientation held
   for a pose task), kept when every point of the circle is reached; of those, the one
   whose smallest singular value of the task Jacobian along the whole circle is largest,
   with the distance to the nearest joint limit along the circle counted in;
3. picks the weighted joint: the one the null-space motion moves most (the diagonal of
   the null-space projector I - J+ J at the start), unless ``weight`` names one;
4. scales the gains to the arm at that posture: the target inertia M_e from the arm's own
   task-space inertia Lambda = (J M^-1 J^T)^-1, the stiffness from a bandwidth (K_e =
   M_e omega^2), critical damping (B_e = 2 sqrt(K_e M_e)); the joint impedance from the
   joint-space inertia's diagonal M_ii (M_j* a share of it, K_j* from the joint
   bandwidth, critical damping); the viscous friction from the lightest direction of M
   (the smallest eigenvalue along the circle), so that the simulator's explicit friction
   stays at a tenth of its stability margin;
5. writes a commented ROS 2 params file, as the shipped ``config/scenarios/*.yaml``, that
   ``ric run --scenario FILE`` runs.

No rclpy here: the controller's own model (Pinocchio) does the kinematics and dynamics.
"""

from __future__ import annotations

import argparse
import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ric_controller.model import RobotModel
from ric_msgs_py.robot import MOVABLE, PACKAGE_ROOT, PYBULLET_DATA, resolve_urdf_path, urdf_text

TASK_DIMS = {"position": 3, "pose": 6}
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
RADIUS = 0.1  # [m] the circle's radius, shrunk for a short arm (RADIUS_OF_REACH x reach)
RADIUS_OF_REACH = 0.1
T_F = 4.0  # [s] one turn
MIN_LIMIT_MARGIN_DEG = 15.0  # along the circle, from every joint limit
CANDIDATES = 400
REFINED = 24  # candidates followed along the whole circle
SCORE_SHARE = 0.6  # of the best score: postures counted as good
STABLE_MARGIN = 2.0  # [1/s] the linearised loop's slowest decay, at least
STABILITY_EVERY = 4  # linearised at every 4th point of the circle (12 of 48)
PATH_POINTS = 48
IK_TOL = 1e-8  # [m, rad]
EFFORT_SHARE = 0.5  # of a joint's effort limit, at most, for gravity at the start
TORQUE_STEP = 20.0  # [Nm] the controller's default max_torque_step

ERR_LINK = "--ee {link!r} is no link of {urdf}; links: {links}"
ERR_TASK = "--task {task!r}: one of {tasks}"
ERR_NO_NULL = (
    "no null space: the {task} task has l = {l} coordinates and the chain from {root!r} to "
    "{ee!r} has m = {m} joints ({joints}); the joint impedance needs m > l (redundancy). "
    "Use --task position (l = 3), or an end-effector with more joints before it"
)
ERR_WEIGHT = "--weight {name!r} is no controlled joint; controlled: {joints}"
ERR_NO_POSTURE = (
    "no posture found from which every point of a {radius:g} m circle is reached with "
    "{margin:g} deg to every joint limit ({tried} postures tried); try a smaller --radius"
)
ERR_EXISTS = "{path} exists; name another --out, or remove it"


class ScenarioError(ValueError):
    """What the generator refuses, with the reason (the command exits 2)."""


@dataclass
class Arm:
    """The arm of a URDF as the scenario drives it.

    Attributes:
        urdf: the ``urdf_path`` value the scenario writes; text: the URDF both nodes load.
        ee: the end-effector link; root: the URDF's root link; name: the robot's name.
        joints: (m,) controlled joints, the chain from the root to ``ee`` (the model's order).
        held: the other movable joints (held by the simulator, locked in the model).
        model: the controller's model of the controlled joints (no friction).
        lower, upper: (m,) joint limits [rad] (±inf: unbounded).
    """

    urdf: str
    text: str
    ee: str
    root: str
    name: str
    joints: tuple
    held: tuple
    model: RobotModel
    lower: np.ndarray
    upper: np.ndarray


def _scenario_urdf_path(path: str) -> str:
    """The ``urdf_path`` a scenario should carry: ``pybullet_data/…`` as given, a file of
    this package relative to it (found from any working directory), else absolute."""
    if path.startswith(PYBULLET_DATA):
        return path
    resolved = Path(resolve_urdf_path(path))
    try:
        return str(resolved.relative_to(PACKAGE_ROOT))
    except ValueError:
        return str(resolved)


def load_arm(urdf: str, ee: str) -> Arm:
    """The arm of ``urdf`` (a path, or ``pybullet_data/…``) driven at link ``ee``;
    ScenarioError naming a link the URDF does not have."""
    try:
        text = urdf_text(urdf)
    except (OSError, ValueError) as exc:
        raise ScenarioError(f"--urdf {urdf!r}: {exc}") from None
    root_el = ET.fromstring(text)
    links = [e.get("name", "") for e in root_el.findall("link")]
    if ee not in links:
        raise ScenarioError(ERR_LINK.format(link=ee, urdf=urdf, links=", ".join(links)))
    full = pin.buildModelFromXML(text)
    joints_el = root_el.findall("joint")  # the robot's own (not a transmission's)
    movable = {e.get("name", "") for e in joints_el if e.get("type") in MOVABLE}
    jid = full.frames[full.getFrameId(ee, pin.FrameType.BODY)].parentJoint
    chain = []
    while jid > 0:
        chain.append(jid)
        jid = full.parents[jid]
    joints = tuple(full.names[j] for j in sorted(chain) if full.names[j] in movable)
    held = tuple(n for n in full.names[1:] if n in movable and n not in joints)
    try:
        model = RobotModel(text, ee, friction=0.0, controlled_joints=list(joints))
    except ValueError as exc:
        raise ScenarioError(f"--urdf {urdf!r}: {exc}") from None
    children = {c.get("link") for e in joints_el for c in e.findall("child")}
    root = next((n for n in links if n not in children), links[0])
    return Arm(
        urdf=_scenario_urdf_path(urdf),
        text=text,
        ee=ee,
        root=root,
        name=root_el.get("name", "robot"),
        joints=joints,
        held=held,
        model=model,
        lower=model.lower_limits.copy(),
        upper=model.upper_limits.copy(),
    )


def _kinematics(arm: Arm, q: np.ndarray):
    """(p (3,), R (3, 3), J6 (6, m)) of the end-effector at q, world frame."""
    model, data = arm.model.model, arm.model.data
    fid = model.getFrameId(arm.ee)
    pin.forwardKinematics(model, data, q)
    pl = pin.updateFramePlacement(model, data, fid)
    J6 = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    return pl.translation.copy(), pl.rotation.copy(), J6


def task_jacobian(J6: np.ndarray, task: str) -> np.ndarray:
    """(l, m): the rows of the 6 x m world Jacobian the task controls."""
    return J6 if task == "pose" else J6[:3]


def limit_margin_deg(arm: Arm, q: np.ndarray) -> np.ndarray:
    """(m,) distance of each joint from its nearest limit [deg] (inf: unbounded)."""
    with np.errstate(invalid="ignore"):
        d = np.minimum(q - arm.lower, arm.upper - q)
    return np.where(np.isfinite(d), np.degrees(d), np.inf)


def circle_plane(arm: Arm, p0: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(centre_offset (3,), normal (3,)) of the scenario's circle: in the vertical plane
    that faces the base (normal: the horizontal direction from the first joint to the
    start point; x when the start is above the base), its centre ``radius`` below."""
    d = p0 - arm.model.base_point()
    d[2] = 0.0
    n = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-6 else np.array([1.0, 0.0, 0.0])
    return np.array([0.0, 0.0, -radius]), np.round(n, 4)  # as the file writes it


def circle_points(p0: np.ndarray, offset: np.ndarray, normal: np.ndarray, n: int) -> np.ndarray:
    """(n, 3): points of the circle through p0 about p0 + offset in the plane of
    ``normal``, from p0 on, counter-clockwise about the normal."""
    c = p0 + offset
    r0 = p0 - c
    v = np.cross(normal / np.linalg.norm(normal), r0)
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return c + np.outer(np.cos(phi), r0) + np.outer(np.sin(phi), v)


def ik_along(arm: Arm, task: str, q0: np.ndarray, points: np.ndarray) -> np.ndarray | None:
    """(n, m) joint angles reaching each point (the start's orientation held for a pose
    task), each solved from the previous one by damped Gauss-Newton with the null space
    pulled back toward q0 (as the joint impedance holds it); None when a point is not
    reached."""
    _, R0, _ = _kinematics(arm, q0)
    q = q0.copy()
    out = []
    for p_d in points:
        for _ in range(40):
            p, R, J6 = _kinematics(arm, q)
            e = p_d - p
            if task == "pose":
                e = np.concatenate([e, pin.log3(R0 @ R.T)])
            if float(e @ e) < IK_TOL**2:
                break
            J = task_jacobian(J6, task)
            JJt = J @ J.T + 1e-10 * np.eye(J.shape[0])
            J_pinv = J.T @ np.linalg.solve(JJt, np.eye(J.shape[0]))
            q = q + J_pinv @ e + 0.2 * (np.eye(len(q)) - J_pinv @ J) @ (q0 - q)
        else:
            return None
        if np.any(q < arm.lower) or np.any(q > arm.upper):
            return None
        out.append(q.copy())
    return np.array(out)


@dataclass
class PathCheck:
    """A posture and its circle: ``q0`` (m,) [rad], ``path`` (n, m) the IK along the
    circle; the smallest singular value of the task Jacobian at the start and along the
    circle; the smallest distance to a joint limit along it [deg] and which joint."""

    q0: np.ndarray
    path: np.ndarray
    sigma_start: float
    sigma_min: float
    margin_deg: float
    margin_joint: str
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    normal: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def score(self) -> float:
        """Distance from singularity, reduced where a joint comes within 45 deg of a
        limit: larger is better."""
        return self.sigma_min * min(1.0, self.margin_deg / 45.0)


def check_posture(arm: Arm, task: str, q0: np.ndarray, radius: float) -> PathCheck | None:
    """The circle of posture q0 followed by IK; None when it cannot be drawn from q0
    (a point not reached, a limit crossed, or closer than MIN_LIMIT_MARGIN_DEG)."""
    p0, _, _ = _kinematics(arm, q0)
    offset, normal = circle_plane(arm, p0, radius)
    path = ik_along(arm, task, q0, circle_points(p0, offset, normal, PATH_POINTS))
    if path is None:
        return None
    margins = np.array([limit_margin_deg(arm, q) for q in path])
    sig = [
        np.linalg.svd(task_jacobian(_kinematics(arm, q)[2], task), compute_uv=False)[-1]
        for q in path
    ]
    worst = np.unravel_index(np.argmin(margins), margins.shape)
    margin = float(margins[worst])
    if margin < MIN_LIMIT_MARGIN_DEG:
        return None
    return PathCheck(
        q0=q0,
        path=path,
        sigma_start=float(sig[0]),
        sigma_min=float(min(sig)),
        margin_deg=min(margin, 180.0),
        margin_joint=arm.joints[int(worst[1])],
        offset=offset,
        normal=normal,
    )


def candidate_postures(arm: Arm, task: str, radius: float, seed: int = 0) -> list[PathCheck]:
    """The postures from which the circle can be drawn (:func:`check_posture`), of the
    REFINED farthest from singularity among CANDIDATES random ones sampled in the middle
    half of every joint's range (continuous joints: ±90 deg), rounded to 0.1 deg; each
    with its end-effector at 35-75 % of the arm's reach from the base, the circle's lowest
    point above the base's floor, gravity within EFFORT_SHARE of every effort limit.
    Deterministic for a seed; ScenarioError when there is none."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(arm.lower), arm.lower, -math.pi / 2)
    hi = np.where(np.isfinite(arm.upper), arm.upper, math.pi / 2)
    mid, half = (lo + hi) / 2, (hi - lo) / 4
    reach = arm.model.chain_length()
    base = arm.model.base_point()
    quick = []
    for _ in range(CANDIDATES):
        q = np.radians(np.round(np.degrees(mid + half * rng.uniform(-1, 1, len(mid))), 1))
        p, _, J6 = _kinematics(arm, q)
        rho = float(np.linalg.norm((p - base)[:2]))
        if not (0.35 * reach <= rho <= 0.75 * reach) or p[2] - 2 * radius < 0.05:
            continue
        g = pin.computeGeneralizedGravity(arm.model.model, arm.model.data, q)
        if np.any(np.abs(g) > EFFORT_SHARE * arm.model.effort_limits):
            continue  # holding the posture alone would take most of a joint's torque
        s = np.linalg.svd(task_jacobian(J6, task), compute_uv=False)[-1]
        quick.append((s * min(1.0, float(limit_margin_deg(arm, q).min()) / 45.0), q))
    quick.sort(key=lambda t: -t[0])
    checked = [c for _, q in quick[:REFINED] if (c := check_posture(arm, task, q, radius))]
    if not checked:
        raise ScenarioError(
            ERR_NO_POSTURE.format(radius=radius, margin=MIN_LIMIT_MARGIN_DEG, tried=CANDIDATES)
        )
    return checked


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


def _sig(x: float, digits: int = 3) -> float:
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


def design(
    urdf: str,
    ee: str,
    task: str = "pose",
    weight: str | None = None,
    radius: float | None = None,
    seed: int = 0,
) -> Design:
    """Everything ``ric scenario new`` decides (module docstring); ScenarioError for what
    it refuses.

    Of the postures the circle can be drawn from (:func:`candidate_postures`), each with
    its gains (:func:`derive`), those whose closed loop, linearised at rest at the start
    and at points of the circle, is stable under ric and consistent (every eigenvalue's
    real part below -STABLE_MARGIN); of those within SCORE_SHARE of the best score, the one with the
    smallest leak of ric at rest (:func:`rest_leak`: metres, plus radians times the
    reach). With no such posture, the same choice among
    all, the file and the command saying that ric's loop is unstable there."""
    if task not in TASK_DIMS:
        raise ScenarioError(ERR_TASK.format(task=task, tasks=", ".join(TASK_DIMS)))
    arm = load_arm(urdf, ee)
    l, m = TASK_DIMS[task], len(arm.joints)
    if m <= l:
        raise ScenarioError(
            ERR_NO_NULL.format(
                task=task, l=l, root=arm.root, ee=ee, m=m, joints=", ".join(arm.joints)
            )
        )
    if weight is not None and weight not in arm.joints:
        raise ScenarioError(ERR_WEIGHT.format(name=weight, joints=", ".join(arm.joints)))
    reach = arm.model.chain_length()
    r = radius if radius is not None else _sig(min(RADIUS, RADIUS_OF_REACH * reach), 2)
    designs = [derive(arm, task, c, r, weight) for c in candidate_postures(arm, task, r, seed)]
    for d in designs:
        d.slowest = {mode: slowest_eigenvalue(d, mode) for mode in ("ric", "consistent")}
    stable = [d for d in designs if max(d.slowest.values()) < -STABLE_MARGIN]
    pool = stable or designs
    top = max(d.check.score for d in pool)
    good = [d for d in pool if d.check.score >= SCORE_SHARE * top]
    for d in good:
        d.leak = rest_leak(d)
    best = min(good, key=lambda d: d.leak[0] + reach * d.leak[1])
    best.slowest["conventional"] = slowest_eigenvalue(best, "conventional")
    best.stable_postures = len(stable)
    best.postures = len(designs)
    return best


def derive(arm: Arm, task: str, check: PathCheck, radius: float, weight: str | None) -> Design:
    """The gains, weighted joint and friction at the posture of ``check`` (module
    docstring, point 4)."""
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
        me = _sig(M_E_SHARE * float(eigs[k].mean()))
        ke = _sig(me * omega**2)
        be = _sig(2 * ZETA * math.sqrt(ke * me))
        M_e += [me] * 3
        K_e += [ke] * 3
        B_e += [be] * 3
    w, shares, outside = choose_weighted(arm, J, weight)
    M_diag = np.diag(terms.M).copy()
    M_j = [_sig((M_J_SHARE_WEIGHTED if i == w else M_J_SHARE) * M_diag[i]) for i in range(m)]
    K_j = [_sig(mj * OMEGA_JOINT**2) for mj in M_j]
    B_j = [_sig(2 * ZETA * math.sqrt(k * mj)) for k, mj in zip(K_j, M_j)]
    M_min = min(
        float(np.linalg.eigvalsh(arm.model.evaluate(q, np.zeros(m)).M)[0]) for q in check.path
    )
    friction = _sig(min(FRICTION_MAX, FRICTION_MARGIN * M_min / DT), 2)
    # The first command jumps from zero to about g(q0): a rate limit below that would hold
    # it back for a few steps, a start transient the sampled loop does not recover from
    # quickly (0.10 mm instead of 0.04 on the iiwa).
    gravity = terms.h.copy()  # dq = 0, no friction: g(q0)
    step = max(TORQUE_STEP, _sig(1.25 * float(np.abs(gravity).max()), 2))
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


def _f(x: float) -> str:
    """A float as ROS 2 reads a double: always with a decimal point, never an exponent."""
    return np.format_float_positional(float(x), trim="0")


def _list(values) -> str:
    return "[" + ", ".join(_f(v) for v in values) + "]"


def _vec(values, digits: int = 3) -> str:
    return "(" + ", ".join(f"{v:.{digits}g}" for v in values) + ")"


def render(d: Design, command: str = "") -> str:
    """The scenario file of design ``d``: a ROS 2 params file whose comments say where
    each value comes from."""
    arm, c, task = d.arm, d.check, d.task
    m = len(arm.joints)
    q0_deg = np.round(np.degrees(c.q0), 1)
    p0, R0, _ = _kinematics(arm, c.q0)
    wname = arm.joints[d.weighted]
    ranking = sorted(range(m), key=lambda i: -d.shares[i])
    shares = ", ".join(f"{arm.joints[i]} {d.shares[i]:.2f}" for i in ranking)
    l = TASK_DIMS[task]
    lines = [
        f"# {arm.name}: a {d.radius:g} m circle in a vertical plane in {T_F:g} s, task {task} "
        f"(l = {l} on m = {m}); {wname} weighted. Written by ric scenario new.",
        f"# {command}" if command else "# ric scenario new",
        "# Run: ric run --scenario THIS_FILE [--mode conventional|ric|consistent];",
        "# ric compare --scenario THIS_FILE runs the three laws.",
        "#",
        f"# Controlled joints: the chain from {arm.root} to {arm.ee}"
        + (
            f"; held by the simulator (locked in the controller's model): {', '.join(arm.held)}."
            if arm.held
            else "."
        ),
        f"# Posture: from {CANDIDATES} random postures in the middle half of the joint ranges, the",
        f"# {REFINED} farthest from singularity followed around the circle by inverse kinematics"
        + (" (orientation held)" if task == "pose" else "")
        + ":",
        f"# the end-effector starts at {_vec(p0)} m; along the circle every joint keeps",
        f"# >= {c.margin_deg:.0f} deg from its limits ({c.margin_joint} is the closest) and the"
        f" smallest singular",
        f"# value of the {l}x{m} task Jacobian stays {c.sigma_min:.3f} ({c.sigma_start:.3f} at"
        " the start).",
        "#",
        "# Weighted joint: the one the null-space motion moves most (diagonal of I - J+ J at",
        f"# the start: {shares})"
        + (
            f"; {', '.join(d.outside)} outside the task (a zero column of J) not counted"
            if d.outside
            else ""
        )
        + ".",
    ]
    if d.null_dir is not None:
        lines.append(f"# The null-space direction: {_vec(d.null_dir, 2)}.")
    lines += [
        "#",
        "# Stability: the closed loop linearised at rest at the start and at 11 points of the",
        "# circle (the controller's model as the arm), the largest real part of its eigenvalues: "
        + ", ".join(f"{k} {v:+.2f} /s" for k, v in d.slowest.items())
        + ".",
        f"# {d.stable_postures} of the {d.postures} postures that draw the circle had ric and "
        f"consistent below {-STABLE_MARGIN:g} /s;",
        "# of those nearly as far from singularity as the best, the one where ric leaks least",
        "# at rest (dX = K_e^-1 M_e J M^-1 tau_joint, gravity outside the task left to the joint",
        f"# impedance): {1e3 * d.leak[0]:.3g} mm"
        + (f", {math.degrees(d.leak[1]):.3g} deg." if d.task == "pose" else ".")
        if d.stable_postures
        else "# none had: ric's loop is not stable at this posture (consistent's file mode is).",
    ]
    if d.slowest.get("conventional", -1.0) > 0:
        lines.append(
            "# conventional leaves the null space to gravity (eq. (5)): it falls from the start."
        )
    lines += ["#", "# Gains, scaled to this arm at the start posture:"]
    for k, omega in (("translation", OMEGA_TRANS), ("rotation", OMEGA_ROT)):
        if k in d.lam_eigs:
            unit = "kg" if k == "translation" else "kg m^2"
            lines.append(
                f"# - {k}: the arm's task inertia Lambda = (J M^-1 J^T)^-1 has eigenvalues "
                f"{_vec(d.lam_eigs[k])} {unit};"
            )
            lines.append(
                f"#   M_e = {M_E_SHARE:g} x their mean, K_e = M_e ({omega:g} rad/s)^2, "
                f"B_e = 2 sqrt(K_e M_e) (critical)."
            )
    lines += [
        "#   At a fixed bandwidth the task errors of ric's leak and of the sampled loop do not",
        "#   depend on M_e (dX = omega^-2 J M^-1 tau); M_e sets how far a push moves the hand.",
        f"# - joint impedance: M_j* = {M_J_SHARE:g} x the diagonal of M (the weighted joint "
        f"{M_J_SHARE_WEIGHTED:g} x: ten times stiffer, as the paper's held joints),",
        f"#   K_j* = M_j* ({OMEGA_JOINT:g} rad/s)^2, B_j* critical; diagonal of M "
        f"{_vec(d.M_diag)} kg m^2.",
        f"# - friction: the smallest eigenvalue of M along the circle is {d.M_min_path:.3g} kg m^2"
        " (the lightest",
        f"#   direction); {d.friction:g} Nms/rad puts ric_sim's explicit friction at dt "
        f"lambda_max(M^-1 B) = {DT * d.friction / d.M_min_path:.2f}"
        + (f" (capped at {FRICTION_MAX:g})." if d.friction >= FRICTION_MAX else "."),
        "# Floating-point parameters need a decimal point (ROS 2 types 90 as an integer).",
        "",
        "/**:",
        "  ros__parameters:",
        f"    urdf_path: {arm.urdf}",
        f"    ee_link: {arm.ee}",
        "    controlled_joints: [" + ", ".join(arm.joints) + "]",
        f"    initial_joint_angles_deg: {_list(q0_deg)}",
        f"    friction: {_f(d.friction)}                    # [Nms/rad], every controlled joint",
        "",
        "ric_sim:",
        "  ros__parameters:",
        "    mode: lockstep",
        "    rate_hz: 1000.0",
        "    substeps: 1",
        "    deadline_s: 2.0",
        "    environment: free",
        "",
        "ric_controller:",
        "  ros__parameters:",
        "    use_sim_time: true",
        "    # consistent: the task loop is the target impedance, the joint impedance kept out",
        "    # of it (J M^-1 Gamma_c = 0); ric holds the weighted joint tighter and leaks",
        "    # M_e J M^-1 tau_joint into the task.",
        "    mode: consistent",
        f"    task: {task}",
        "    gravity_compensation: true",
        f"    M_e: {_list(d.M_e)}",
        f"    B_e: {_list(d.B_e)}",
        f"    K_e: {_list(d.K_e)}",
        f"    M_j_des: {_list(d.M_j)}   # [kg m^2]",
        f"    B_j_des: {_list(d.B_j)}   # [Nms/rad]",
        f"    K_j_des: {_list(d.K_j)}   # [Nm/rad]",
        f"    weight: {_list(d.weight)}   # {wname} weighted",
        f"    # gravity at the start, g(q0) = {_vec(d.gravity)} Nm: the first command jumps to it,",
        f"    # so the rate limit is 1.25 x its largest entry (at least {TORQUE_STEP:g})",
        f"    max_torque_step: {_f(d.max_torque_step)}",
        "    # q_d_deg unset: theta_d is the initial posture",
        "    trajectory:",
        "      kind: circle",
        f"      t_f: {_f(T_F)}                       # one turn, eq. (19)'s quintic time law",
        "      turns: 1.0",
        "      start_s: 0.0",
        "    circle:",
        f"      centre_offset: {_list(np.round(c.offset, 4))}   # radius {d.radius:g} m, below "
        "the start",
        f"      normal: {_list(np.round(c.normal, 4))}   # the vertical plane facing the base",
        "    publish_internals: true",
        "",
    ]
    return "\n".join(lines)


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="ric scenario new")
    p.add_argument(
        "--urdf",
        required=True,
        metavar="PATH",
        help="the arm's URDF (a path, or pybullet_data/<robot>.urdf)",
    )
    p.add_argument("--ee", required=True, metavar="LINK", help="the end-effector link")
    p.add_argument(
        "--task",
        choices=list(TASK_DIMS),
        default="pose",
        help="pose (l = 6, default) or position (l = 3)",
    )
    p.add_argument(
        "--weight",
        metavar="JOINT",
        help="the weighted joint (default: the one the null space moves most)",
    )
    p.add_argument(
        "--radius",
        type=float,
        metavar="M",
        help=f"the circle's radius [m] (default {RADIUS:g}, less on a short arm)",
    )
    p.add_argument("--seed", type=int, default=0, help="the posture search's seed (default 0)")
    p.add_argument(
        "--out",
        metavar="FILE",
        help="the scenario file to write (default: <robot>_<task>_circle.yaml)",
    )
    return p


def run_command(args: argparse.Namespace) -> int:
    """``ric scenario new`` with parsed ``args``: 0 with the file written, 2 refused."""
    try:
        if args.radius is not None and not (math.isfinite(args.radius) and args.radius > 0):
            raise ScenarioError(f"--radius {args.radius}: a length above 0 [m]")
        if args.out and Path(args.out).exists():  # before the search: it takes seconds
            raise ScenarioError(ERR_EXISTS.format(path=args.out))
        d = design(args.urdf, args.ee, args.task, args.weight, args.radius, args.seed)
        out = Path(args.out or f"{d.arm.name}_{args.task}_circle.yaml")
        if out.exists():
            raise ScenarioError(ERR_EXISTS.format(path=out))
    except ScenarioError as exc:
        print(f"ric scenario new: {exc}", file=sys.stderr)
        return 2
    cmd = f"ric scenario new --urdf {args.urdf} --ee {args.ee} --task {args.task}"
    if args.weight:
        cmd += f" --weight {args.weight}"
    if args.radius is not None:
        cmd += f" --radius {args.radius:g}"
    if args.seed:
        cmd += f" --seed {args.seed}"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(d, cmd))
    c = d.check
    print(
        f"{out}: {d.arm.name}, task {args.task}, joints {', '.join(d.arm.joints)}"
        + (f" (held: {', '.join(d.arm.held)})" if d.arm.held else "")
    )
    print(
        f"posture {_list(np.round(np.degrees(c.q0), 1))} deg; along the {d.radius:g} m circle "
        f">= {c.margin_deg:.0f} deg from the limits, smallest singular value {c.sigma_min:.3f}"
    )
    print(f"weighted joint {d.arm.joints[d.weighted]}; friction {d.friction:g} Nms/rad")
    print(
        "linearised along the circle, largest real part: "
        + ", ".join(f"{k} {v:+.2f} /s" for k, v in d.slowest.items())
    )
    if not d.stable_postures:
        print(
            f"ric scenario new: warning: ric's loop is not stable at any of the {d.postures} "
            "postures that draw the circle; the file's mode is consistent",
            file=sys.stderr,
        )
    print(f"run it: ric run --scenario {out} [--mode ric|consistent|conventional]")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``ric scenario ARGS``: ``new`` and its options (exit 0, 2 refused)."""
    top = argparse.ArgumentParser(prog="ric scenario", description="scenario files")
    sub = top.add_subparsers(dest="what", required=True)
    build_parser(
        sub.add_parser(
            "new",
            help="write a scenario file for an arm from its URDF",
            description="Write a scenario file for an arm from its URDF alone: the "
            "controlled joints (the chain to --ee), a posture from which the task's circle is "
            "reached away from joint limits and singularities, the weighted joint (the one "
            "the null space moves most), gains scaled to the arm's inertia, the friction from "
            "its lightest direction. The file says where each value comes from; run it with "
            "ric run --scenario FILE.",
        )
    )
    return run_command(top.parse_args(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
