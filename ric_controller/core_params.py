"""The controller core's parameters: what they must satisfy together and what they give.

The node checks each parameter against its schema (``parameters.yaml``); here is what the
schema cannot say alone: the target impedance's length per task and its defaults
(:data:`TASK_GAINS`), the null space ``ric`` and ``consistent`` need, the trajectory that
goes with a task, the circle's geometry, the gains the law takes (:func:`gains_from`), the
task (:func:`make_task`) and the defaults computed at start (:func:`computed_defaults`).
No ROS here.
"""

from __future__ import annotations

import numpy as np

from .law import Gains
from .model import RobotModel
from .pose_task import PoseTask
from .task import CartesianTask, PolarTask
from .trajectory import CircleTrajectory

GAIN_PARAMS = ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des", "weight")
TASKS = ("polar", "position", "pose")
TRAJECTORIES = ("crank", "circle", "hold")
# The target impedance's defaults per task (diagonals per task coordinate). polar: the
# paper's. position: 2 kg, 800 N/m, critically damped (80 Ns/m; 20 rad/s); pose: that and,
# per rotation axis, 0.05 kg m², 30 Nm/rad, critically damped (2.45 Nms/rad; 24.5 rad/s).
TASK_GAINS = {
    "polar": {"M_e": [2.25e-3, 0.1], "B_e": [0.45, 2.0], "K_e": [22.5, 10.0]},
    "position": {"M_e": [2.0] * 3, "B_e": [80.0] * 3, "K_e": [800.0] * 3},
    "pose": {
        "M_e": [2.0] * 3 + [0.05] * 3,
        "B_e": [80.0] * 3 + [2.45] * 3,
        "K_e": [800.0] * 3 + [30.0] * 3,
    },
}
TASK_DIM = {"polar": 2, "position": 3, "pose": 6}
ERR_GAIN_LENGTH = "needs {l} values (one per coordinate of the {task} task: {labels}), got {n}"
ERR_TRAJECTORY = (
    "{kind!r} does not go with task {task!r} (crank: polar; circle, hold: position or pose)"
)
ERR_USE_TORQUE = (
    "ft.use_torque needs task 'pose': a {task!r} task has no rotation to answer a moment with"
)
# l >= m: J (l x m) has no null space, so the joint impedance has nowhere to act: ric's
# projector (eq. 16) and the consistent one are zero in exact arithmetic, and what the
# damped inverses leave of them only disturbs the task.
ERR_NO_NULL_SPACE = (
    "{mode} needs a null space: the {task} task has l = {l} coordinates and the arm m = {m} "
    "controlled joints, so no joint motion leaves the task alone and the joint impedance "
    "has nowhere to act; use mode conventional, a task of fewer coordinates (position), "
    "or control more joints"
)


def task_gain(p: dict, name: str) -> list:
    """``M_e``, ``B_e`` or ``K_e`` of ``p``, or the task's default when it is []."""
    return p[name] or TASK_GAINS[p["task"]][name]


def gains_from(p: dict) -> Gains:
    """The law's gains from the parameters ``p`` (diagonals; ValueError if not valid)."""
    return Gains.from_diagonals(
        task_gain(p, "M_e"),
        task_gain(p, "B_e"),
        task_gain(p, "K_e"),
        p["M_j_des"],
        p["B_j_des"],
        p["K_j_des"],
        p["weight"],
        mode=p["mode"],
        damping=p["singularity_damping"],
    )


def make_task(model: RobotModel, p: dict):
    """The task ``p["task"]`` names: PolarTask about the crank centre, CartesianTask(3) or
    PoseTask."""
    kind = p["task"]
    if kind == "polar":
        return PolarTask(crank_centre(model, p))
    return CartesianTask(3) if kind == "position" else PoseTask()


def check_params(specs: dict, p: dict) -> list[tuple[str, str]]:
    """Every (parameter, reason) that makes ``p`` unusable, ``specs`` {name: ParamSpec}
    being the controller's own; ``gains`` stands for a reason that concerns the gains
    together (its text names the matrix)."""
    errors = [(name, reason) for name, spec in specs.items() if (reason := spec.check(p[name]))]
    if errors:
        return errors
    task, l = p["task"], TASK_DIM[p["task"]]
    for name in ("M_e", "B_e", "K_e"):
        if p[name] and len(p[name]) != l:
            errors.append(
                (
                    name,
                    ERR_GAIN_LENGTH.format(
                        l=l, task=task, labels=", ".join(TASK_LABELS[task]), n=len(p[name])
                    ),
                )
            )
    m = len(p["weight"])
    if p["mode"] in ("ric", "consistent") and l >= m:
        errors.append(("mode", ERR_NO_NULL_SPACE.format(mode=p["mode"], task=task, l=l, m=m)))
    if p.get("ft.use_torque") and task != "pose":
        errors.append(("ft.use_torque", ERR_USE_TORQUE.format(task=task)))
    kind = p["trajectory.kind"]
    if (kind == "crank") != (task == "polar"):
        errors.append(("trajectory.kind", ERR_TRAJECTORY.format(kind=kind, task=task)))
    elif kind == "circle":
        try:
            CircleTrajectory(np.zeros(3), p["circle.centre_offset"], p["circle.normal"])
        except ValueError as exc:
            name = "circle.normal" if "circle.normal must" in str(exc) else "circle.centre_offset"
            errors.append((name, str(exc)))
    if not errors:
        try:
            gains_from(p)
        except ValueError as exc:
            errors += [("gains", e) for e in str(exc).split("; ")]
    return errors


TASK_LABELS = {"polar": PolarTask.labels, "position": ("x", "y", "z"), "pose": PoseTask.labels}


def crank_centre(model: RobotModel, p: dict) -> np.ndarray:
    """The crank centre (2,) [m], world frame: ``crank.centre``, or when unset the initial
    end-effector position + (radius, 0), so the end-effector starts at crank angle π."""
    if p["crank.centre"]:
        return np.array(p["crank.centre"])
    q0 = np.deg2rad(p["initial_joint_angles_deg"])
    p0 = model.evaluate(q0, np.zeros(model.m)).p
    return p0[:2] + np.array([p["crank.radius"], 0.0])


def computed_defaults(model: RobotModel, p: dict) -> dict:
    """The values of the parameters whose default is computed at start."""
    return {
        "crank.centre": crank_centre(model, p),
        "q_d_deg": p["initial_joint_angles_deg"],
        "torque_limits": model.effort_limits,
        **{name: task_gain(p, name) for name in ("M_e", "B_e", "K_e")},
    }
