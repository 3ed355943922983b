"""The set-up checked before a run: what the model says of the initial posture.

Refused (the node does not start, ``ric run`` exits 2): an initial angle outside its
joint's limits (:func:`posture_refusal`). Warned, naming the value and what to do
(:func:`setup_warnings`): a posture near a singularity of the task (the smallest
singular value of the task Jacobian below :data:`SINGULAR_VALUE_WARN`), and a posture
whose gravity torque takes most of a joint's effort limit (above
:data:`GRAVITY_SHARE_WARN`: the task and the joint impedance have little torque left,
and a torque at its limit makes the law's loop open). The rule on the task's dimension
against the controlled joints is a parameter check (core.check_params: ``mode``).

Pure numpy on :class:`~ric_controller.model.RobotModel`; no rclpy.
"""

from __future__ import annotations

import math

import numpy as np

from .model import RobotModel

# Smallest singular value of the task Jacobian (m/rad for a point, rad/rad for an
# orientation) below which the initial posture is called near a singularity: joint
# speeds grow as its inverse for a task speed, and the damped inverse starts to bend
# the task.
SINGULAR_VALUE_WARN = 0.02
# Share of a joint's effort limit that the gravity torque at the initial posture may
# take before a warning.
GRAVITY_SHARE_WARN = 0.8
# An angle this far outside its limit still counts as within (the degree values of a
# params file, rounded) [rad].
LIMIT_TOLERANCE = 1e-9

ERR_POSTURE = (
    "joint {joint!r} starts at {value:.3f} deg, outside its limits [{lo:.3f}, {hi:.3f}] deg; "
    "choose an angle within them"
)
WARN_SINGULAR = (
    "the initial posture is near a singularity of the {task} task: the smallest singular "
    "value of its Jacobian is {sigma:.4f} (below {limit}), and the joint speeds a task "
    "speed needs grow as its inverse: choose initial_joint_angles_deg farther from it"
)
WARN_GRAVITY = (
    "holding the initial posture takes {tau:.1f} Nm of gravity torque at joint {joint!r}, "
    "{share:.0%} of its effort limit {limit:.1f} Nm: little is left for the task; choose a "
    "posture that loads it less"
)


def posture_refusal(model: RobotModel, q0_deg) -> str | None:
    """Why the initial angles ``q0_deg`` (m,) [deg] cannot be the start (a joint outside
    its URDF limits), or None. A continuous joint has none."""
    q0 = np.deg2rad(np.asarray(q0_deg, dtype=float))
    for name, q, lo, hi in zip(model.joint_names, q0, model.lower_limits, model.upper_limits):
        if q < lo - LIMIT_TOLERANCE or q > hi + LIMIT_TOLERANCE:
            return ERR_POSTURE.format(
                joint=name, value=math.degrees(q), lo=math.degrees(lo), hi=math.degrees(hi)
            )
    return None


def task_jacobian(model: RobotModel, q: np.ndarray, task: str) -> np.ndarray:
    """The task's Jacobian (l, m) at ``q`` as far as its conditioning goes: the point's
    x-y rows for the polar task (its Jacobian is these rows, turned and scaled by 1/r),
    the point's for position, point and orientation for pose."""
    t = model.evaluate(q, np.zeros(model.m))
    if task == "polar":
        return t.J[:2]
    if task == "position":
        return t.J
    return np.vstack([t.J, t.J_w])


def setup_warnings(model: RobotModel, p: dict) -> list[str]:
    """The warnings of the controller's parameters ``p`` (the shared ones, ``task``,
    ``gravity_compensation``, ``torque_limits``) on ``model`` at the initial posture."""
    out = []
    q0 = np.deg2rad(np.asarray(p["initial_joint_angles_deg"], dtype=float))
    task = p.get("task", "polar")
    sigma = np.linalg.svd(task_jacobian(model, q0, task), compute_uv=False)
    if sigma.min() < SINGULAR_VALUE_WARN:
        out.append(WARN_SINGULAR.format(task=task, sigma=sigma.min(), limit=SINGULAR_VALUE_WARN))
    if p.get("gravity_compensation", True):
        g = model.evaluate(q0, np.zeros(model.m)).h  # at rest: gravity alone
        limits = np.asarray(p.get("torque_limits") or model.effort_limits, dtype=float)
        for name, tau, limit in zip(model.joint_names, g, limits):
            if limit > 0 and abs(tau) > GRAVITY_SHARE_WARN * limit:
                out.append(
                    WARN_GRAVITY.format(
                        tau=abs(tau), joint=name, share=abs(tau) / limit, limit=limit
                    )
                )
    return out
