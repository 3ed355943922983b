"""The wrench a state is answered with: the F/T sensor's wrenches kept in the order they
came, each state paired with one of them, the tool's weight and the tared offset taken
off in the sensor's frame, the result turned into the world frame. No ROS here.

Pairing (:func:`pair`): the state at stamp t takes the wrench of the latest stamp within
[t − ``max_wrench_age_s``, t + ``wrench_tolerance_s``]; none there (or a refused one):
zero force, counted as a fallback step. The lockstep simulator stamps a step's wrench as
its state and sends it just before, so the last wrench that came is the state's own; a
sensor on its own clock (or rate) pairs through the window.

The tare (``~/tare``, :class:`~ric_controller.ft_sensor.Tare`): the readings of the
states of the next ``ft.tare_window_s`` are collected, while the arm is still and out of
contact; their mean (tool weight off) is the offset subtracted from then on.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .ft_sensor import Tare, tool_wrench
from .model import RobotModel

# Wrenches kept for pairing with states: a sensor at 4x the state rate over the steps of a
# controller that fell behind.
WRENCH_BUFFER = 64

# (stamp_ns, frame, force (3,) and torque (3,) in that frame, or None for a refused one)
Wrench = tuple[int, str, np.ndarray | None, np.ndarray | None]


def pair(wrenches, stamp: int, max_age_s: float, tolerance_s: float) -> Wrench | None:
    """The wrench of ``wrenches`` (oldest first, in stamp order) paired with the state at
    ``stamp`` [ns]: the last one that came when it has the state's stamp, else the one of
    the latest stamp within [stamp − ``max_age_s``, stamp + ``tolerance_s``] (of equal
    stamps the last that came); None when none is there."""
    w = wrenches[-1] if wrenches else None
    if w is not None and w[0] == stamp:  # (the lockstep simulation: the last one is it)
        return w
    lo, hi = stamp - round(max_age_s * 1e9), stamp + round(tolerance_s * 1e9)
    w = None
    for c in reversed(wrenches):  # newest first: they come in stamp order
        if c[0] < lo:
            break
        if c[0] <= hi and (w is None or c[0] > w[0]):
            w = c
    return w


class WrenchPairing:
    """The wrenches kept for pairing, the tare and what the last pairing found.

    Args:
        model: the robot model (the sensor frame's placement, the end-effector point).
        world_frame: the frame name of a wrench given in world coordinates.
        log: where the fallback warning goes (``warning`` with ``throttle_duration_sec``).

    Parameters (``p``, read at each call): ``max_wrench_age_s``, ``wrench_tolerance_s``,
    ``tool.mass``, ``tool.com``, ``ft.use_torque``, ``ft.tare_window_s``,
    ``ft.tare_max_joint_speed``, ``ft.tare_max_force``.
    """

    def __init__(self, model: RobotModel, world_frame: str, log) -> None:
        self.model = model
        self.world_frame = world_frame
        self.log = log
        # in the order they came, and the stamp of the last one that came
        self.wrenches: deque[Wrench] = deque(maxlen=WRENCH_BUFFER)
        self.wrench_last_ns = -1
        self.wrench_synced = True  # the last pairing found the wrench of its own stamp
        self.force_fallback_steps = 0  # states paired with no usable wrench
        # ft.use_torque: the measured moment about the end-effector point (3,) [Nm], world
        # frame, of the last pairing (zero without)
        self.moment = np.zeros(3)
        # the offset ~/tare found (sensor frame), the window being collected (end stamp)
        # and how the last window ended (ok, message)
        self.tare = Tare()  # its offset (6,): force and torque, sensor frame
        self.tare_until_ns: int | None = None
        self.tare_result: tuple[bool, str] | None = None
        self.tared = False  # a ~/tare has succeeded (ft.wait_for_tare: the force loop closes)

    def add(
        self,
        stamp: int,
        frame: str | None,
        force: np.ndarray | None,
        torque: np.ndarray | None = None,
    ) -> None:
        """A wrench that came, in the order they come: its force (3,) [N] and torque (3,)
        [Nm, about the frame's origin] in ``frame`` (None: no torque known, zero), or
        ``force`` None for a refused measurement at ``stamp`` (pairs as no usable one)."""
        # "": no frame (a refused one)
        self.wrenches.append((stamp, frame or "", force, torque))
        self.wrench_last_ns = stamp

    def restart(self, p: dict, stamp: int) -> None:
        """The simulation went back to ``stamp``: the old run's wrenches go (one of the new
        run that came already stays), a tare window being collected is abandoned."""
        if self.tare.collecting:
            self.tare.abandon()
            self.tare_result = (False, "the simulation was reset during the tare window")
        keep = [w for w in self.wrenches if w[0] <= stamp + round(p["wrench_tolerance_s"] * 1e9)]
        self.wrenches.clear()
        self.wrenches.extend(keep)
        self.wrench_last_ns = keep[-1][0] if keep else -1

    def begin_tare(self, p: dict) -> None:
        """Collect the readings of the next ``ft.tare_window_s`` of states (from the next
        one on); :attr:`tare_result` says how it ended."""
        offset = self.tare.offset  # kept until the new window ends
        self.tare = Tare(p["ft.tare_max_joint_speed"], p["ft.tare_max_force"])
        self.tare.offset = offset
        self.tare.begin()
        self.tare_until_ns = None
        self.tare_result = None

    def _tare_sample(
        self, p: dict, stamp: int, reading: np.ndarray, dq: np.ndarray, tool: np.ndarray
    ) -> None:
        """One reading (6,) [N, Nm], sensor frame, of the window being collected."""
        if self.tare_until_ns is None:
            self.tare_until_ns = stamp + round(p["ft.tare_window_s"] * 1e9)
        reason = self.tare.add(reading, dq, tool)
        if reason is not None:
            self.tare_result = (False, reason)
        elif stamp >= self.tare_until_ns:
            n = self.tare.count
            offset = self.tare.finish()
            self.tared = True
            self.tare_result = (
                True,
                f"offset {np.round(offset[:3], 4).tolist()} N and "
                f"{np.round(offset[3:], 4).tolist()} Nm (sensor frame), the mean of {n} readings",
            )

    def force(self, p: dict, stamp: int, q: np.ndarray, dq: np.ndarray | None = None) -> np.ndarray:
        """The measured force (3,) [N], world frame, for the state at ``stamp`` with joint
        positions ``q`` (and velocities ``dq``, for a tare window): the wrench :func:`pair`
        gives, less the tool's weight (``tool.mass`` at ``tool.com``) and the tared offset,
        both in the sensor's frame, turned from that frame into the world frame at ``q``.
        None paired, or it was refused: zero force, counted (:attr:`force_fallback_steps`)
        (and a tare window being collected is abandoned).

        With ``ft.use_torque`` it sets :attr:`moment` too: the wrench's torque, less the
        tool's and the offset's, turned into the world frame and carried from the
        sensor's origin to the end-effector point p, m_p = R τ_s + (o_s − p) × R f_s
        (zero when no wrench qualifies)."""
        w = pair(self.wrenches, stamp, p["max_wrench_age_s"], p["wrench_tolerance_s"])
        self.wrench_synced = w is not None and w[0] == stamp
        use_torque = p["ft.use_torque"]
        if w is None or w[2] is None:
            self.force_fallback_steps += 1
            self.log.warning(
                f"no usable wrench within max_wrench_age_s of the state at "
                f"{stamp * 1e-9:.3f} s: zero force ({self.force_fallback_steps} steps so far)",
                throttle_duration_sec=1.0,
            )
            if self.tare.collecting:
                self.tare.abandon()
                self.tare_result = (False, "no usable wrench paired with a state")
            if use_torque:
                self.moment = np.zeros(3)
            return np.zeros(3)
        mass = p["tool.mass"]
        if not (mass or self.tare.collecting or np.count_nonzero(self.tare.offset) or use_torque):
            # the plain sensor (the default): the reading is the force
            if w[1] == self.world_frame:
                return w[2]
            return np.dot(self.model.link_placement(q, w[1])[0], w[2])
        world = w[1] == self.world_frame
        R, origin = (np.eye(3), np.zeros(3)) if world else self.model.link_placement(q, w[1])
        reading = np.concatenate((w[2], np.zeros(3) if w[3] is None else w[3]))
        tool = tool_wrench(mass, p["tool.com"], R)
        if self.tare.collecting:
            self._tare_sample(p, stamp, reading, np.zeros(self.model.m) if dq is None else dq, tool)
        net = self.tare.apply(reading, tool)
        force = np.dot(R, net[:3])
        if use_torque:  # a wrench's torque is about its frame's origin (world: 0)
            moment = np.dot(R, net[3:]) + np.cross(origin - self.model.ee_position(q), force)
            self.moment = moment
        return force
