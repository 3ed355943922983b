"""The blend after a change of the law's targets: gains, mode and θ_d move to their new
values along a first order in state time, so that a parameter change or a new joint posture
makes no torque jump. No ROS here.

The weight of the new values at state time t, from a blend started at t₀ with time
constant τ (``gain_blend_tau_s``), is α = 1 − exp(−(t − t₀)/τ), independent of the rate
the states come at; above 0.9999 (or with τ ≤ 0) it is 1 and the blend is over. Gains and
θ_d are convex combinations (1 − α) old + α new (a convex combination of valid gains is
valid); a change of mode cannot be interpolated inside one law, so the torques of the two
laws are (:func:`blend_torques`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .core_params import GAIN_PARAMS
from .law import Gains, TorqueParts

# The torque and its parts (:class:`~ric_controller.law.TorqueParts`) a mode change blends.
TORQUE_PARTS = ("tau", "tau_effector", "tau_comp", "tau_joint")
# A weight above this is taken as 1: the blend is over.
BLEND_DONE = 0.9999


def blend_weight(started_ns: int, t_ns: int, tau_s: float) -> float:
    """α in [0, 1], the new values' weight at state time ``t_ns`` [ns] of a blend started
    at ``started_ns`` [ns] with time constant ``tau_s`` [s] (module docstring); a time
    before the start counts as the start."""
    if tau_s <= 0:
        return 1.0
    a = 1.0 - math.exp(-max(0, t_ns - started_ns) * 1e-9 / tau_s)
    return 1.0 if a > BLEND_DONE else a


def blend_gains(old: Gains, new: Gains, a: float) -> Gains:
    """(1 − a) ``old`` + a ``new`` for every gain matrix and the singularity damping, in
    ``new``'s mode."""
    return Gains.trusted(  # convex combinations of valid gains are valid
        **{k: (1 - a) * getattr(old, k) + a * getattr(new, k) for k in GAIN_PARAMS},
        mode=new.mode,
        damping=(1 - a) * old.damping + a * new.damping,
    )


def law_of_mode(gains: Gains, mode: str) -> Gains:
    """``gains`` in another ``mode`` (the old law of a mode change)."""
    return Gains.trusted(
        **{k: getattr(gains, k) for k in GAIN_PARAMS}, mode=mode, damping=gains.damping
    )


def blend_torques(old: TorqueParts, new: TorqueParts, a: float) -> None:
    """``new``'s torque and parts (m,) [Nm] set to (1 − a) ``old`` + a ``new``, in place."""
    for name in TORQUE_PARTS:
        setattr(new, name, (1 - a) * getattr(old, name) + a * getattr(new, name))


@dataclass
class Blend:
    """A first-order transition from ``old`` gains/mode and ``old_q_d`` to the live target."""

    old: Gains
    old_q_d: np.ndarray
    started_ns: int


class LawTargets:
    """The law's live target gains and θ_d (m,) [rad], and the blend toward them.

    Args:
        gains: the gains in use.
        q_d: θ_d (m,) [rad].
    """

    def __init__(self, gains: Gains, q_d: np.ndarray) -> None:
        self.gains = gains
        self.q_d = q_d
        self.blend: Blend | None = None

    def alpha(self, t_ns: int, tau_s: float) -> float:
        """The new values' weight at ``t_ns`` (1.0: no blend running)."""
        if self.blend is None:
            return 1.0
        return blend_weight(self.blend.started_ns, t_ns, tau_s)

    def gains_at(self, t_ns: int, tau_s: float) -> Gains:
        """The gains the law takes at ``t_ns`` [ns]."""
        a = self.alpha(t_ns, tau_s)
        if a >= 1.0 or self.blend is None:
            return self.gains
        return blend_gains(self.blend.old, self.gains, a)

    def q_d_at(self, t_ns: int, tau_s: float) -> np.ndarray:
        """θ_d (m,) [rad] the law takes at ``t_ns`` [ns]."""
        a = self.alpha(t_ns, tau_s)
        if a >= 1.0 or self.blend is None:
            return self.q_d
        return (1 - a) * self.blend.old_q_d + a * self.q_d

    def start(self, now_ns: int, tau_s: float) -> None:
        """A blend from where the law is at ``now_ns`` (possibly mid-way through a blend);
        the caller then sets the new :attr:`gains` or :attr:`q_d`."""
        self.blend = Blend(
            old=self.gains_at(now_ns, tau_s), old_q_d=self.q_d_at(now_ns, tau_s), started_ns=now_ns
        )
