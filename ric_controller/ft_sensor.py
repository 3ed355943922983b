"""What a real force/torque sensor needs before its reading is F_ext: the tool's weight taken
out, and its offset (bias) tared away.

Convention (both nodes): a sensor at the flange reports, in its own frame s, the wrench its
parent side (the flange) exerts on its child side (the tool). For a massless tool that is
exactly F_ext, the force the end-effector exerts on the environment (eq. (1)): the flange
pushes the tool, the tool the environment. A tool of mass m with its centre of mass at c
(sensor frame) must also be held up, so with R the sensor's orientation in the world frame
and g gravity in the world frame (0, 0, −9.81) the sensor reads

    reading = F_ext + F_tool + offset,   F_tool = −m Rᵀ g,   τ_tool = c × F_tool,

(F_tool: the tool's weight as the sensor reads it, pointing up in the world), and the
contact wrench is the reading less (F_tool, τ_tool) less the offset: F_ext = reading +
m Rᵀ g − offset.
"""

from __future__ import annotations

import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.81])

ERR_MASS = "tool mass must be finite and >= 0 kg, got {value!r}"
ERR_COM = "tool centre of mass must be three finite numbers (sensor frame) [m], got {value!r}"
ERR_MOVING = (
    "the arm is moving (largest joint speed {speed:.3g} rad/s > {limit:g}): tare "
    "only while it is still"
)
ERR_CONTACT = (
    "force {force:.3g} N above {limit:g} N after the tool's weight: tare only out of contact"
)
ERR_EMPTY = "no wrench was received during the tare window"


def tool_wrench(
    mass: float, com, R_world_sensor: np.ndarray, gravity: np.ndarray = GRAVITY
) -> np.ndarray:
    """The tool's weight as the sensor reads it: (6,) (force [N], torque [Nm]), sensor frame:
    the wrench (−m Rᵀ g, c × (−m Rᵀ g)) the flange exerts to hold the tool still.

    Args:
        mass: tool mass [kg].
        com: (3,) tool centre of mass, sensor frame [m].
        R_world_sensor: (3, 3) sensor orientation in the world frame.
        gravity: (3,) gravity, world frame [m/s²].
    """
    if not (np.isfinite(mass) and mass >= 0):
        raise ValueError(ERR_MASS.format(value=mass))
    c = np.asarray(com, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(ERR_COM.format(value=com))
    f = -mass * np.dot(np.asarray(R_world_sensor, float).T, gravity)
    return np.concatenate((f, np.cross(c, f)))


class Tare:
    """The sensor's offset: the mean reading (less the tool's weight) over a window taken
    while the arm is still and out of contact; subtracted from every later reading.

    Args:
        max_joint_speed: largest |dq| [rad/s] at which the arm counts as still.
        max_force: largest |force| [N], tool weight removed, at which it counts as out of
            contact.
    """

    def __init__(self, max_joint_speed: float = 0.01, max_force: float = 20.0) -> None:
        self.max_joint_speed = float(max_joint_speed)
        self.max_force = float(max_force)
        self.offset = np.zeros(6)
        self._samples: list[np.ndarray] | None = None

    def begin(self) -> None:
        """Start collecting a window of readings."""
        self._samples = []

    @property
    def collecting(self) -> bool:
        return self._samples is not None

    @property
    def count(self) -> int:
        """Readings in the window so far."""
        return len(self._samples) if self._samples is not None else 0

    def abandon(self) -> None:
        """Drop the window (the offset stays as it was)."""
        self._samples = None

    def add(self, reading: np.ndarray, dq: np.ndarray, tool: np.ndarray) -> str | None:
        """One reading (6,) while collecting, with the joint speeds (m,) and the tool's
        weight (6,) at that posture; a reason (and the window abandoned) if the arm moves
        or is in contact."""
        if self._samples is None:
            return "no tare window is being collected"
        speed = float(np.max(np.abs(dq))) if len(dq) else 0.0
        net = np.asarray(reading, float) - tool
        reason = None
        if speed > self.max_joint_speed:
            reason = ERR_MOVING.format(speed=speed, limit=self.max_joint_speed)
        elif np.linalg.norm(net[:3]) > self.max_force:
            reason = ERR_CONTACT.format(force=float(np.linalg.norm(net[:3])), limit=self.max_force)
        if reason is not None:
            self._samples = None
            return reason
        self._samples.append(net)
        return None

    def finish(self) -> np.ndarray:
        """End the window: the new offset (6,) (raises ValueError if the window was empty)."""
        samples, self._samples = self._samples, None
        if not samples:
            raise ValueError(ERR_EMPTY)
        self.offset = np.mean(samples, axis=0)
        return self.offset

    def apply(self, reading: np.ndarray, tool: np.ndarray) -> np.ndarray:
        """The contact wrench (6,): reading less the tool's weight less the offset."""
        return np.asarray(reading, float) - tool - self.offset
