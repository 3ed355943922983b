"""Planar serial chains of any length, as URDF text, for benchmarks and scaling tests."""

from __future__ import annotations

import tempfile
from pathlib import Path


def planar_chain_urdf(
    m: int, length: float = 0.28, mass: float = 3.392, com: float = 0.128, izz: float = 0.29312
) -> str:
    """URDF of an m-joint planar arm (vertical joint axes) with identical links and an
    ``ee`` frame at the tip of the last link."""
    if m < 1:
        raise ValueError(f"a chain needs at least one joint, got {m}")
    parts = [
        f'<?xml version="1.0"?>\n<robot name="planar{m}">\n'
        '  <link name="base_link"><inertial><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
    ]
    parent, offset = "base_link", 0.0
    for i in range(1, m + 1):
        parts.append(
            f'  <joint name="joint{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i}"/><origin xyz="{offset} 0 0"/><axis xyz="0 0 1"/>'
            f'<limit lower="-6.2832" upper="6.2832" effort="100" velocity="20"/></joint>\n'
            f'  <link name="link{i}"><inertial><origin xyz="{com} 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="0.001" ixy="0" ixz="0" iyy="{izz}" iyz="0" izz="{izz}"/>'
            f"</inertial></link>"
        )
        parent, offset = f"link{i}", length
    parts.append(
        f'  <joint name="ee_joint" type="fixed"><parent link="{parent}"/>'
        f'<child link="ee"/><origin xyz="{length} 0 0"/></joint>\n'
        '  <link name="ee"/>\n</robot>\n'
    )
    return "\n".join(parts)


def write_planar_chain(m: int, directory: str | None = None) -> Path:
    """Write :func:`planar_chain_urdf` to ``directory`` (default: a temp dir); its path."""
    d = Path(directory or tempfile.mkdtemp(prefix="ric-chain-"))
    path = d / f"planar{m}.urdf"
    path.write_text(planar_chain_urdf(m))
    return path
