"""A URDF as a description package ships it, made loadable from its text alone.

ROS tools find a mesh named ``package://<pkg>/<path>`` in the package's share folder;
this module does the same, without ROS, and rewrites every ``<mesh filename=…>`` of the
text into an absolute path, so that pybullet (which knows no packages, and would look
beside a temporary file) and Pinocchio load the same text from anywhere. Where a package
is looked for, in this order:

1. every prefix of ``AMENT_PREFIX_PATH`` whose ament index lists the package
   (``<prefix>/share/ament_index/resource_index/packages/<pkg>``): ``<prefix>/share/<pkg>``;
2. every folder of ``ROS_PACKAGE_PATH``: ``<folder>/<pkg>``, or the folder itself when it
   is named ``<pkg>``;
3. the URDF's own ancestor folders named ``<pkg>`` (a package checked out anywhere);
4. the prefix Python packages built with cmeel install into
   (``<site-packages>/cmeel.prefix``, e.g. the PyPI wheel of example-robot-data), as an
   ament prefix: a description package installed with pip is found without setting
   anything;
5. the URDF's folder with the whole path after ``package://`` (pybullet_data's Panda
   names its meshes so).

``file://<path>`` is the path; a relative file name is relative to the URDF's folder. A
mesh that none of these finds is refused by name (:data:`ERR_MESH`).

A link without ``<inertial>`` is given an explicit zero one: pybullet would give it 1 kg
and 1 kg m² (with a warning only), Pinocchio none; written into the shared text, both
engines carry the same bodies. A movable joint that then moves no mass at all is refused
by name (:data:`ERR_MASSLESS`): its row of M would be zero.
"""

from __future__ import annotations

import os
import re
import sysconfig
import xml.etree.ElementTree as ET
from pathlib import Path

PACKAGE_SCHEME = "package://"
FILE_SCHEME = "file://"
AMENT_INDEX = Path("share") / "ament_index" / "resource_index" / "packages"

ERR_MESH = "link {link!r}: mesh {name!r} not found: {why}"
ERR_NO_PACKAGE = (
    "no package {pkg!r} in AMENT_PREFIX_PATH, ROS_PACKAGE_PATH, the URDF's folders or "
    "Python's cmeel prefix: add the prefix it is installed in (the folder of its "
    "share/{pkg}) to AMENT_PREFIX_PATH"
)
ERR_NO_FILE = "no file {path!r}"
ERR_MASSLESS = (
    "joint {joint!r} moves no mass (its links have no <inertial> or zero mass): "
    "give a link it moves an <inertial>, or make the joint fixed"
)

ZERO_INERTIAL = (
    '<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
    '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
)

_MESH = re.compile(r"""(<mesh\b[^>]*?\bfilename\s*=\s*)(["'])(.*?)\2""", re.S)
_LINK = re.compile(r"""<link\b[^>]*?\bname\s*=\s*(["'])(.*?)\1[^>]*?(/?)>""", re.S)


def cmeel_prefixes() -> list[str]:
    """The cmeel prefix of this Python's site-packages (purelib, platlib), if it exists."""
    out = []
    for key in ("purelib", "platlib"):
        p = os.path.join(sysconfig.get_paths()[key], "cmeel.prefix")
        if os.path.isdir(p) and p not in out:
            out.append(p)
    return out


def _ament_share(prefixes, pkg: str) -> str | None:
    for prefix in prefixes:
        if prefix and (Path(prefix) / AMENT_INDEX / pkg).is_file():
            share = Path(prefix) / "share" / pkg
            if share.is_dir():
                return str(share)
    return None


def package_folder(pkg: str, urdf_dir: str) -> str | None:
    """The folder of the package ``pkg`` (module docstring's order 1-4), or None."""
    found = _ament_share(os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep), pkg)
    if found:
        return found
    for folder in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if not folder:
            continue
        if os.path.basename(os.path.normpath(folder)) == pkg and os.path.isdir(folder):
            return os.path.abspath(folder)
        if os.path.isdir(os.path.join(folder, pkg)):
            return os.path.abspath(os.path.join(folder, pkg))
    d = Path(urdf_dir).resolve()
    for ancestor in (d, *d.parents):
        if ancestor.name == pkg:
            return str(ancestor)
    return _ament_share(cmeel_prefixes(), pkg)


def resolve_file(name: str, urdf_dir: str) -> str:
    """The absolute path of the file a URDF names ``name`` (``package://``, ``file://``,
    absolute or relative to ``urdf_dir``); ValueError with the reason when it is no file."""
    if name.startswith(PACKAGE_SCHEME):
        rest = name[len(PACKAGE_SCHEME) :]
        pkg, _, sub = rest.partition("/")
        folder = package_folder(pkg, urdf_dir)
        if folder is not None:
            path = os.path.join(folder, sub)
            if os.path.isfile(path):
                return path
            raise ValueError(ERR_NO_FILE.format(path=path))
        beside = os.path.join(urdf_dir, rest)  # pybullet's own habit
        if os.path.isfile(beside):
            return beside
        raise ValueError(ERR_NO_PACKAGE.format(pkg=pkg))
    path = name[len(FILE_SCHEME) :] if name.startswith(FILE_SCHEME) else name
    path = path if os.path.isabs(path) else os.path.join(urdf_dir, path)
    if not os.path.isfile(path):
        raise ValueError(ERR_NO_FILE.format(path=path))
    return os.path.abspath(path)


def _mesh_links(root: ET.Element) -> dict[str, str]:
    """{mesh file name: the first link that names it} (for the error message)."""
    out: dict[str, str] = {}
    for link in root.iter("link"):
        for mesh in link.iter("mesh"):
            out.setdefault(mesh.get("filename", ""), link.get("name", ""))
    return out


def absolute_meshes(text: str, urdf_dir: str) -> str:
    """``text`` with every ``<mesh filename>`` an absolute path (see module docstring);
    ValueError (:data:`ERR_MESH`) naming the first mesh that is not found and its link."""
    links = _mesh_links(ET.fromstring(text))

    def fix(match: re.Match) -> str:
        name = match.group(3)
        try:
            path = resolve_file(name, urdf_dir)
        except ValueError as exc:
            raise ValueError(
                ERR_MESH.format(link=links.get(name, "?"), name=name, why=exc)
            ) from None
        return f"{match.group(1)}{match.group(2)}{path}{match.group(2)}"

    return _MESH.sub(fix, text)


def explicit_inertials(text: str) -> str:
    """``text`` with a zero ``<inertial>`` in every link that has none (module docstring)."""
    root = ET.fromstring(text)
    bare = {link.get("name") for link in root.iter("link") if link.find("inertial") is None}
    if not bare:
        return text

    def fix(match: re.Match) -> str:
        if match.group(2) not in bare:
            return match.group(0)
        if match.group(3):  # <link name="x"/>
            return match.group(0)[:-2].rstrip() + ">" + ZERO_INERTIAL + "</link>"
        return match.group(0) + ZERO_INERTIAL

    return _LINK.sub(fix, text)


def massless_joints(text: str) -> list[str]:
    """The movable joints of ``text`` whose child subtree has no mass (a zero row of M)."""
    root = ET.fromstring(text)
    mass: dict[str, float] = {}
    for link in root.iter("link"):
        m = link.find("inertial/mass")
        mass[link.get("name", "")] = float(m.get("value", "0")) if m is not None else 0.0
    children: dict[str, list[str]] = {}
    joints = []
    for j in root.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            continue
        children.setdefault(parent.get("link", ""), []).append(child.get("link", ""))
        joints.append((j.get("name", ""), j.get("type", ""), child.get("link", "")))

    def subtree_mass(link: str, seen=()) -> float:
        if link in seen:
            return 0.0
        return mass.get(link, 0.0) + sum(
            subtree_mass(c, (*seen, link)) for c in children.get(link, ())
        )

    return [n for n, kind, child in joints if kind != "fixed" and subtree_mass(child) <= 0.0]
