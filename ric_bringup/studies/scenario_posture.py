"""``ric scenario new``, stage 2: the initial posture. Random postures in the middle of the
joint ranges, each with the circle the scenario draws (in the vertical plane facing the
base, hanging below the start) followed by inverse kinematics (orientation held for a pose
task), kept when every point of the circle is reached; each scored by the smallest
singular value of the task Jacobian along the whole circle, with the distance to the
nearest joint limit counted in (:func:`candidate_postures`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .scenario_arm import Arm, ScenarioError, kinematics, limit_margin_deg, task_jacobian

MIN_LIMIT_MARGIN_DEG = 15.0  # along the circle, from every joint limit
CANDIDATES = 400
REFINED = 24  # candidates followed along the whole circle
PATH_POINTS = 48
IK_TOL = 1e-8  # [m, rad]
EFFORT_SHARE = 0.5  # of a joint's effort limit, at most, for gravity at the start
ERR_NO_POSTURE = (
    "no posture found from which every point of a {radius:g} m circle is reached with "
    "{margin:g} deg to every joint limit ({tried} postures tried); try a smaller --radius"
)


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
    _, R0, _ = kinematics(arm, q0)
    q = q0.copy()
    out = []
    for p_d in points:
        for _ in range(40):
            p, R, J6 = kinematics(arm, q)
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
    p0, _, _ = kinematics(arm, q0)
    offset, normal = circle_plane(arm, p0, radius)
    path = ik_along(arm, task, q0, circle_points(p0, offset, normal, PATH_POINTS))
    if path is None:
        return None
    margins = np.array([limit_margin_deg(arm, q) for q in path])
    sig = [
        np.linalg.svd(task_jacobian(kinematics(arm, q)[2], task), compute_uv=False)[-1]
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
        p, _, J6 = kinematics(arm, q)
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
