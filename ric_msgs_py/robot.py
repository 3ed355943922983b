"""The arm a scenario names, read the same way by both nodes: the URDF (its path resolved,
its mesh paths made absolute, an optional spherical probe added behind the end-effector),
the joints the controller drives and those held still, and the parameters that say so.

A scenario names its robot by the name of its folder of ``config/robots/``
(``urdf_path: iiwa``, :mod:`ric_msgs_py.robot_folders`); :func:`resolve_urdf_path` reads
the folder's ``robot.yaml`` for the URDF.

Both the simulator (pybullet) and the controller (Pinocchio) build their model from
:func:`urdf_text`, so the two see the same links, the same probe and the same joints; the
tests compare their M and h. No rclpy here beyond the parameter specs.
"""

from __future__ import annotations

import functools
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from . import robot_folders, urdf_files
from .params import load_schema
from .robot_folders import ERR_URDF as ERR_URDF  # (re-exported: the arm's URDF, as named)
from .robot_folders import PACKAGE_ROOT as PACKAGE_ROOT
from .robot_folders import PYBULLET_DATA as PYBULLET_DATA
from .robot_folders import package_urdf as package_urdf
from .robot_folders import resolve_urdf_path

PROBE_LINK = "ric_probe"
PROBE_JOINT = "ric_probe_joint"
MOVABLE = ("revolute", "continuous", "prismatic")

ERR_PARENT = "probe.parent_link {link!r} is no link of the URDF; links: {links}"
ERR_JOINTS = "controlled_joints: {name!r} is no movable joint of the URDF; movable: {movable}"
ERR_REPEAT = "controlled_joints names {name!r} twice"
ERR_PARSE = "URDF {path!r} is no XML: {reason}"
ERR_MIMIC = (
    "controlled_joints: {name!r} mimics {master!r} (a <mimic> joint follows its master); "
    "it cannot be controlled"
)
ERR_MIMIC_MASTER = (
    "joint {name!r} mimics {master!r}, which is controlled: a held joint cannot follow a "
    "moving one; control neither, or make {name!r} fixed"
)
ERR_TYPE = "controlled_joints: {name!r} is a {kind} joint; the controller drives revolute joints"


@dataclass(frozen=True)
class Probe:
    """A rigid sphere fixed behind a link (a tool tip that touches things), joined by the
    fixed joint ``ric_probe_joint`` whose reaction the simulator's F/T sensor measures.

    Attributes:
        parent_link: the link it is fixed to.
        offset: (3,) the sphere's centre in the parent link's frame [m].
        radius: [m]; mass: [kg] (a solid sphere's inertia).
    """

    parent_link: str
    offset: tuple = (0.0, 0.0, 0.05)
    radius: float = 0.02
    mass: float = 0.1


def _probe_xml(probe: Probe) -> str:
    i = 0.4 * probe.mass * probe.radius**2  # solid sphere
    x, y, z = (float(v) for v in probe.offset)
    r = probe.radius
    return f"""
  <joint name="{PROBE_JOINT}" type="fixed">
    <parent link="{probe.parent_link}"/><child link="{PROBE_LINK}"/>
    <origin xyz="{x} {y} {z}" rpy="0 0 0"/>
  </joint>
  <link name="{PROBE_LINK}">
    <inertial><origin xyz="0 0 0"/><mass value="{probe.mass}"/>
      <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial>
    <visual><geometry><sphere radius="{r}"/></geometry></visual>
    <collision><geometry><sphere radius="{r}"/></geometry></collision>
  </link>
"""


def urdf_text(path: str, probe: Probe | None = None) -> str:
    """The URDF both nodes load: the file at ``path`` (resolved as
    :func:`resolve_urdf_path`), its meshes' paths absolute (``package://`` found as ROS
    finds it, :mod:`ric_msgs_py.urdf_files`), a zero ``<inertial>`` in every link without
    one, and the probe link added. ValueError naming a mesh that is not found, a joint
    that moves no mass, a file that is no XML."""
    resolved = resolve_urdf_path(path)
    text = Path(resolved).read_text()
    try:
        text = urdf_files.absolute_meshes(text, os.path.dirname(resolved))
        text = urdf_files.explicit_inertials(text)
    except ET.ParseError as exc:
        raise ValueError(ERR_PARSE.format(path=resolved, reason=exc)) from None
    except ValueError as exc:
        raise ValueError(f"URDF {resolved!r}: {exc}") from None
    for joint in urdf_files.massless_joints(text):
        raise ValueError(f"URDF {resolved!r}: " + urdf_files.ERR_MASSLESS.format(joint=joint))
    if probe is None:
        return text
    links = link_names(text)
    if probe.parent_link not in links:
        raise ValueError(ERR_PARENT.format(link=probe.parent_link, links=links))
    end = text.rindex("</robot>")
    return text[:end] + _probe_xml(probe) + text[end:]


def link_names(text: str) -> list[str]:
    return [e.get("name", "") for e in ET.fromstring(text).iter("link")]


def movable_joints(text: str) -> list[tuple[str, str]]:
    """(name, type) of every joint that is not fixed, in the URDF's order."""
    return [(j.name, j.kind) for j in joint_table(text).values()]


@dataclass(frozen=True)
class Joint:
    """A movable joint of a URDF.

    Attributes:
        name, kind: its name and type (revolute, continuous, prismatic).
        lower, upper: its position limits [rad] or [m]; -inf, inf for a continuous joint.
        effort: its effort limit [Nm] or [N] (0 when the URDF gives none).
        mimic: (master joint, multiplier, offset) of a ``<mimic>`` joint, else None.
    """

    name: str
    kind: str
    lower: float
    upper: float
    effort: float
    mimic: tuple[str, float, float] | None = None


def joint_table(text: str) -> dict[str, Joint]:
    """{name: :class:`Joint`} of every movable joint of the URDF ``text``, in its order."""
    out = {}
    for e in ET.fromstring(text).iter("joint"):
        kind = e.get("type", "")
        if kind not in MOVABLE:
            continue
        limit = e.find("limit")
        attrs = limit.attrib if limit is not None else {}
        lower, upper = float(attrs.get("lower", 0.0)), float(attrs.get("upper", 0.0))
        if kind == "continuous":
            lower, upper = -math.inf, math.inf
        mimic = e.find("mimic")
        out[e.get("name", "")] = Joint(
            e.get("name", ""),
            kind,
            lower,
            upper,
            float(attrs.get("effort", 0.0)),
            None
            if mimic is None
            else (
                mimic.get("joint", ""),
                float(mimic.get("multiplier", "1")),
                float(mimic.get("offset", "0")),
            ),
        )
    return out


def controlled_joints(text: str, requested) -> tuple[str, ...]:
    """The joints the controller drives: ``requested`` (names, in their order), or when
    empty every revolute (or continuous) joint of the URDF that mimics none. The other
    movable joints are held (:func:`held_positions`). A mimic joint is never controlled:
    it follows its master."""
    table = joint_table(text)
    movable = {n: j.kind for n, j in table.items()}
    if not requested:
        return tuple(
            n for n, j in table.items() if j.kind in ("revolute", "continuous") and not j.mimic
        )
    seen = set()
    for name in requested:
        if name not in movable:
            raise ValueError(ERR_JOINTS.format(name=name, movable=list(movable)))
        if name in seen:
            raise ValueError(ERR_REPEAT.format(name=name))
        mimic = table[name].mimic
        if mimic is not None:
            raise ValueError(ERR_MIMIC.format(name=name, master=mimic[0]))
        if movable[name] == "prismatic":
            raise ValueError(ERR_TYPE.format(name=name, kind="prismatic"))
        seen.add(name)
    return tuple(requested)


def held_positions(text: str, controlled) -> dict[str, float]:
    """{name: position} of every movable joint not in ``controlled``, in the URDF's order:
    where both nodes hold it (the simulator by a stiff position hold, the controller's
    model locked there): 0 clipped into its limits; a ``<mimic>`` joint at multiplier x
    its master's position + offset (its master held too: ValueError naming it
    otherwise)."""
    table = joint_table(text)
    out = {}
    for name, j in table.items():
        if name not in controlled:
            out[name] = min(max(0.0, j.lower), j.upper) if j.lower <= j.upper else 0.0
    for name, j in table.items():
        if j.mimic is None or name in controlled:
            continue
        master, k, offset = j.mimic
        if master in controlled:
            raise ValueError(ERR_MIMIC_MASTER.format(name=name, master=master))
        out[name] = k * out.get(master, 0.0) + offset
    return out


def probe_from_params(p: dict) -> Probe | None:
    """The probe the shared parameters ``p`` describe, or None (``probe.parent_link``
    empty)."""
    if not p["probe.parent_link"]:
        return None
    return Probe(
        p["probe.parent_link"], tuple(p["probe.offset"]), p["probe.radius"], p["probe.mass"]
    )


def robot_text(p: dict) -> str:
    """The URDF text of the shared parameters ``p`` (ValueError naming what is wrong)."""
    return urdf_text(p["urdf_path"], probe_from_params(p))


# The parameters both nodes declare with the same values (a params file's /** section, or
# both nodes' sections): the arm and its place in the world, as the schema says.
SHARED_SCHEMA = Path(__file__).with_name("shared_parameters.yaml")
# The shared parameters that say which arm it is, and so which robot folder gives the
# others their defaults (the rule robot_folder): their defaults are the schema's own.
ARM_PARAMS = (
    "urdf_path",
    "controlled_joints",
    "probe.parent_link",
    "probe.offset",
    "probe.radius",
    "probe.mass",
)


@functools.cache
def shared_specs(urdf_path: str | None = None, joints: tuple[str, ...] = ()) -> tuple:
    """The shared parameters' specs (:data:`SHARED_SCHEMA`) for the arm of ``urdf_path``
    whose controlled joints are ``joints``: the defaults of the schema's rule
    ``robot_folder`` those of the robot folder ``urdf_path`` names
    (:func:`ric_msgs_py.robot_folders.folder_of`, :func:`~ric_msgs_py.robot_folders.folder_default`;
    none for a URDF of no folder: such a parameter must be given, ParamSpec.required),
    ``crank_folder``'s those of the crank environment folder. ``urdf_path`` None (no
    arm named: the tables, ``--help``): the default robot's, its joints those of its
    posture. Both nodes and a run's configuration take them so (:func:`arm_specs`)."""
    folder: robot_folders.RobotFolder | None
    if urdf_path is None:
        folder = robot_folders.load_robot(robot_folders.DEFAULT_ROBOT)
        joints = tuple(folder.posture_deg)
    else:
        folder = robot_folders.folder_of(urdf_path)

    def robot_folder(name, m, key):
        return robot_folders.folder_default(folder, key, tuple(joints), urdf_path or "")

    def crank_folder(name, m, key):
        return robot_folders.crank_default(key)

    rules = {"robot_folder": robot_folder, "crank_folder": crank_folder}
    return load_schema(SHARED_SCHEMA, rules=rules)


def arm_specs(given: dict) -> tuple:
    """The shared parameters' specs for the arm the values ``given`` name ({name: value}
    of at least :data:`ARM_PARAMS`, as a node declared them): :func:`shared_specs` for its
    ``urdf_path`` and its controlled joints (:func:`controlled_joints` of its URDF, probe
    included). ValueError naming what is wrong with the URDF or the joints."""
    p = {s.name: s.default for s in SHARED_PARAMS if s.name in ARM_PARAMS}
    p.update({k: given[k] for k in ARM_PARAMS if k in given})
    return shared_specs(p["urdf_path"], arm_joints(p))


def folder_joints(urdf_path: str) -> list[str]:
    """The ``controlled_joints`` of the robot folder ``urdf_path`` names (robot.yaml's;
    [] for none, or no folder)."""
    folder = robot_folders.folder_of(urdf_path)
    return [] if folder is None else list(folder.controlled_joints)


def arm_joints(p: dict) -> tuple[str, ...]:
    """The joints the controller drives on the arm the shared parameters ``p`` name
    (:func:`controlled_joints`): ``controlled_joints`` as given, where empty its robot
    folder's (:func:`folder_joints`), where that is empty every revolute joint of the URDF
    that mimics none. ValueError naming what is wrong."""
    requested = list(p.get("controlled_joints") or []) or folder_joints(p["urdf_path"])
    return controlled_joints(robot_text(p), requested)


def arm_param_at_fault(exc: Exception) -> str:
    """The parameter of :data:`ARM_PARAMS` a URDF's or the joints' error ``exc`` is about."""
    why = str(exc)
    if "probe.parent_link" in why:
        return "probe.parent_link"
    return "controlled_joints" if "controlled_joints" in why or "mimics" in why else "urdf_path"


def shared_values(declare_specs) -> dict:
    """{name: value} of every shared parameter, as a node declares them: first the arm's
    (:data:`ARM_PARAMS`), then the others with the defaults of that arm's robot folder
    (:func:`arm_specs`). ``declare_specs(specs)`` gives the values of ``specs`` ({name:
    value}: a node declaring them, :func:`ric_msgs_py.params.declare`, or a params file
    read as a node would, run_config.declared_values); it raises ParameterConfigError
    naming a parameter of the arm's folder given no value where the folder has none.
    Raises ParameterConfigError naming the arm's parameter at fault."""
    from .params import ParameterConfigError

    values = declare_specs([s for s in SHARED_PARAMS if s.name in ARM_PARAMS])
    if not values["controlled_joints"]:  # the folder's, which fill_defaults then declares
        values["controlled_joints"] = folder_joints(values["urdf_path"])
    try:
        specs = arm_specs(values)
    except (ValueError, OSError, ET.ParseError) as exc:
        raise ParameterConfigError(arm_param_at_fault(exc), str(exc)) from None
    values.update(declare_specs([s for s in specs if s.name not in ARM_PARAMS]))
    return {s.name: values[s.name] for s in specs}  # in the schema's order


SHARED_PARAMS = shared_specs()


def joint_maps_of(given: dict) -> dict[str, tuple[list[float], list[str]]]:
    """The per-joint parameters (:data:`~ric_msgs_py.params.PER_JOINT_PARAMS`) that a
    node's params file or command line gives as maps by joint name, as the arrays the node
    declares: {parameter: (its values in the order of the controlled joints of the arm
    ``given`` names (``urdf_path``, ``controlled_joints``, the probe), the names of
    ``given`` that carry the map)}. ``given``: {dotted name: value}, every value the node
    was given (rclpy sees ``weight: {joint1: ..}`` as ``weight.joint1``, ...). Raises
    ParameterConfigError naming the parameter and the joint for a map that names a joint
    the arm does not control or misses one, or a parameter given both ways."""
    from .params import PER_JOINT_PARAMS, ParameterConfigError, joint_map_values

    maps: dict[str, dict] = {}
    for key, value in given.items():
        head, dot, joint = key.partition(".")
        if dot and head in PER_JOINT_PARAMS and "." not in joint:
            maps.setdefault(head, {})[joint] = value
    if not maps:
        return {}
    shared = {s.name: given.get(s.name, s.default) for s in SHARED_PARAMS}
    shared = {k: list(v) if isinstance(v, tuple) else v for k, v in shared.items()}
    try:
        joints = arm_joints(shared)
    except (ValueError, OSError, ET.ParseError) as exc:
        raise ParameterConfigError(next(iter(maps)), f"its map by joint name: {exc}") from None
    out = {}
    for name, values in maps.items():
        if name in given:
            raise ParameterConfigError(name, "given both as an array and as a map by joint name")
        array = [float(v) for v in joint_map_values(name, values, joints)]
        out[name] = (array, [f"{name}.{j}" for j in values])
    return out
