"""The controller's guard: an online detector of a control loop that fails, and the safe
reaction it latches until ``~/recover``. Plain numpy, no ROS: the node and the in-process
run call it from :meth:`~ric_controller.core.ControllerCore.step`, so both trip at the
same step with the same torque.

Detectors (each on what one step computed; thresholds are the ``guard.*`` parameters):

- ``non_finite``: the law's torque, X, dX or the force it took is NaN or inf.
- ``task_error``: a translation coordinate of dX = X − X_d beyond
  ``guard.max_position_error_m``, or a rotation coordinate (φ of the polar task, the
  rotation vector of the pose task) beyond ``guard.max_rotation_error_deg``.
- ``saturation``: the law's torque held at a limit (the clamp or the rate limit changed
  it) for longer than ``guard.saturation_window_s``: time at a limit counts up, time off
  it counts down, so a loop that sits at a limit more than half of the time trips.
- ``ripple_growth``: the law's torque ripple (the second difference τ[k] − 2τ[k−1] +
  τ[k−2], worst joint), its rms per window of ``guard.ripple_window_s``, at least
  ``guard.ripple_floor_nm`` loud and grown by ``guard.ripple_growth`` or more over each of
  the last GROWTH_SPANS (3) windows. A linear loop between its clamps either decays or
  grows: a kick (a contact, the first command, a joint stop) rises in one window and not
  in the next ones; a loop that diverges multiplies its ripple window after window.

Reaction (``guard.reaction``): ``hold``, a joint-space damping hold with gravity
compensation τ = g(q) − ζ M(q) q̇ (ζ = ``guard.hold_damping_per_s``: every joint's velocity
decays as e^(−ζt), whatever the arm's inertia; ζ Δt ≪ 2 keeps the sampled hold stable),
ramped in linearly from the last command over ``guard.ramp_s``; or ``zero`` torque, for
drives that brake and compensate gravity themselves. The core then clamps it to the torque
limits and the rate limit like any command. The guard stays tripped until
:meth:`Guard.recover`, which is refused with the reason while the joints still move or the
cause is still there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

REACTIONS = ("hold", "zero")
CAUSES = ("non_finite", "task_error", "saturation", "ripple_growth")
# A window's ripple is floored at this before its growth is taken (as the run's metric:
# a smooth torque's own rises are no growth of an oscillation) [Nm]
RIPPLE_BASE_NM = 0.05
# The ripple must have grown over this many windows running: a kick (a contact, a joint
# stop, the first command) rises in one window and not in the next; a joint stop hit again
# and again (a null space that falls into it) rises for two at most
GROWTH_SPANS = 3
ERR_NOT_TRIPPED = "the guard has not tripped: nothing to recover from"
ERR_MOVING = (
    "the arm still moves: joint speed {speed:.4f} rad/s, above "
    "guard.recover_max_joint_speed {limit:g} rad/s"
)
ERR_TASK_ERROR = "the task error is still beyond the guard's bound: {what}"
ERR_NON_FINITE = "the law's torque is still not finite"
ERR_AT_LIMIT = "the law's torque is still beyond the torque limits: {what}"


@dataclass
class Trip:
    """One trip: the state stamp ``t_ns`` [ns], its ``cause`` (one of CAUSES), the
    ``value`` of the signal that tripped and its ``limit`` (units of the cause: m or deg,
    s, Nm), and ``text``, the sentence the log and the event carry."""

    t_ns: int
    cause: str
    value: float
    limit: float
    text: str


@dataclass
class GuardEvent:
    """What the node publishes and the in-process run records: a ``trip`` (with its
    :class:`Trip`) or a ``recover`` at ``t_ns``, with the count of trips so far."""

    kind: str
    t_ns: int
    trips: int
    trip: Trip


class Guard:
    """The detectors' state and the latch (module docstring).

    Args:
        translation: indices of dX's translation coordinates [m].
        rotation: indices of dX's rotation coordinates [rad].
        m: joints.
    """

    def __init__(self, translation, rotation, m: int) -> None:
        self._translation = tuple(int(i) for i in translation)
        self._rotation = tuple(int(i) for i in rotation)
        self.m = m
        self.trips = 0
        self.tripped: Trip | None = None
        self.events: list[GuardEvent] = []  # not yet taken by the node / the run
        self._tau_at_trip = np.zeros(m)
        self.reset()
        # the largest value each detector saw (a run's margin to the thresholds)
        self.peaks = dict.fromkeys(
            ("position_error_m", "rotation_error_deg", "saturation_s", "ripple_rms_nm"), 0.0
        )
        self.peaks["ripple_growth"] = 0.0

    def reset(self) -> None:
        """Forget the signals' history (a restart, a recovery); the count of trips stays."""
        self._t1: list[float] | None = None  # the law's torque one and two steps back
        self._t2: list[float] | None = None
        self._last_ns: int | None = None
        self._saturation_ns = 0  # time at a limit, counted up and down (integer: exact)
        self._window_start_ns: int | None = None
        self._window_sum = 0.0
        self._window_n = 0
        self._windows: list[float] = []  # the last windows' rms (floored)

    # -- detection -----------------------------------------------------------------------
    # Python floats, not numpy, on these few values: a handful of numpy calls on arrays of
    # 2-7 would cost tens of microseconds per step, in the control path.
    def task_errors(self, dx) -> tuple[float, float]:
        """(largest |translation| [m], largest |rotation| [deg]) of dX ``dx`` (l,)."""
        d = dx.tolist()
        e_pos = max([abs(d[i]) for i in self._translation], default=0.0)
        e_rot = max([abs(d[i]) for i in self._rotation], default=0.0)
        return e_pos, math.degrees(e_rot)

    def observe(
        self,
        p: dict,
        t_ns: int,
        tau_law: np.ndarray,
        at_limit: bool,
        dx: np.ndarray,
        finite: bool,
    ) -> Trip | None:
        """One step's signals: the law's torque ``tau_law`` (m,) [Nm] before the limits,
        whether the clamp or the rate limit changed it (``at_limit``), dX ``dx`` (l,) and
        whether the other internals were finite (``finite``: the torque, the force);
        ``p`` the controller's parameters. A new trip, or None (also while tripped: the
        latch holds)."""
        if self.tripped is not None or not p["guard.enabled"]:
            return None
        if t_ns == self._last_ns:
            # a re-sent state (the simulator's handshake at t = 0): seen already, and a
            # second look would count its ripple twice
            return None
        dt_ns = 0 if self._last_ns is None else t_ns - self._last_ns
        if dt_ns < 0:  # time went back (a reset not announced yet): start the signals over
            self.reset()
            dt_ns = 0
        self._last_ns = t_ns
        e_pos, e_rot = self.task_errors(dx)
        if not (finite and math.isfinite(e_pos) and math.isfinite(e_rot)):
            return self._trip(t_ns, "non_finite", math.nan, 0.0, "a non-finite internal")
        pk = self.peaks
        if e_pos > pk["position_error_m"]:
            pk["position_error_m"] = e_pos
        if e_rot > pk["rotation_error_deg"]:
            pk["rotation_error_deg"] = e_rot
        lim = p["guard.max_position_error_m"]
        if e_pos > lim:
            return self._trip(
                t_ns, "task_error", e_pos, lim, f"position error {e_pos:.4f} m beyond {lim:g} m"
            )
        lim = p["guard.max_rotation_error_deg"]
        if e_rot > lim:
            return self._trip(
                t_ns, "task_error", e_rot, lim, f"rotation error {e_rot:.2f} deg beyond {lim:g} deg"
            )
        if at_limit:
            self._saturation_ns += dt_ns
            held = self._saturation_ns * 1e-9
            if held > pk["saturation_s"]:
                pk["saturation_s"] = held
            window = p["guard.saturation_window_s"]
            if window > 0 and self._saturation_ns > round(window * 1e9):
                return self._trip(
                    t_ns,
                    "saturation",
                    held,
                    window,
                    f"the torque held at its limits for {held:.3f} s "
                    f"(more on than off), beyond {window:g} s",
                )
        elif self._saturation_ns:
            self._saturation_ns = max(0, self._saturation_ns - dt_ns)
        return self._ripple(p, t_ns, tau_law.tolist())

    def _ripple(self, p: dict, t_ns: int, tau: list[float]) -> Trip | None:
        t1, t2 = self._t1, self._t2
        self._t2, self._t1 = t1, tau
        if t2 is None or t1 is None:
            return None
        d2 = max([abs(a - 2.0 * b + c) for a, b, c in zip(tau, t1, t2)])
        if self._window_start_ns is None:
            self._window_start_ns = t_ns
        self._window_sum += d2 * d2
        self._window_n += 1
        if (t_ns - self._window_start_ns) * 1e-9 < p["guard.ripple_window_s"] - 1e-12:
            return None
        rms = math.sqrt(self._window_sum / self._window_n)
        self._window_start_ns, self._window_sum, self._window_n = None, 0.0, 0
        w = self._windows
        w.append(max(rms, RIPPLE_BASE_NM))
        if len(w) > GROWTH_SPANS + 1:
            del w[0]
        pk = self.peaks
        pk["ripple_rms_nm"] = max(pk["ripple_rms_nm"], rms)
        if len(w) <= GROWTH_SPANS:
            return None
        growth = min(w[i + 1] / w[i] for i in range(GROWTH_SPANS))
        if rms >= p["guard.ripple_floor_nm"]:
            pk["ripple_growth"] = max(pk["ripple_growth"], growth)
        g = p["guard.ripple_growth"]
        if rms >= p["guard.ripple_floor_nm"] and growth >= g:
            return self._trip(
                t_ns,
                "ripple_growth",
                growth,
                g,
                f"the torque ripple grew x{growth:.2f} over each of {GROWTH_SPANS} "
                f"{p['guard.ripple_window_s'] * 1e3:g} ms windows (to {rms:.2f} Nm rms), "
                f"at least x{g:g}",
            )
        return None

    def _trip(self, t_ns: int, cause: str, value: float, limit: float, what: str) -> Trip:
        self.trips += 1
        trip = Trip(t_ns, cause, value, limit, f"guard tripped at t = {t_ns * 1e-9:.4f} s: {what}")
        self.tripped = trip
        self.events.append(GuardEvent("trip", t_ns, self.trips, trip))
        return trip

    # -- reaction ------------------------------------------------------------------------
    def start_reaction(self, last_tau: np.ndarray) -> None:
        """The command the ramp starts from: the last one sent before the trip."""
        self._tau_at_trip = np.array(last_tau, dtype=float)

    def reaction(self, p: dict, t_ns: int, dq: np.ndarray, M: np.ndarray, g: np.ndarray):
        """The torque (m,) [Nm] of the reaction at ``t_ns`` for joint velocities ``dq``,
        given the inertia ``M`` (m, m) and gravity torque ``g`` (m,) at the state (the
        hold's; unused by ``zero``)."""
        if p["guard.reaction"] == "zero":
            target = np.zeros(self.m)
        else:
            target = g - p["guard.hold_damping_per_s"] * np.dot(M, dq)
        ramp = p["guard.ramp_s"]
        since = (t_ns - self.tripped.t_ns) * 1e-9 if self.tripped else ramp
        if ramp <= 0 or since >= ramp:
            return target
        s = max(0.0, since) / ramp
        return (1.0 - s) * self._tau_at_trip + s * target

    # -- recovery ------------------------------------------------------------------------
    def recover_refusal(
        self,
        p: dict,
        dq: np.ndarray | None,
        dx: np.ndarray | None,
        tau_law: np.ndarray | None,
        limits: np.ndarray,
    ) -> str | None:
        """Why ``~/recover`` is refused now (None: it may recover), from the last state's
        joint velocities ``dq``, dX ``dx`` and the law's torque ``tau_law`` there (None:
        the law gave none)."""
        trip = self.tripped
        if trip is None:
            return ERR_NOT_TRIPPED
        if dq is not None:
            speed = float(np.abs(dq).max()) if dq.size else 0.0
            if not speed <= p["guard.recover_max_joint_speed"]:
                return ERR_MOVING.format(speed=speed, limit=p["guard.recover_max_joint_speed"])
        if trip.cause == "non_finite" and (
            tau_law is None or np.count_nonzero(np.isfinite(tau_law)) != tau_law.size
        ):
            return ERR_NON_FINITE
        if trip.cause == "task_error" and dx is not None:
            e_pos, e_rot = self.task_errors(dx)
            if not e_pos <= p["guard.max_position_error_m"]:
                return ERR_TASK_ERROR.format(what=f"position {e_pos:.4f} m")
            if not e_rot <= p["guard.max_rotation_error_deg"]:
                return ERR_TASK_ERROR.format(what=f"rotation {e_rot:.2f} deg")
        if trip.cause == "saturation" and tau_law is not None:
            over = np.abs(tau_law) - limits
            if np.count_nonzero(over >= 0):
                j = int(np.argmax(over))
                return ERR_AT_LIMIT.format(
                    what=f"joint {j + 1}: {tau_law[j]:.1f} Nm, limit {limits[j]:g} Nm"
                )
        return None

    def recover(self, t_ns: int) -> Trip:
        """Unlatch (the caller checked :meth:`recover_refusal`): the trip that ends."""
        trip = self.tripped
        assert trip is not None
        self.tripped = None
        self.reset()
        self.events.append(GuardEvent("recover", t_ns, self.trips, trip))
        return trip

    def take_events(self) -> list[GuardEvent]:
        events, self.events = self.events, []
        return events


def task_axes(task_kind: str) -> tuple[list[int], list[int]]:
    """(translation, rotation) indices of dX for a task: polar (φ [rad], r [m]),
    position (x, y, z [m]), pose (x, y, z [m], rotation vector [rad])."""
    if task_kind == "polar":
        return [1], [0]
    if task_kind == "position":
        return [0, 1, 2], []
    return [0, 1, 2], [3, 4, 5]
