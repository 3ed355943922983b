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


ERR_DURATION = "a move needs a finite duration > 0 s, got {value!r}"
ERR_SPEED = "a speed limit must be finite and > 0, got {value!r}"


@dataclass(frozen=True)
class QuinticPath:
    """x(t) of n coordinates from (x0, v0, a0) at ``t0`` to (x1, 0, 0) at ``t0 + T``: per
    coordinate the quintic polynomial with those six boundary values (for v0 = a0 = 0 the
    rest-to-rest profile of eq. (19)). Before ``t0`` it holds x0; after, x1.

    Attributes:
        t0: start time [s]; T: duration [s].
        coefficients: (6, n) c_k of x(t0 + τ) = Σ c_k τ^k.
    """

    t0: float
    T: float
    coefficients: np.ndarray

    @classmethod
    def between(cls, x0, v0, a0, x1, T: float, t0: float = 0.0) -> QuinticPath:
        """The path from position, velocity and acceleration (n,) each to rest at x1 (n,)."""
        if not (math.isfinite(T) and T > 0):
            raise ValueError(ERR_DURATION.format(value=T))
        x0, v0, a0, x1 = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (x0, v0, a0, x1))
        # c0..c2 from the start; c3..c5 solve x, v, a = (x1, 0, 0) at τ = T
        c0, c1, c2 = x0, v0, a0 / 2.0
        d = x1 - (c0 + c1 * T + c2 * T**2)
        dv = -(c1 + 2.0 * c2 * T)
        da = -(2.0 * c2)
        A = np.array(
            [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
        )
        c345 = np.linalg.solve(A, np.vstack((d, dv, da)))
        return cls(float(t0), float(T), np.vstack((c0, c1, c2, c345)))

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, ẋ, ẍ (n,) at time ``t`` [s]."""
        tau = min(max(t - self.t0, 0.0), self.T)
        c = self.coefficients
        powers = tau ** np.arange(6)
        x = powers @ c
        if t < self.t0 or t >= self.t0 + self.T:  # held before the path, at rest after
            return x, np.zeros_like(x), np.zeros_like(x)
        v = (np.arange(1, 6) * powers[:5]) @ c[1:]
        a = (np.array([2.0, 6.0, 12.0, 20.0]) * powers[:4]) @ c[2:]
        return x, v, a

    def peak_speed(self, samples: int = 201) -> float:
        """Largest |ẋ| (Euclidean norm over the coordinates) along the path."""
        ts = self.t0 + np.linspace(0.0, self.T, samples)
        return max(float(np.linalg.norm(self.sample(t)[1])) for t in ts)


MAX_MOVE_DURATION_S = 600.0  # the longest move the search tries


def move_duration(x0, v0, a0, x1, min_duration: float, max_speed: float | None) -> float:
    """The shortest duration ≥ ``min_duration`` [s] for which the :class:`QuinticPath`
    from (x0, v0, a0) to x1 stays within ``max_speed`` (None: no limit), in steps of 10 %
    (at most MAX_MOVE_DURATION_S). When none does (the move starts faster than the limit:
    a target taken while X_d runs fast), the duration of the slowest peak among those tried:
    a longer move would carry the start's speed further away before it turns back."""
    if not (math.isfinite(min_duration) and min_duration > 0):
        raise ValueError(ERR_DURATION.format(value=min_duration))
    if max_speed is None:
        return float(min_duration)
    if not (math.isfinite(max_speed) and max_speed > 0):
        raise ValueError(ERR_SPEED.format(value=max_speed))
    # a rest-to-rest quintic peaks at 15/8 of the mean speed: start there
    dist = float(np.linalg.norm(np.asarray(x1, float) - np.asarray(x0, float)))
    T = min(max(float(min_duration), 1.875 * dist / max_speed), MAX_MOVE_DURATION_S)
    best = (math.inf, T)
    while True:
        peak = QuinticPath.between(x0, v0, a0, x1, T).peak_speed()
        if peak <= max_speed * (1 + 1e-9):
            return T
        best = min(best, (peak, T))
        if T >= MAX_MOVE_DURATION_S:
            return best[1]
        T = min(T * 1.1, MAX_MOVE_DURATION_S)


class PoseMove:
    """A move of the end-effector's pose target (world frame) from its current pose, velocity
    and acceleration to rest at a goal pose.

    Position: a :class:`QuinticPath`. Orientation: R(t) = exp(u(t)) R_start with u (3,) a
    :class:`QuinticPath` from 0 to log(R_goal R_startᵀ); at u = 0 the angular velocity and
    acceleration are u̇ and ü, so the move starts from the current ω and ω̇ without a jump.
    :meth:`sample` gives X_d = (p, log R), Ẋ_d = (v, ω), Ẍ_d = (a, ω̇) as
    :class:`~ric_controller.pose_task.PoseTask` takes them.
    """

    def __init__(self, p0, v0, a0, R0, w0, dw0, p1, R1, duration: float, t0: float = 0.0) -> None:
        import pinocchio as pin

        self._pin = pin
        self.R0 = np.asarray(R0, dtype=float)
        self.R1 = np.asarray(R1, dtype=float)
        self.position = QuinticPath.between(p0, v0, a0, p1, duration, t0)
        self.rotation = QuinticPath.between(
            np.zeros(3), w0, dw0, pin.log3(self.R1 @ self.R0.T), duration, t0
        )
        self.t0, self.T = float(t0), float(duration)

    def _omega(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R(t), ω(t)) from the polynomial u (also just outside the move, for ω̇)."""
        c, tau = self.rotation.coefficients, t - self.t0
        powers = tau ** np.arange(6)
        u = powers @ c
        du = (np.arange(1, 6) * powers[:5]) @ c[1:]
        E = self._pin.exp3(u)
        # ω = exp(u) J_r(u) u̇: pinocchio's Jexp3 is the right (body) Jacobian of exp
        return E @ self.R0, E @ self._pin.Jexp3(u) @ du

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """X_d, Ẋ_d, Ẍ_d (6,) each at time ``t`` [s]."""
        p, v, a = self.position.sample(t)
        if t < self.t0 or t >= self.t0 + self.T:  # held before the move, at rest after it
            R = self.R0 if t < self.t0 else self.R1
            return (
                np.concatenate((p, self._pin.log3(R))),
                np.concatenate((v, np.zeros(3))),
                np.concatenate((a, np.zeros(3))),
            )
        R, w = self._omega(t)
        h = 1e-6 * max(self.T, 1.0)  # ω̇ by a central difference of the closed form of ω
        dw = (self._omega(t + h)[1] - self._omega(t - h)[1]) / (2.0 * h)
        return (
            np.concatenate((p, self._pin.log3(R))),
            np.concatenate((v, w)),
            np.concatenate((a, dw)),
        )

    def orientation(self, t: float) -> np.ndarray:
        """R_d(t) (3, 3)."""
        if t < self.t0:
            return self.R0
        if t >= self.t0 + self.T:
            return self.R1
        return self._omega(t)[0]


def _time_law(t: float, t_f: float, t_start: float) -> tuple[float, float, float]:
    """(s, ṡ, s̈) of eq. (19)'s time law 10 σ³ − 15 σ⁴ + 6 σ⁵, σ = (t − t_start)/t_f
    clipped to [0, 1]."""
    sigma = (t - t_start) / t_f
    if sigma <= 0.0:
        return 0.0, 0.0, 0.0
    if sigma >= 1.0:
        return 1.0, 0.0, 0.0
    s2 = sigma * sigma
    s3 = s2 * sigma
    return (
        10.0 * s3 - 15.0 * s3 * sigma + 6.0 * s3 * s2,
        (30.0 * s2 - 60.0 * s3 + 30.0 * s2 * s2) / t_f,
        (60.0 * sigma - 180.0 * s2 + 120.0 * s3) / (t_f * t_f),
    )


ERR_NORMAL = "circle.normal must be a finite non-zero vector, got {value!r}"
ERR_IN_PLANE = (
    "circle.centre_offset {offset!r} must be non-zero and perpendicular to "
    "circle.normal {normal!r} (the circle's plane holds the start and the centre)"
)


class CircleTrajectory:
    """The end-effector point along a circle, world frame, with the time law of eq. (19).

    The circle has centre c = p_start + ``centre_offset`` and lies in the plane through
    p_start normal to ``normal`` (the offset must lie in it); its radius is
    |centre_offset|. The angle θ(t) = 2π·turns·s(t) (s of eq. (19), duration t_f per trajectory,
    starting at ``t_start``; positive turns counter-clockwise about the normal):

        p_d = c + Rot(n, θ) (p_start − c),   v_d = θ̇ n × d,   a_d = θ̈ n × d + θ̇² n × (n × d)

    with d = p_d − c. At rest at both ends.

    Args:
        p_start: (3,) start point [m]; centre_offset: (3,) [m]; normal: (3,) the plane's
            normal (any length > 0).
        t_f, turns, t_start: as :class:`CrankTrajectory`.
        rotation: (3,) log R_d of an orientation to hold (the pose task): X_d is then
            (p_d, rotation) with zero angular velocity and acceleration; None: X_d = p_d.
    """

    def __init__(
        self,
        p_start,
        centre_offset,
        normal,
        t_f: float = 2.0,
        turns: float = 1.0,
        t_start: float = 0.0,
        rotation=None,
    ) -> None:
        if not (math.isfinite(t_f) and t_f > 0):
            raise ValueError(ERR_TF.format(value=t_f))
        if not math.isfinite(turns):
            raise ValueError(ERR_TURNS.format(value=turns))
        n = np.asarray(normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
            raise ValueError(ERR_NORMAL.format(value=normal))
        self.normal = n / np.linalg.norm(n)
        offset = np.asarray(centre_offset, dtype=float)
        size = float(np.linalg.norm(offset)) if offset.shape == (3,) else 0.0
        if (
            not (math.isfinite(size) and size > 1e-9)
            or abs(float(np.dot(offset, self.normal))) > 1e-6 * size
        ):
            raise ValueError(ERR_IN_PLANE.format(offset=list(centre_offset), normal=list(normal)))
        self.p_start = np.asarray(p_start, dtype=float)
        self.centre = self.p_start + offset
        self.radius = size
        self.t_f, self.turns, self.t_start = float(t_f), float(turns), float(t_start)
        self.rotation = None if rotation is None else np.asarray(rotation, dtype=float)
        # d = c0 cos θ + c1 sin θ about the centre (c0 = p_start − c, c1 = n × c0)
        self._c0 = self.p_start - self.centre
        self._c1 = np.cross(self.normal, self._c0)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """X_d, Ẋ_d, Ẍ_d at time ``t`` [s]: (3,) each, or (6,) with the held rotation."""
        s, ds, dds = _time_law(t, self.t_f, self.t_start)
        amp = 2.0 * math.pi * self.turns
        th, dth, ddth = amp * s, amp * ds, amp * dds
        c, sn = math.cos(th), math.sin(th)
        d = self._c0 * c + self._c1 * sn
        nd = self._c1 * c - self._c0 * sn  # n × d
        p, v, a = self.centre + d, dth * nd, ddth * nd - dth * dth * d
        if self.rotation is None:
            return p, v, a
        z = np.zeros(3)
        return np.concatenate((p, self.rotation)), np.concatenate((v, z)), np.concatenate((a, z))


@dataclass(frozen=True)
class Hold:
    """X_d held at ``x`` (l,) from the start, at rest."""

    x: np.ndarray

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros(len(self.x))
        return self.x.copy(), z, z.copy()
