"""``ric scenario new``, stage 1: the arm of a URDF as a scenario drives it: the controlled
joints (the movable joints on the chain from the root to the end-effector; every other
movable joint, a gripper's, held), its model (the controller's, Pinocchio), its limits;
and the kinematics the later stages share (the task's rows of the Jacobian, the distance
to the joint limits). :class:`ScenarioError` is what every stage refuses with."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ric_controller.model import RobotModel
from ric_msgs_py.robot import MOVABLE, PACKAGE_ROOT, PYBULLET_DATA, resolve_urdf_path, urdf_text

TASK_DIMS = {"position": 3, "pose": 6}
ERR_LINK = "--ee {link!r} is no link of {urdf}; links: {links}"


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


def kinematics(arm: Arm, q: np.ndarray):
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
