"""Model error for robustness studies: the simulated arm differs from the URDF the
controller reads.

A :class:`Perturbation` scales each link's mass and rotational inertia and shifts its
centre of mass; :func:`perturbed_urdf` writes the URDF the simulator then loads, so the
controller's model (built from the original file) is wrong by exactly that much, as a real
arm's identified model is. Joint friction, sensor bias and noise, extra delay and initial
posture noise are simulator parameters of their own; :func:`sample` draws all of them
from one seed.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

ERR_SCALE = "{name} must be finite and > 0, got {value!r}"
ERR_LINK = "perturbation names link {link!r}, which the URDF does not have (links: {links})"


@dataclass(frozen=True)
class Perturbation:
    """Per-link changes of the inertial parameters.

    Attributes:
        mass_scale: {link: factor} on the link's mass (missing links: 1).
        inertia_scale: {link: factor} on its rotational inertia about its centre of mass.
        com_shift: {link: (3,)} added to its centre of mass, link frame [m].
    """

    mass_scale: dict = field(default_factory=dict)
    inertia_scale: dict = field(default_factory=dict)
    com_shift: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("mass_scale", "inertia_scale"):
            for link, k in getattr(self, name).items():
                if not (math.isfinite(k) and k > 0):
                    raise ValueError(ERR_SCALE.format(name=f"{name}[{link}]", value=k))
        for link, d in self.com_shift.items():
            if len(d) != 3 or not all(math.isfinite(v) for v in d):
                raise ValueError(ERR_SCALE.format(name=f"com_shift[{link}]", value=d))


def perturbed_urdf(text: str, p: Perturbation) -> str:
    """The URDF ``text`` with every link's ``<inertial>`` changed by ``p``."""
    root = ET.fromstring(text)
    links = {link.get("name", ""): link for link in root.findall("link")}
    for table in (p.mass_scale, p.inertia_scale, p.com_shift):
        for name in table:
            if name not in links:
                raise ValueError(ERR_LINK.format(link=name, links=sorted(links)))
    for name, link in links.items():
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is not None and name in p.mass_scale:
            mass.set("value", repr(float(mass.get("value", "0")) * p.mass_scale[name]))
        inertia = inertial.find("inertia")
        if inertia is not None and name in p.inertia_scale:
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                value = inertia.get(key)
                if value is not None:
                    inertia.set(key, repr(float(value) * p.inertia_scale[name]))
        if name in p.com_shift:
            origin = inertial.find("origin")
            if origin is None:
                origin = ET.SubElement(inertial, "origin")
            xyz = [float(v) for v in (origin.get("xyz") or "0 0 0").split()]
            origin.set("xyz", " ".join(repr(a + b) for a, b in zip(xyz, p.com_shift[name])))
    return ET.tostring(root, encoding="unicode")


def massive_links(text: str) -> list[str]:
    """The links of a URDF that have a mass > 0 (those a perturbation can change)."""
    out = []
    for link in ET.fromstring(text).findall("link"):
        mass = link.find("inertial/mass")
        if mass is not None and float(mass.get("value", "0")) > 0:
            out.append(link.get("name", ""))
    return out


def sample(
    text: str, seed: int, mass_rel: float = 0.1, inertia_rel: float = 0.1, com_shift_m: float = 0.0
) -> Perturbation:
    """A perturbation drawn from ``seed``: each massive link's mass and inertia scaled by
    a factor uniform in [1 − rel, 1 + rel], its centre of mass shifted by a vector uniform
    in the cube of half-side ``com_shift_m``."""
    rng = np.random.default_rng(seed)
    links = massive_links(text)
    return Perturbation(
        mass_scale={n: float(rng.uniform(1 - mass_rel, 1 + mass_rel)) for n in links},
        inertia_scale={n: float(rng.uniform(1 - inertia_rel, 1 + inertia_rel)) for n in links},
        com_shift={n: tuple(rng.uniform(-com_shift_m, com_shift_m, 3).tolist()) for n in links}
        if com_shift_m > 0
        else {},
    )
