"""Robots as folders of ``config/robots/``, one per arm (as a model folder of MuJoCo
Menagerie): a ``robot.yaml`` (its URDF, or where the URDF comes from, with the package's
version, the file's sha256 and its licence; the base and tip frames; a nominal posture and
per-joint defaults by joint name) and a README. A scenario names a robot by its folder's
name (``urdf_path: iiwa``); :func:`ric_msgs_py.robot.resolve_urdf_path` reads the folder's
``robot.yaml`` through :func:`load_robot`. No ROS here."""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml  # type: ignore[import-untyped]  # (no stubs in the venv)

from . import urdf_files

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
ROBOT_DIR = PACKAGE_ROOT / "config" / "robots"
ROBOT_FILE = "robot.yaml"
# A urdf_path that is a robot's name (a folder of ROBOT_DIR), not a path.
_ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]+")
# A URDF path that starts so is looked up in the pybullet_data package pybullet installs
# (kuka_iiwa/model.urdf, franka_panda/panda.urdf, ...).
PYBULLET_DATA = "pybullet_data/"
ERR_ROBOT = "robot {name!r} ({folder}): {reason}"
DEFAULT_ROBOT = "planar4"  # the paper's arm: an empty urdf_path


@dataclass(frozen=True)
class RobotFolder:
    """A robot of ``config/robots/<name>/``, as its ``robot.yaml`` describes it.

    Attributes:
        name: the folder's name (what a scenario's ``urdf_path`` names).
        folder: the folder.
        urdf: where its URDF is, as ``urdf_path`` would name it: a file of the folder
            (relative to it), ``pybullet_data/…`` or ``package://…``.
        description: one line: what arm this is.
        base, tip: the frames (URDF links) of its base and of its end-effector.
        controlled_joints: the joints the controller drives, in order; (): every revolute
            or continuous joint that mimics none (:func:`controlled_joints`).
        posture_deg: {controlled joint: angle [deg]}, a nominal posture inside the limits.
        joints: {joint: {parameter: value}}, per-joint defaults the project has for this
            arm (friction [Nms/rad], M_j_des [kg m²], B_j_des [Nms/rad], K_j_des [Nm/rad],
            weight), by joint name.
        source: where the URDF comes from: ``package`` (the PyPI package or "this project"),
            ``version``, ``file``, ``sha256`` of that file as shipped, ``upstream``.
        licence: ``name`` (SPDX where the file says one), ``file`` (the package's file that
            says it, named as ``urdf``), ``says`` (the words of that file that say it).
    """

    name: str
    folder: Path
    urdf: str
    description: str
    base: str
    tip: str
    controlled_joints: tuple = ()
    posture_deg: dict = field(default_factory=dict)
    joints: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    licence: dict = field(default_factory=dict)

    def resolve(self, name: str) -> str:
        """The absolute path of a file this robot's yaml names (``urdf``, the licence's
        ``file``): ``pybullet_data/…``, ``package://…``, ``file://…``, or a path relative
        to the folder; ValueError when it is no file."""
        return resolve_file(name, str(self.folder))

    def urdf_file(self) -> str:
        """The absolute path of its URDF."""
        return self.resolve(self.urdf)


def robot_names(folder: Path = ROBOT_DIR) -> tuple[str, ...]:
    """The robots on disk: every folder of ``folder`` with a robot.yaml, sorted."""
    return tuple(sorted(p.parent.name for p in folder.glob(f"*/{ROBOT_FILE}")))


def is_robot_name(value: str, folder: Path = ROBOT_DIR) -> bool:
    """Whether a ``urdf_path`` value names a robot folder (not a file)."""
    return bool(_ROBOT_NAME.fullmatch(value)) and (folder / value / ROBOT_FILE).is_file()


def load_robot(name: str, folder: Path = ROBOT_DIR) -> RobotFolder:
    """The robot of ``folder/name/robot.yaml``; ValueError naming what is missing."""
    root = folder / name
    path = root / ROBOT_FILE

    def fail(reason: str):
        return ValueError(ERR_ROBOT.format(name=name, folder=root, reason=reason))

    if not path.is_file():
        raise fail(f"no {ROBOT_FILE}; robots: {', '.join(robot_names(folder))}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise fail(f"{ROBOT_FILE} is no YAML: {exc}") from None
    if not isinstance(data, dict):
        raise fail(f"{ROBOT_FILE} is no mapping")
    missing = [k for k in ("urdf", "description", "frames", "source", "licence") if k not in data]
    frames = data.get("frames") or {}
    missing += [f"frames.{k}" for k in ("base", "tip") if k not in frames]
    if missing:
        raise fail(f"{ROBOT_FILE} lacks {', '.join(missing)}")
    return RobotFolder(
        name=name,
        folder=root,
        urdf=str(data["urdf"]),
        description=str(data["description"]),
        base=str(frames["base"]),
        tip=str(frames["tip"]),
        controlled_joints=tuple(data.get("controlled_joints") or ()),
        posture_deg={str(k): float(v) for k, v in (data.get("posture_deg") or {}).items()},
        joints={str(k): dict(v) for k, v in (data.get("joints") or {}).items()},
        source=dict(data["source"]),
        licence=dict(data["licence"]),
    )


def file_sha256(path: str) -> str:
    """The sha256 of a file's bytes, hex (a robot's ``source.sha256``)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def pybullet_data_file(path: str) -> str:
    """The file ``pybullet_data/<rest>`` names inside the pybullet_data package."""
    import pybullet_data

    return os.path.join(pybullet_data.getDataPath(), path[len(PYBULLET_DATA) :])


def resolve_file(path: str, base: str) -> str:
    """``path`` (``package://``, ``file://``, ``pybullet_data/…``) as
    :func:`ric_msgs_py.robot.resolve_urdf_path` resolves it, a relative path from ``base``."""
    if path.startswith((urdf_files.PACKAGE_SCHEME, urdf_files.FILE_SCHEME)):
        return urdf_files.resolve_file(path, base)
    resolved = (
        pybullet_data_file(path) if path.startswith(PYBULLET_DATA) else os.path.join(base, path)
    )
    if not os.path.isfile(resolved):
        raise ValueError(urdf_files.ERR_NO_FILE.format(path=resolved))
    return os.path.abspath(resolved)
