"""The paper's equilibrium trajectory of the crank, eq. (19).

Eq. (19) as printed lost its time variable; read (docs/paper.md) as

    φ_d(t) = φ_0 + 2π·turns·(10 s³ − 15 s⁴ + 6 s⁵),   s = t / t_f clipped to [0, 1],
    r_d(t) = r_0,

which for one turn is 20π t³/t_f³ − 30π t⁴/t_f⁴ + 12π t⁵/t_f⁵: zero velocity and zero
acceleration at both ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ERR_TF = "trajectory duration t_f must be finite and > 0 s, got {value!r}"
ERR_TURNS = "number of turns must be finite, got {value!r}"


@dataclass(frozen=True, slots=True)
class CrankTrajectory:
    """Minimum-jerk turn of the crank angle, eq. (19).

    Attributes:
        phi_0: start angle φ_0 [rad].
        r_0: radius r_d [m] (constant).
        t_f: duration of the turn [s].
        turns: number of turns (signed: negative turns clockwise).
        t_start: time at which the turn starts [s].
    """

    phi_0: float
    r_0: float
    t_f: float = 2.0
    turns: float = 1.0
    t_start: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_f) and self.t_f > 0):
            raise ValueError(ERR_TF.format(value=self.t_f))
        if not math.isfinite(self.turns):
            raise ValueError(ERR_TURNS.format(value=self.turns))

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """X_d, Ẋ_d, Ẍ_d (each (2,): φ [rad], r [m]) at time ``t`` [s]."""
        s = (t - self.t_start) / self.t_f
        amp = 2.0 * math.pi * self.turns
        if s <= 0.0:
            return np.array([self.phi_0, self.r_0]), np.zeros(2), np.zeros(2)
        if s >= 1.0:
            return np.array([self.phi_0 + amp, self.r_0]), np.zeros(2), np.zeros(2)
        s2 = s * s
        s3 = s2 * s
        pos = 10.0 * s3 - 15.0 * s3 * s + 6.0 * s3 * s2
        vel = (30.0 * s2 - 60.0 * s3 + 30.0 * s2 * s2) / self.t_f
        acc = (60.0 * s - 180.0 * s2 + 120.0 * s3) / (self.t_f * self.t_f)
        return (
            np.array([self.phi_0 + amp * pos, self.r_0]),
            np.array([amp * vel, 0.0]),
            np.array([amp * acc, 0.0]),
        )
