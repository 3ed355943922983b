"""The environments of the arm's world, as folders of ``config/environments/``: each an
``environment.yaml`` (its ``kind``, the parameters fixed for it, the files it names) and a
README. :mod:`ric_sim.environment_bodies` builds one by its kind (:data:`ENVIRONMENT_KINDS`),
so a new folder of a known kind (another wall) needs no code. No pybullet, no ROS here:
the folders read and checked, and the crank's URDF written for a run's geometry."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import yaml  # type: ignore[import-untyped]  # (no stubs in the venv)

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
ENVIRONMENT_DIR = PACKAGE_ROOT / "config" / "environments"
ERR_ENVIRONMENT = "environment folder {folder}: {reason}"
ENVIRONMENT_FILE = "environment.yaml"
# What each kind of environment reads from its environment.yaml's parameters (and files).
ENVIRONMENT_KINDS = {
    "crank": ("mass", "constraint_max_force"),
    "free": (),
    "wall": ("half_extents",),
}


@dataclass(frozen=True)
class Environment:
    """An environment folder of ``config/environments/``.

    Attributes:
        name: the folder's name (the ``environment`` parameter's value).
        kind: how it is built (a key of :data:`ENVIRONMENT_KINDS`).
        parameters: its fixed parameters, as its environment.yaml gives them.
        urdf: the absolute path of the body's URDF it names ("" for none).
    """

    name: str
    kind: str
    parameters: dict
    urdf: str = ""


def environment_names(folder: Path = ENVIRONMENT_DIR) -> tuple[str, ...]:
    """The environments on disk: every folder of ``folder`` with an environment.yaml, sorted."""
    return tuple(sorted(p.parent.name for p in folder.glob(f"*/{ENVIRONMENT_FILE}")))


def load_environment(name: str, folder: Path = ENVIRONMENT_DIR) -> Environment:
    """The environment ``name`` (its folder in ``folder``); ValueError naming what is wrong
    (no such folder, an unknown kind, a parameter its kind needs missing, a URDF it names
    that is not there)."""
    root = folder / name
    path = root / ENVIRONMENT_FILE
    if not path.is_file():
        raise ValueError(ERR_ENVIRONMENT.format(folder=root, reason=f"no {ENVIRONMENT_FILE}"))
    data = yaml.safe_load(path.read_text()) or {}
    kind = data.get("kind", "")
    if kind not in ENVIRONMENT_KINDS:
        raise ValueError(
            ERR_ENVIRONMENT.format(
                folder=root, reason=f"kind {kind!r}, known: {', '.join(ENVIRONMENT_KINDS)}"
            )
        )
    params = dict(data.get("parameters") or {})
    missing = [k for k in ENVIRONMENT_KINDS[kind] if k not in params]
    if missing:
        raise ValueError(
            ERR_ENVIRONMENT.format(folder=root, reason=f"parameters missing: {', '.join(missing)}")
        )
    urdf = ""
    if data.get("urdf"):
        urdf = str(root / data["urdf"])
        if not os.path.isfile(urdf):
            raise ValueError(ERR_ENVIRONMENT.format(folder=root, reason=f"no file {urdf}"))
    return Environment(name, kind, params, urdf)


def environment_kind(name: str, folder: Path = ENVIRONMENT_DIR) -> str:
    """The kind of the environment ``name`` (:func:`load_environment`'s checks): what the
    world builds for it, and what a run's analysis and transforms go by (``crank``,
    ``free``, ``wall``), not the folder's name. ValueError as :func:`load_environment`."""
    return load_environment(name, folder).kind


ENVIRONMENTS = environment_names()
# The wall's box: a 1 m x 1 m face, 0.05 m thick (config/environments/wall).
WALL_HALF_EXTENTS = tuple(float(v) for v in load_environment("wall").parameters["half_extents"])


def crank_urdf(env: Environment, radius: float, inertia: float) -> str:
    """The crank's URDF text (its folder's file) with the crank link's mass (the folder's),
    its inertia ``inertia`` [kg m²] about every axis, the handle at ``radius`` [m] and the
    rod drawn from the axis to it."""
    root = ET.parse(env.urdf).getroot()
    link = root.find("link[@name='crank_link']")
    handle = root.find("joint[@name='crank_handle_joint']/origin")
    if link is None or handle is None:
        raise ValueError(
            ERR_ENVIRONMENT.format(
                folder=env.name, reason="the crank URDF needs crank_link and crank_handle_joint"
            )
        )
    link.find("inertial/mass").set("value", str(env.parameters["mass"]))  # type: ignore[union-attr]
    inertia_el = link.find("inertial/inertia")
    for axis in ("ixx", "iyy", "izz"):
        inertia_el.set(axis, str(inertia))  # type: ignore[union-attr]
    link.find("visual/origin").set("xyz", f"{radius / 2} 0 0")  # type: ignore[union-attr]
    link.find("visual/geometry/cylinder").set("length", str(radius))  # type: ignore[union-attr]
    handle.set("xyz", f"{radius} 0 0")
    return ET.tostring(root, encoding="unicode")
