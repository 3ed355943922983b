"""The runs the stability margin (:mod:`.margin`) is measured on: snapshots of the cores
at postures of a planned run, the control loop stepped as an in-process run steps it
(a realtime run's command lags replayed), and the parked run from a snapshot: the
target held, the clamps and the rate limit lifted, the arm slowed and kicked."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

import ric_msgs_py as contract

# The parked run: this long at most [s] (it stops early once the deviation grew by
# GROWTH_STOP), kicked at its first step with KICK_SHARE of each joint's effort limit
# (alternating in sign, so every joint moves and the kick is no pure self-motion).
PARK_S = 1.0
# ... from the path's velocity there times this: the path's own motion, small (a loop held
# at its target from full speed would first have to stop the arm, a large motion of its
# own: the iiwa's light wrist, stopped from the circle's speed, spins at 30 rad/s)
VELOCITY_SHARE = 0.01
KICK_SHARE = 1e-3
GROWTH_STOP = 1e3
# a parked run has diverged once a torque passes GROWTH_STOP times the largest effort limit
DIVERGED_NM = GROWTH_STOP


UNLIMITED = 1.0e9  # the lifted clamps [Nm]


@dataclass
class _Snapshot:
    k: int
    bullet: int
    state: object
    delayed: deque | None
    world_t: float
    world_steps: int
    world_tau: np.ndarray
    last_valid: np.ndarray
    ctl: object
    # the commands that answered the states before k, oldest first (a replayed lag
    # applies one of them: :func:`_loop`)
    history: tuple = ()


def _copy_core(ctl):
    """A copy of the controller core's state (the model, task and loggers shared)."""
    import pinocchio

    memo = {id(getattr(ctl, n)): getattr(ctl, n) for n in ("model", "task", "log", "rejected")}
    memo[id(pinocchio)] = pinocchio  # a pose move keeps the module (it cannot be copied)
    return copy.deepcopy(ctl, memo)


def _snapshot(sim, ctl, history: tuple = ()) -> _Snapshot:
    w = sim.world
    return _Snapshot(
        sim.k,
        w.client.saveState(),
        sim.state,
        None if sim._delayed is None else deque(sim._delayed, maxlen=sim._delayed.maxlen),
        w.t,
        w.steps,
        w.tau.copy(),
        sim.last_valid.copy(),
        _copy_core(ctl),
        tuple(history),
    )


def _restore(sim, snap: _Snapshot):
    w = sim.world
    w.client.restoreState(snap.bullet)
    w.t, w.steps, w.tau = snap.world_t, snap.world_steps, snap.world_tau.copy()
    sim.k, sim.state, sim.last_valid = snap.k, snap.state, snap.last_valid.copy()
    if snap.delayed is not None:
        sim._delayed = deque(snap.delayed, maxlen=snap.delayed.maxlen)
    return _copy_core(snap.ctl)


# -- the runs ------------------------------------------------------------------------------
def _loop(
    sim,
    ctl,
    ft,
    wrench_frame,
    steps: int,
    target=None,
    on_state=None,
    kick=None,
    bound=math.inf,
    lags=None,
    history: tuple = (),
):
    """Step the cores as :func:`ric_bringup.running.inproc.run_inproc` does, ``steps`` times;
    ``on_state(sim, ctl)`` before each state is answered; ``kick`` (m,) [Nm] added to the
    first command; a parked run (no ``on_state``) stops once a torque passes ``bound``
    [Nm]. With ``lags`` (steps,) [control steps] (a parked run), step i applies the
    command that answered the state ``lags[i]`` steps before its own, as a realtime
    simulator applies a late answer's predecessor (:mod:`.command_lag`); ``history``:
    the commands that answered the states before the first, oldest first (a lag reaching
    further back applies the oldest there is). Returns per step (the command computed
    (m,), dq (m,), the state vector for :func:`.margin_fit.identified_radius`)."""
    from ..running.scenarios import target_send_s

    send_ns = None
    if target is not None:
        send_s = target_send_s(target)
        send_ns = round(send_s * 1e9) if send_s < math.inf else None
    taus, dqs, xs = [], [], []
    # the answers a lag may reach: the newest 1 + max(lags) of them
    reach = 0 if lags is None else int(np.max(lags, initial=0))
    answers: deque = deque(history, maxlen=1 + reach)
    for i in range(steps):
        ns, s = sim.stamp_ns, sim.state
        if on_state is not None:
            on_state(sim, ctl)
        force, torque = ft.wrench(ns, s.force, s.torque)
        if send_ns is not None and ns >= send_ns:
            ctl.target_pose(
                contract.WORLD_FRAME,
                target["target_pose.position"],
                _xyzw(target["target_pose.orientation"]),
                stamp_ns=round(target["target_pose.at_s"] * 1e9),
            )
            send_ns = None
        ctl.add_wrench(ns, wrench_frame, force, torque)
        step = ctl.step(ns, s.q, s.dq)
        if step is None:
            sim.advance(sim.fallback("zero"))
            continue
        tau = step.tau if kick is None or i else step.tau + kick
        taus.append(tau)
        dqs.append(s.dq)
        xs.append(np.concatenate((s.q, s.dq, force, step.force, tau)))
        if on_state is None:  # a parked run: stop once it clearly diverges
            if not np.all(np.abs(tau) < bound):  # (a NaN too)
                break
            if lags is None:
                sim.advance(tau)
            else:
                answers.append(tau)
                sim.advance(answers[max(0, len(answers) - 1 - int(lags[i]))])
        else:
            sim.answer(sim.clamp(step.tau))
    return np.array(taus), np.array(dqs), np.array(xs)


def _xyzw(orientation) -> tuple:
    """The scenario's target orientation as (x, y, z, w) (it is written so)."""
    return tuple(float(v) for v in orientation)


def _slow_down(sim, share: float) -> None:
    """Every body's velocity times ``share`` (arm joints and crank alike: the closed
    chain's velocity constraint is linear, so the scaled motion still meets it), in the
    world and in the states the simulator core publishes (the delayed ones too)."""
    w = sim.world
    c = w.client
    now = w.state()  # the world's own (the published state is d steps older)
    for j, q, dq in zip(w.joints, now.q, now.dq):
        c.resetJointState(w.arm, j, float(q), float(share * dq))
    if w.crank is not None:
        c.resetJointState(w.crank, 0, float(now.crank_angle), float(share * now.crank_velocity))

    def scaled(state):
        out = dataclasses.replace(state, dq=share * state.dq)
        if w.crank is not None:
            out.crank_velocity = share * state.crank_velocity
        return out

    if sim._delayed is not None:
        sim._delayed = deque((scaled(x) for x in sim._delayed), maxlen=sim._delayed.maxlen)
    sim.state = scaled(sim.state)


def _park_once(
    sim, ft_plain, wrench_frame, snap: _Snapshot, rate_hz: float, share: float, lags=None
):
    """One parked run from ``snap``, kicked by ``share`` of each joint's effort limit
    (alternating in sign; 0: not kicked), with the run's command lags ``lags`` (None:
    none) replayed from the snapshot's step on (cyclically past their end): (tau, dq,
    state vectors, its steps, the limits)."""
    from ric_controller.trajectory import Hold

    ctl = _restore(sim, snap)
    t = snap.k * sim.step_ns * 1e-9
    x_d = ctl.trajectory.sample(t)[0]
    ctl.trajectory = Hold(np.asarray(x_d, float).copy())
    ctl.pending_target = None
    ctl.blend = None
    _slow_down(sim, VELOCITY_SHARE)
    # a scheduled push on a link is an input, not part of the loop: none while parked
    push, sim.world._disturbance = sim.world._disturbance, None
    m = ctl.model.m
    ctl.limits = np.full(m, UNLIMITED)
    ctl.params = {**ctl.params, "max_torque_step": 0.0}
    limits = sim.world.effort_limits
    sim.world.effort_limits = np.full(m, UNLIMITED)
    try:
        kick = share * limits * np.where(np.arange(m) % 2, -1.0, 1.0)
        steps = max(30, round(PARK_S * rate_hz))
        bound = DIVERGED_NM * float(np.max(limits))
        replay = None
        if lags is not None and len(lags):
            replay = np.take(np.asarray(lags), np.arange(snap.k, snap.k + steps), mode="wrap")
        tau, dq, x = _loop(
            sim,
            ctl,
            ft_plain,
            wrench_frame,
            steps,
            kick=kick,
            bound=bound,
            lags=replay,
            history=snap.history,
        )
    finally:
        sim.world.effort_limits = limits
        sim.world._disturbance = push
    return tau, dq, x, steps, limits
