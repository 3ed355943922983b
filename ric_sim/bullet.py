"""What the arm, its environments and its sensors share of pybullet: the module itself
(imported with its start-up output silenced), a client's functions bound once, a body's
free dynamics and a URDF text loaded as a body. No ROS here."""

from __future__ import annotations

import functools
import os
import tempfile

from ._quiet import quiet_stdout

with quiet_stdout():  # pybullet prints its build time on import
    import pybullet
    from pybullet_utils import bullet_client

__all__ = ["GRAVITY", "bind", "bullet_client", "free_dynamics", "load_urdf_text", "pybullet"]

# Gravity of every world, world frame [m/s²]: along −z.
GRAVITY = (0.0, 0.0, -9.81)


def bind(client: int, *functions) -> tuple:
    """pybullet's ``functions`` with ``physicsClientId=client`` bound (for the per-step
    calls: BulletClient builds a new partial on every attribute access)."""
    return tuple(functools.partial(f, physicsClientId=client) for f in functions)


def free_dynamics(client: bullet_client.BulletClient, body: int) -> None:
    """No hidden damping, no velocity motors on any link of ``body``: torque control only."""
    n = client.getNumJoints(body)
    for link in range(-1, n):
        client.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
    client.setJointMotorControlArray(
        body, list(range(n)), pybullet.VELOCITY_CONTROL, forces=[0.0] * n
    )


def load_urdf_text(client: bullet_client.BulletClient, text: str, prefix: str, **kwargs) -> int:
    """The body of the URDF ``text`` (pybullet loads only files: written to a temporary
    file named ``prefix…``, removed after), ``kwargs`` passed to ``loadURDF``."""
    fd, path = tempfile.mkstemp(prefix=prefix, suffix=".urdf")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    try:
        return client.loadURDF(path, **kwargs)
    finally:
        os.unlink(path)
