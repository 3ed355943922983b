"""Robots as folders of ``config/robots/``, one per arm (as a model folder of MuJoCo
Menagerie): a ``robot.yaml`` (its URDF, or where the URDF comes from, with the package's
version, the file's sha256 and its licence; the base and tip frames; a nominal posture and
per-joint defaults by joint name) and a README. A scenario names a robot by its folder's
name (``urdf_path: iiwa``); :func:`resolve_urdf_path` reads the folder's ``robot.yaml``
through :func:`load_robot`.

Which folder gives an arm its defaults is one rule, :func:`folder_of` (a name, or the
file of a folder's URDF); :func:`folder_default` is what it gives a parameter (the
shared schema's rule ``robot_folder``: the tip, the posture, the friction), and
:func:`crank_default` what the crank environment folder gives ``crank.radius``. No ROS
here."""

from __future__ import annotations

import hashlib
import os
import re
import xml.etree.ElementTree as ET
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
ERR_URDF = "no URDF file {path!r} (resolved to {resolved!r})"
DEFAULT_ROBOT = "planar4"  # the paper's arm: an empty urdf_path
ENVIRONMENT_DIR = PACKAGE_ROOT / "config" / "environments"
# The environment folder whose crank gives crank.radius its default (a shared parameter:
# the controller, which knows no environment, and the simulator must agree on it).
CRANK_ENVIRONMENT = "crank"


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


def package_urdf() -> str:
    """The paper's planar arm, shipped with the package (robot ``planar4``)."""
    return load_robot(DEFAULT_ROBOT).urdf_file()


def resolve_urdf_path(path: str) -> str:
    """The file a ``urdf_path`` parameter names: "" → the planar arm (robot ``planar4``);
    a robot's name (a folder of ``config/robots/``: ``iiwa``, ``panda``) → the URDF its
    ``robot.yaml`` names; ``package://pkg/…`` → in the description package ``pkg``, found
    as ROS finds it (AMENT_PREFIX_PATH, ROS_PACKAGE_PATH, :mod:`ric_msgs_py.urdf_files`),
    ``file://…`` → that file; ``pybullet_data/…`` → inside the pybullet_data package; a
    relative path → from the working directory, else from the package root (so a
    scenario's ``config/robots/…`` works from anywhere)."""
    if not path:
        return package_urdf()
    if is_robot_name(path) and not os.path.exists(path):
        try:
            return load_robot(path).urdf_file()
        except ValueError as exc:
            raise ValueError(f"urdf_path {path!r}: {exc}") from None
    if path.startswith((urdf_files.PACKAGE_SCHEME, urdf_files.FILE_SCHEME)):
        try:
            return urdf_files.resolve_file(path, os.getcwd())
        except ValueError as exc:
            raise ValueError(f"urdf_path {path!r}: {exc}") from None
    if path.startswith(PYBULLET_DATA):
        resolved = pybullet_data_file(path)
    elif os.path.isabs(path) or os.path.exists(path):
        resolved = os.path.abspath(path)
    else:
        resolved = str(PACKAGE_ROOT / path)
    if not os.path.isfile(resolved):
        raise ValueError(ERR_URDF.format(path=path, resolved=resolved))
    return resolved


# -- the defaults a robot folder gives an arm's parameters -----------------------------


def folder_of(urdf_path: str) -> RobotFolder | None:
    """The robot folder a ``urdf_path`` parameter names: the one rule by which both nodes
    and a run's configuration take an arm's defaults from its folder. "" → the default
    robot (planar4); a robot's name → its folder; a file (a path, ``package://``,
    ``file://``, ``pybullet_data/…``) → the folder whose URDF is that file (symbolic links
    followed); None for a file no folder has, or one that does not resolve (the URDF's
    own check says why)."""
    if not urdf_path:
        return load_robot(DEFAULT_ROBOT)
    if is_robot_name(urdf_path) and not os.path.exists(urdf_path):
        return load_robot(urdf_path)
    try:
        target = os.path.realpath(resolve_urdf_path(urdf_path))
    except ValueError:
        return None
    for name in robot_names():
        folder = load_robot(name)
        try:
            path = folder.urdf_file()
        except ValueError:  # a package this machine lacks: not this arm
            continue
        if os.path.realpath(path) == target:
            return folder
    return None


def robot_of(urdf_path: str) -> str:
    """The name of the robot folder a ``urdf_path`` names (:func:`folder_of`), "" for a
    URDF of no folder."""
    folder = folder_of(urdf_path)
    return "" if folder is None else folder.name


# What each key of a robot folder gives (the rule ``robot_folder`` of
# ric_msgs_py/shared_parameters.yaml): the parameter's default, as robot.yaml says it.
FOLDER_KEYS = {
    "tip": "frames.tip",
    "posture_deg": "posture_deg",
    "friction": "joints.<joint>.friction",
}


def folder_default(
    folder: RobotFolder | None, key: str, joints: tuple[str, ...], urdf_path: str = ""
) -> dict:
    """The ParamSpec fields (:func:`ric_msgs_py.params.load_schema`'s rules) of the
    default the robot folder ``folder`` gives for ``key`` (:data:`FOLDER_KEYS`) to an arm
    whose controlled joints are ``joints`` (in their order): ``{"default": value,
    "source": where it comes from}``, or ``{"required": why}`` where it gives none (no
    folder: a URDF ``urdf_path`` of none; a joint it lacks; a per-joint friction that is
    not one value, which the scalar ``friction`` cannot hold): a value must then be given.

    ``tip``: ``frames.tip`` (str); ``posture_deg``: (m,) [deg] by joint name;
    ``friction``: the one friction [Nms/rad] of every controlled joint."""
    what = FOLDER_KEYS[key]
    if folder is None:
        return {
            "required": f"none given, and no robot folder of config/robots/ has the URDF "
            f"{urdf_path!r} to take its {what} from"
        }
    source = f"robot {folder.name}'s {what}"
    if key == "tip":
        return {"default": folder.tip, "source": source}
    if key == "posture_deg":
        missing = [j for j in joints if j not in folder.posture_deg]
        if missing:
            return {
                "required": f"none given, and robot {folder.name!r}'s posture_deg lacks "
                + ", ".join(missing)
            }
        return {"default": [folder.posture_deg[j] for j in joints], "source": source}
    missing = [j for j in joints if "friction" not in folder.joints.get(j, {})]
    if missing:
        return {
            "required": f"none given, and robot {folder.name} gives none for " + ", ".join(missing)
        }
    values = sorted({float(folder.joints[j]["friction"]) for j in joints})
    if len(values) != 1:
        return {
            "required": f"none given, and robot {folder.name!r}'s joints.<joint>.friction "
            f"are {values}, not one value for every controlled joint"
        }
    return {"default": values[0], "source": source}


def crank_nominal(urdf: str) -> tuple[float, float]:
    """(radius [m], inertia [kg m²]) the crank URDF ``urdf`` (a file) is written for: the
    x offset of its ``crank_handle_joint`` and the ``izz`` of its ``crank_link``;
    ValueError without them."""
    root = ET.parse(urdf).getroot()
    handle = root.find("joint[@name='crank_handle_joint']/origin")
    inertia = root.find("link[@name='crank_link']/inertial/inertia")
    if handle is None or inertia is None:
        raise ValueError(
            f"the crank URDF {urdf} needs crank_link's inertia and crank_handle_joint's origin"
        )
    return float(handle.get("xyz", "0").split()[0]), float(inertia.get("izz", "0"))


def crank_default(key: str) -> dict:
    """The ParamSpec fields of the default the environment folder
    :data:`CRANK_ENVIRONMENT` gives ``key`` (``radius``): its crank URDF's nominal value
    (:func:`crank_nominal`), and where it comes from."""
    root = ENVIRONMENT_DIR / CRANK_ENVIRONMENT
    data = yaml.safe_load((root / "environment.yaml").read_text()) or {}
    radius, inertia = crank_nominal(str(root / data["urdf"]))
    value = {"radius": radius, "inertia": inertia}[key]
    return {
        "default": value,
        "source": f"environment {CRANK_ENVIRONMENT}'s {data['urdf']}, "
        + {"radius": "its handle's offset", "inertia": "its crank_link's izz"}[key],
    }
