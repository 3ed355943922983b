"""The stability margin of the sampled closed loop at postures along a run's path.

The loop is everything one control step does: the law, the force filter, the measurement
delay, the rate, the crank's closed chain or the wall's contact. Whether it is stable at a
posture is measured, not guessed: the very cores a run steps
(:func:`ric_bringup.running.inproc.build`) are *parked* at that posture, the target held
there (the trajectory frozen at that time: zero target velocity and acceleration), the
torque clamps and the rate limit lifted (the margin is of the linear loop: a clamp only
hides growth), the F/T noise off (a stable loop driven by noise never decays below it), and
the arm let go from the state the path had there (its own velocity) with a small fixed kick
on every joint. The deviation then decays (a stable loop) or grows (an unstable one) by a
factor ``rho`` per step, which the envelope of the joint velocity gives
(:func:`decay_factor`); one that passes a bound far beyond the effort limits has diverged.

``rho`` is the spectral radius of the sampled loop's linearisation at that posture, as far
as the kick excites its modes: :func:`identified_radius` computes that radius the other
way, from the eigenvalues of the one-step map ``d[k+1] = A d[k]`` identified by least
squares from the same parked run (``d`` the differences of the measured state: they
remove the unknown equilibrium), and the tests hold the two to each other.

Postures come from a planned in-process run of the scenario (the run ``ric run`` would
make, before any real run: :func:`planned_margin`) or from a recorded run's params file
(the planned run of the recording's parameters is the recorded run, bit for bit: lockstep).
The states of the postures are snapshots taken during that one run: pybullet's
``saveState``/``restoreState`` (which restores the bodies' positions and velocities; the
crank's constraint and the wall are objects of the world, unchanged) and a copy of the
controller core and of the simulator core's step index and delayed states.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import sys
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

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
WINDOW_S = 0.01  # the envelope's window
FLOOR = 1e-12  # an envelope below this (Nm per step², rad/s) is rounding
# the simulator's floor is reached when the envelope rose this far above it; a decay is
# fitted down to this factor above it
FLOOR_REACHED = 30.0
FLOOR_MARGIN = 10.0
# the last fifth of the envelope is a floor when it changes by less than this factor
FLAT = 2.0
# ... and scatters about its line by more than this (in ln), or lies this far below the peak
SCATTER = 0.02
RELATIVE_FLOOR = 1e-3
FLAT_CREEP = 1.2
# rho within this of 1 cannot be told from 1 with a parked run of PARK_S (the fit's
# resolution): |sigma| below RESOLUTION_PER_S reads "marginal" (no growth resolved:
# stable), sigma above it "unstable".
RESOLUTION_PER_S = 0.5
POSTURES = 12
# the one-step map is identified from at least this many samples per state coordinate
# (fewer: the crank's solver floor is reached early, and the fit is the floor's)
LS_SAMPLES = 10
UNLIMITED = 1.0e9  # the lifted clamps [Nm]


@dataclass
class Posture:
    """The margin at one posture of the path.

    Attributes:
        t_s: the time of the path the posture is at [s].
        q_deg: the joint angles there (m,) [deg].
        rho: the deviation's growth factor per control step (< 1: it decays).
        sigma_per_s: the decay rate ln(rho) * rate_hz [1/s] (< 0: it decays).
        rho_identified: the spectral radius of the identified one-step map (nan: not
            computed).
        diverged: the parked run grew by GROWTH_STOP before its end.
    """

    t_s: float
    q_deg: list
    rho: float
    sigma_per_s: float
    rho_identified: float = math.nan
    diverged: bool = False

    @property
    def margin_per_s(self) -> float:
        """-sigma [1/s]: how fast a deviation dies out (< 0: it grows)."""
        return -self.sigma_per_s

    @property
    def stable(self) -> bool:
        """A deviation does not grow here (σ below the resolution; a marginal one too)."""
        return bool(math.isfinite(self.sigma_per_s) and self.sigma_per_s < RESOLUTION_PER_S)

    @property
    def marginal(self) -> bool:
        """|σ| within the resolution: neither decay nor growth is resolved (a neutral
        mode, such as a self-motion without stiffness)."""
        return bool(abs(self.sigma_per_s) < RESOLUTION_PER_S)


@dataclass
class Margin:
    """The margin along a path: per posture, the weakest, and the verdict.

    ``command_lag``: the distribution of the command lags the parked runs replayed
    (:func:`.command_lag.summary`; a realtime run's), or None: every command answered
    its own state (lockstep)."""

    rate_hz: float
    postures: list = field(default_factory=list)
    command_lag: dict | None = None

    @property
    def weakest(self) -> Posture:
        """The posture of the largest σ (one without a fit, σ nan, only when no posture
        has one: an arm pinned at its joint stops gives no motion to fit)."""
        fitted = [p for p in self.postures if math.isfinite(p.sigma_per_s)]
        return max(fitted, key=lambda p: p.sigma_per_s) if fitted else self.postures[0]

    @property
    def stable(self) -> bool:
        return bool(self.postures) and all(p.stable for p in self.postures)

    def as_dict(self) -> dict:
        w = self.weakest
        return {
            "method": "parked run decay (target held, clamps lifted)"
            + ("" if self.command_lag is None else ", the run's command lags replayed"),
            "rate_hz": self.rate_hz,
            "command_lag": self.command_lag,
            "resolution_per_s": RESOLUTION_PER_S,
            "stable": self.stable,
            "weakest": {**dataclasses.asdict(w), "margin_per_s": w.margin_per_s},
            "postures": [
                {
                    **dataclasses.asdict(p),
                    "margin_per_s": p.margin_per_s,
                    "stable": p.stable,
                    "marginal": p.marginal,
                }
                for p in self.postures
            ],
        }


# -- the envelope's growth ---------------------------------------------------------------
def window_rms(e: np.ndarray, w: int) -> np.ndarray:
    """RMS of ``e`` (n,) over consecutive windows of ``w`` samples (the last partial one
    dropped)."""
    n = len(e) // w
    return np.sqrt(np.mean(e[: n * w].reshape(n, w) ** 2, axis=1))


def _theil_sen(x: np.ndarray, y: np.ndarray) -> float:
    """The median of the slopes between all pairs of points at least a quarter of the
    span apart: a line fit that isolated bursts (the constraint solver's) do not pull."""
    i, j = np.triu_indices(len(x), k=max(1, len(x) // 4))
    return float(np.median((y[j] - y[i]) / (x[j] - x[i])))


def _floor(env: np.ndarray) -> float | None:
    """The envelope's floor, or None when it reaches none: the median of its last fifth
    when that fifth is flat (it changes by less than FLAT over it, its slope fitted) and
    scatters about its line by more than SCATTER (the constraint solver's noise), or
    when it is flatter still (less than FLAT_CREEP) and lies more than 1/RELATIVE_FLOOR
    below the peak (rounding; or the crank's creep under load: pybullet's constraint
    lets a loaded handle creep at some 5e-4 rad/s, a steady, smooth velocity). A slow
    mode, smooth, is no floor: it is fitted."""
    tail = env[-max(3, len(env) // 5) :]
    if not np.all(tail > 0):
        return FLOOR
    x, y = np.arange(len(tail), dtype=float), np.log(tail)
    slope = _theil_sen(x, y)
    change = abs(slope) * len(tail)
    scatter = float(np.std(y - slope * x - np.median(y - slope * x)))
    noisy = change < math.log(FLAT) and scatter > SCATTER
    creep = change < math.log(FLAT_CREEP) and tail.max() < RELATIVE_FLOOR * env.max()
    return max(FLOOR, float(np.median(tail))) if noisy or creep else None


def fit_span(env: np.ndarray) -> tuple[int, int]:
    """The windows [start, end) of the envelope ``env`` a decay is fitted over.

    The simulator has a floor of its own (the crank's constraint solver leaves a ripple of
    some 0.05 Nm in the torque's second difference and 5e-4 rad/s in the joint velocity of
    an arm at rest), so a decay is fitted from the envelope's peak down to
    ``FLOOR_MARGIN`` times the floor (:func:`_floor`), over
    the later half of those windows (the early ones carry the fast modes that die first:
    the slowest mode is what the margin is). When no floor is reached (a slow decay, or
    growth): the later half of all the windows."""
    n = len(env)
    floor = _floor(env)
    peak = int(np.argmax(env))
    end = n
    if floor is not None and env[peak] > FLOOR_REACHED * floor:
        below = np.flatnonzero(env[peak:] < FLOOR_MARGIN * floor)
        end = peak + (int(below[0]) if len(below) else n - peak)
    else:
        peak = 1  # after the kick's window
    start = peak + (end - peak) // 2 if end - peak >= 6 else peak
    return start, end


def decay_factor(signal: np.ndarray, w: int) -> float:
    """The per-sample growth factor of the envelope of ``signal`` (n, c): the windowed RMS
    (``w`` samples) of its norm over the channels, its log fitted by a line
    (:func:`_theil_sen`) over :func:`fit_span`'s windows. nan when fewer than 3 windows
    qualify."""
    e = np.sqrt(np.sum(np.asarray(signal, float) ** 2, axis=1))
    env = window_rms(e, w)
    if len(env) < 4 or not np.all(np.isfinite(env)):
        return math.nan
    start, end = fit_span(env)
    idx = np.arange(start, end)
    idx = idx[env[idx] > FLOOR]
    if len(idx) < 3:
        return math.nan
    slope = _theil_sen(idx.astype(float), np.log(env[idx]))
    return float(math.exp(slope / w))


def decay_above(signal: np.ndarray, floor: float, w: int) -> float:
    """The per-sample growth factor of the envelope of ``signal`` (n, c), as
    :func:`decay_factor`, fitted from its peak down to FLOOR_MARGIN times ``floor`` (the
    simulator's own floor, measured apart), over the later half of those windows; when
    it never gets down there (a slow decay, or growth), over the later half of all of
    them. nan when fewer than 3 windows qualify."""
    env = window_rms(np.sqrt(np.sum(np.asarray(signal, float) ** 2, axis=1)), w)
    n = len(env)
    if n < 4 or not np.all(np.isfinite(env)):
        return math.nan
    peak = int(np.argmax(env))
    below = np.flatnonzero(env[peak:] < FLOOR_MARGIN * floor)
    if len(below) and env[peak] > FLOOR_REACHED * floor:
        end = peak + int(below[0])
        start = peak + (end - peak) // 2 if end - peak >= 6 else peak
    else:
        start, end = 1 + (n - 1) // 2, n
    idx = np.arange(start, end)
    idx = idx[env[idx] > FLOOR]
    if len(idx) < 3:
        return math.nan
    return float(math.exp(_theil_sen(idx.astype(float), np.log(env[idx])) / w))


def identified_radius(x: np.ndarray) -> float:
    """The spectral radius of A in d[k+1] = A d[k], d the first differences of the state
    samples ``x`` (n, c), fitted by least squares (each channel scaled to unit RMS; the
    min-norm solution, so directions the data never moves in read as eigenvalue 0)."""
    d = np.diff(np.asarray(x, float), axis=0)
    scale = np.sqrt(np.mean(d**2, axis=0))
    keep = scale > 0
    d = d[:, keep] / scale[keep]
    X, Y = d[:-1], d[1:]
    A = np.linalg.lstsq(X, Y, rcond=1e-10)[0].T
    return float(np.max(np.abs(np.linalg.eigvals(A))))


# -- snapshots -----------------------------------------------------------------------------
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
    (m,), dq (m,), the state vector for :func:`identified_radius`)."""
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


def _parked(sim, ft_plain, wrench_frame, snap: _Snapshot, rate_hz: float, lags=None) -> Posture:
    """The margin at the posture of ``snap``, from one kicked parked run.

    (Tried too: the deviation of the kicked run from the same run unkicked, which would
    cancel what the simulator does on its own. It does not cancel the loaded crank's
    creep, which the kick changes: the two runs' velocities part by a steady amount that
    reads as a neutral mode. The floor rules of :func:`_floor` handle the creep.)"""
    tau, dq, x, steps, limits = _park_once(
        sim, ft_plain, wrench_frame, snap, rate_hz, KICK_SHARE, lags
    )
    t = snap.k * sim.step_ns * 1e-9
    w = max(3, round(WINDOW_S * rate_hz))
    diverged = len(tau) < steps
    if diverged:
        # it grew from the kick's size past DIVERGED_NM times the limit within len(tau)
        # steps: at least this factor per step (a fit needs more windows than it took)
        grown = DIVERGED_NM / KICK_SHARE
        rho = grown ** (1.0 / max(1, len(tau)))
        start, end = 0, 0
    else:
        # the joint velocity: every mode of the loop moves the joints. (The torque's
        # second difference, tried too, has floors of its own: the crank's constraint
        # solver leaves 0.05 Nm of it under load and 1e-10 Nm at rest, above where the
        # joint velocity still decays cleanly, and a fit cannot tell a floor from a slow
        # mode; a loop that diverges is caught by the torque's bound above.)
        rho = decay_factor(dq, w)
        if lags is not None and np.any(
            np.take(np.asarray(lags), np.arange(snap.k, snap.k + steps), mode="wrap")
        ):
            # A lag replayed while the deviation is down at the simulator's floor bumps
            # that floor (the command the crank's creep changes, applied a step late),
            # and the floor rules of _floor cannot tell the bumps from a slow mode: the
            # floor is then the one the same parked run without the lags settles to,
            # and the decay is fitted down to it. (Without a lag in the parked second
            # the lockstep margin, as it is.)
            dq0 = _park_once(sim, ft_plain, wrench_frame, snap, rate_hz, KICK_SHARE)[1]
            floor = _floor(window_rms(np.sqrt(np.sum(dq0**2, axis=1)), w))
            above = decay_above(dq, floor, w) if floor is not None else math.nan
            if math.isfinite(above):
                rho = above
        # the one-step map is identified over the span the joint velocity is fitted over
        env = window_rms(np.sqrt(np.sum(dq**2, axis=1)), w)
        if not math.isfinite(rho) and len(env) and np.all(np.isfinite(env)) and env.max() > 0:
            # too few windows above the floor to fit: the deviation fell to the floor
            # within a window or two of its peak. At least the decay from the peak to the
            # floor over the rest of the run, a margin on the safe side
            peak = int(np.argmax(env))
            floor = max(FLOOR, float(np.median(env[-max(2, len(env) // 5) :])))
            if floor < env[peak]:
                rho = (floor / env[peak]) ** (1.0 / ((len(env) - peak) * w))
        start, end = fit_span(env) if len(env) >= 4 else (0, len(x) // w)
        start, end = start * w, end * w
    sigma = math.log(rho) * rate_hz if rho > 0 else math.nan
    q = snap.state.q
    return Posture(
        t_s=t,
        q_deg=[round(float(v), 3) for v in np.degrees(q)],
        rho=rho,
        sigma_per_s=sigma,
        rho_identified=(
            identified_radius(x[start:end]) if end - start >= LS_SAMPLES * x.shape[1] else math.nan
        ),
        diverged=diverged,
    )


def planned_margin(
    cfg: dict,
    duration: float,
    postures: int = POSTURES,
    at_s: list | None = None,
    lags: np.ndarray | None = None,
) -> Margin:
    """The margin at ``postures`` postures evenly in time over ``duration`` [s] of the
    lockstep run of the params file ``cfg`` (prepared as :func:`ric_bringup.run`
    prepares it), the first at t = 0, the last at the end; or at the times ``at_s`` [s]
    (within the duration) instead. ValueError: no postures, or a duration not above 0.

    ``lags``: a realtime run's command lags, per step (:func:`.command_lag.command_lags`):
    the parked loop at the posture of step k then applies each command as late as the
    run applied its commands from step k on (:func:`_loop`; the path itself is the
    lockstep one, the planned path). None: every command answers its own state, as in
    lockstep."""
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration {duration}: simulated seconds, a finite number above 0")
    if int(postures) < 1 and not at_s:
        raise ValueError(f"postures {postures}: at least 1")
    from ric_sim.ft_output import FtOutput, ft_output

    from ..running.inproc import build
    from ..running.scenarios import run_params

    lag_summary = None
    if lags is not None:
        from .command_lag import replayed, summary

        lag_summary = summary(lags)
        lags = replayed(lags)
    sim, sim_p, ctl, ctl_p = build(cfg, "ric_margin")
    # the margin is the law's: the guard's hold would stop a diverging path at its trip
    # and park the hold instead of the loop
    ctl.params = {**ctl.params, "guard.enabled": False}
    try:
        rate = sim_p["rate_hz"]
        n = max(1, round(duration * rate))
        if at_s:
            at = sorted({min(n - 1, max(0, round(t * rate))) for t in at_s})
        else:
            n_post = int(postures)
            at = sorted({min(n - 1, round(i * n / max(1, n_post - 1))) for i in range(n_post)})
        snaps: list[_Snapshot] = []

        # the commands that answered the latest states (a replayed lag reaches back)
        depth = 1 + (0 if lags is None else int(np.max(lags, initial=0)))
        recent: deque = deque(maxlen=depth)

        def take(sim_, ctl_):
            if sim_.k:
                recent.append(sim_.last_valid.copy())  # the answer to state k - 1
            if len(snaps) < len(at) and sim_.k == at[len(snaps)]:
                snaps.append(_snapshot(sim_, ctl_, tuple(recent)))

        ft = ft_output(sim_p)
        frame = sim.world.wrench_frame
        _loop(sim, ctl, ft, frame, n, target=run_params(cfg), on_state=take)
        # the noise off: a stable loop driven by noise never decays below it
        ft_plain = FtOutput(sim_p["ft.bias"], 0.0, sim_p["ft.seed"])
        out = Margin(rate_hz=rate, command_lag=lag_summary)
        for snap in snaps:
            out.postures.append(_parked(sim, ft_plain, frame, snap, rate, lags))
        for snap in snaps:
            sim.world.client.removeState(snap.bullet)
        return out
    finally:
        sim.world.close()


def margin_of_run(folder: str | Path, postures: int = POSTURES) -> Margin:
    """The margin along a recorded run's path: its params file's planned run (a lockstep
    run is deterministic, so it is the recorded run), over its duration; a realtime
    run's with its command lags replayed (:func:`realtime_lags`)."""
    import yaml

    from ..running.run_config import run_config_of

    folder = Path(folder)
    cfg = yaml.safe_load((folder / "params.yaml").read_text())
    stop = float(run_config_of(folder, cfg).sim["stop_at_s"])
    if stop <= 0:
        raise ValueError(f"{folder}/params.yaml has no ric_sim stop_at_s: not a run's folder")
    return planned_margin(cfg, stop, postures, lags=realtime_lags(cfg, folder))


def realtime_lags(cfg: dict, recording: str | Path | None) -> np.ndarray | None:
    """The command lags of a realtime run's ``recording`` (:mod:`.command_lag`), or None
    for a lockstep run (its simulator applies each state's own answer: lag 0; a missed
    deadline there fails the run's health) or a run without a recording. ValueError: a
    realtime recording whose lags cannot be measured (no states or no commands)."""
    from ..record.bag import bag_file
    from ..running.run_config import run_config_of

    if run_config_of(recording, cfg).sim["mode"] != "realtime":
        return None
    if recording is None:
        return None
    try:
        if not bag_file(recording).is_file():
            return None
    except (OSError, ValueError, KeyError):
        return None
    from .command_lag import lags_of_recording

    return lags_of_recording(recording)


# -- the verdict -------------------------------------------------------------------------
def verdict(m: dict, margin: dict | None) -> dict:
    """The stability verdict of a run's metrics ``m`` (changed in place and returned),
    from the ``margin`` along its path (:meth:`Margin.as_dict`; None: not computed) and
    the run itself (docs/metrics.md):

    - ``stable``: every torque and state finite, the loop stable at every posture of the
      path (its margin above the resolution), and no oscillation left at the end of the
      run that the measured force does not explain (``torque_ripple_unexplained_nm``
      below the signal rule's limit: a limit cycle of something the linear loop does not
      have, a joint stop). Without a margin, the signal rule's verdict;
    - ``stable_signals``: the signal rule's verdict (:func:`metrics.torque_stability`),
      kept as evidence beside its columns;
    - ``stable_by``: which of the two decided; ``stability_problems``: why not stable;
    - ``margin_weakest_per_s``, ``margin_weakest_rho``, ``margin_weakest_t_s``: the
      weakest posture's margin (−σ [1/s]), growth factor per step and time of the path.
    """
    from .metrics import RIPPLE_LIMIT_NM

    signals = bool(m.get("stable_signals", m.get("stable", False)))
    m["stable_signals"] = signals
    problems = []
    if not m.get("finite", True):
        problems.append("a torque or state was not finite")
    if margin is None:
        m["stable_by"] = "signals"
        if signals:
            m["stable"] = not problems
        else:
            m["stable"] = False
            problems.append("the torque's signals (saturation, rate limit, ripple growth)")
        m["stability_problems"] = problems
        _control_again(m)
        return m
    m["stable_by"] = "margin"
    m["stability_margin"] = margin
    w = margin["weakest"]
    m["margin_weakest_per_s"] = w["margin_per_s"]
    m["margin_weakest_rho"] = w["rho"]
    m["margin_weakest_t_s"] = w["t_s"]
    if not margin["stable"]:
        problems.append(
            f"the loop is not stable at t = {w['t_s']:.3f} s of the path "
            f"(rho {w['rho']:.4g} per step, sigma {w['sigma_per_s']:.4g} 1/s"
            + (", diverged" if w.get("diverged") else "")
            + ")"
        )
    unexplained = m.get("torque_ripple_unexplained_nm", 0.0)
    if isinstance(unexplained, float) and unexplained >= RIPPLE_LIMIT_NM:
        problems.append(
            f"an oscillation of {unexplained:.3g} Nm the measured force does not explain "
            "lasts to the end of the run"
        )
    m["stable"] = not problems
    m["stability_problems"] = problems
    _control_again(m)
    return m


def _control_again(m: dict) -> None:
    """The control verdict follows the stability verdict just made (it was first made
    from the recording's)."""
    if "control_ok" in m:
        from .control_verdict import control_verdict

        m.update(control_verdict(m))


def summary_line(m: dict) -> str:
    """The verdict's line of a run's summary."""
    if "stable" not in m:
        return ""
    by = m.get("stable_by", "signals")
    if by == "margin":
        margin = (
            f"weakest margin {m['margin_weakest_per_s']:.3g} 1/s "
            f"(rho {m['margin_weakest_rho']:.6f} per step) at t = {m['margin_weakest_t_s']:.3f} s"
        )
        if abs(m["margin_weakest_per_s"]) < RESOLUTION_PER_S:
            margin += " (marginal: neither decay nor growth resolved)"
        lag = (m.get("stability_margin") or {}).get("command_lag")
        if lag:
            margin += (
                f", the run's command lags replayed (mean {lag['mean']:.2f} steps, "
                f"max {lag['max']}, lag 0 in {100 * lag['share'].get('0', 0.0):.0f} % of the steps)"
            )
    else:
        margin = "no margin computed: the torque's signals decided"
    head = "stable" if m["stable"] else "NOT STABLE: " + "; ".join(m.get("stability_problems", []))
    return f"{head}; {margin}"


# -- output ------------------------------------------------------------------------------
def table(margin: Margin) -> str:
    """The margin per posture, as text lines."""
    lines = [
        f"{'t [s]':>7} {'rho/step':>10} {'sigma [1/s]':>12} {'rho (LS)':>10}  verdict  q [deg]"
    ]
    for p in margin.postures:
        lines.append(
            f"{p.t_s:7.3f} {p.rho:10.6f} {p.sigma_per_s:12.3f} {p.rho_identified:10.6f}  "
            f"{('marginal' if p.marginal else 'stable  ') if p.stable else 'UNSTABLE'} "
            f"{', '.join(f'{v:.1f}' for v in p.q_deg)}" + ("  (diverged)" if p.diverged else "")
        )
    return "\n".join(lines)


def plot(margin: Margin, path: Path, title: str = "") -> Path:
    """The margin −σ over the path (a point per posture; red: not stable)."""
    from .figures import headless
    from .figures import save as save_fig

    plt = headless()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    t = [p.t_s for p in margin.postures]
    mg = [p.margin_per_s for p in margin.postures]
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhspan(-RESOLUTION_PER_S, RESOLUTION_PER_S, color="0.85", lw=0)
    ax.plot(t, mg, "-", color="0.6", lw=1)
    for p in margin.postures:
        ax.plot(p.t_s, p.margin_per_s, "o" if p.stable else "x", color="C0" if p.stable else "C3")
    if any(not p.stable for p in margin.postures):
        ax.set_yscale("symlog", linthresh=10.0)
    w = margin.weakest
    ax.annotate(f"weakest {w.margin_per_s:.3g} 1/s", (w.t_s, w.margin_per_s))
    ax.set_xlabel("posture: time of the path [s]")
    ax.set_ylabel("margin -sigma [1/s]")
    ax.set_title(title or "stability margin along the path (> 0: a deviation decays)")
    return save_fig(fig, path)


# exit code of ``ric margin`` when the loop is not stable at some posture of the path
EXIT_NOT_STABLE = 4


def write(margin: Margin, out: Path, title: str = "") -> tuple[Path, Path]:
    """``margin.json`` and ``margin.png`` in ``out`` (created)."""
    import json

    out.mkdir(parents=True, exist_ok=True)
    js = out / "margin.json"
    js.write_text(json.dumps(margin.as_dict(), indent=2))
    return js, plot(margin, out / "margin.png", title)


def from_dict(d: dict) -> Margin:
    """A :class:`Margin` from its :meth:`Margin.as_dict`."""
    names = {f.name for f in dataclasses.fields(Posture)}
    return Margin(
        rate_hz=d["rate_hz"],
        command_lag=d.get("command_lag"),
        postures=[Posture(**{k: v for k, v in p.items() if k in names}) for p in d["postures"]],
    )


def cli(args) -> int:
    """``ric margin``: the margin along a scenario's planned path or a recorded run's."""
    import time

    from ric_msgs_py.params import ParameterConfigError

    from ..errors import RunError
    from ..running.run_config import resolve
    from ..running.scenarios import prepare_config, run_params

    started = time.monotonic()
    try:
        if args.run:
            folder = Path(args.run)
            if not (folder / "params.yaml").is_file():
                print(
                    f"ric margin: {folder} holds no params.yaml: not a run's folder",
                    file=sys.stderr,
                )
                return 2
            margin = margin_of_run(folder, args.postures)
            out = Path(args.out) if args.out else folder
            what = str(folder)
        else:
            cfg = prepare_config(args.config, args.mode, True, None, args.scenario)
            section = run_params(cfg)
            ctl = resolve(cfg).controller
            duration = (
                args.duration
                or section["duration_s"]
                or (ctl["trajectory.start_s"] + ctl["trajectory.t_f"] + 1.0)
            )
            margin = planned_margin(cfg, float(duration), args.postures)
            mode = ctl["mode"]
            name = Path(str(args.scenario or "crank_task")).stem
            out = Path(args.out or Path("runs") / f"margin-{name}-{mode}")
            over = f" + {args.config}" if args.config and args.scenario else ""
            what = f"{name}{over}, mode {mode}, {duration:g} s planned"
    except (RunError, ParameterConfigError, ValueError, OSError) as exc:
        print(f"ric margin: {exc}", file=sys.stderr)
        return 2
    print(
        f"ric margin: {what}: {len(margin.postures)} postures, parked {PARK_S:g} s each "
        f"({time.monotonic() - started:.1f} s)"
    )
    if margin.command_lag:
        lag = margin.command_lag
        print(
            f"a realtime run: its command lags replayed in every parked run (mean "
            f"{lag['mean']:.2f} steps, max {lag['max']}, lag 0 in "
            f"{100 * lag['share'].get('0', 0.0):.1f} % of its {lag['steps']} steps)"
        )
    print(table(margin))
    w = margin.weakest
    print(
        f"weakest posture: t = {w.t_s:.3f} s, q = [{', '.join(f'{v:.2f}' for v in w.q_deg)}] deg: "
        f"rho {w.rho:.6f} per step, sigma {w.sigma_per_s:.3f} 1/s, margin {w.margin_per_s:.3f} 1/s"
    )
    js, png = write(margin, out, f"stability margin: {what}")
    print(f"margin: {js}\nfigure: {png}")
    if margin.stable:
        print("stable at every posture of the path")
        return 0
    bad = [p for p in margin.postures if not p.stable]
    print(
        f"ric margin: NOT stable at {len(bad)} of {len(margin.postures)} postures "
        f"(t = {', '.join(f'{p.t_s:.3f}' for p in bad)} s)",
        file=sys.stderr,
    )
    return EXIT_NOT_STABLE


def add_parser(sub) -> None:
    """The ``ric margin`` subcommand."""
    p = sub.add_parser(
        "margin",
        help="the stability margin of the sampled loop at postures along a scenario's "
        "path (or a recorded run's): per posture, the weakest, a figure",
    )
    p.add_argument("run", nargs="?", help="a run's folder (its params.yaml): its path")
    p.add_argument("--scenario", help="scenario name or params file (default: the paper's crank)")
    p.add_argument("--config", help="ROS 2 params file, over the scenario (or alone)")
    p.add_argument("--mode", choices=["conventional", "ric", "consistent"])
    p.add_argument("--duration", type=float, help="simulated seconds of the path")
    p.add_argument(
        "--postures",
        type=int,
        default=POSTURES,
        help=f"postures along the path (default {POSTURES})",
    )
    p.add_argument(
        "--out",
        help="folder of margin.json and margin.png "
        "(default: the run's folder, or runs/margin-<scenario>-<mode>)",
    )
    p.set_defaults(func=cli)


# postures of the margin a ``ric run`` computes before it runs (fewer than ``ric margin``'s
# default: it runs before every run)
RUN_POSTURES = 8


def add_run_options(parser) -> None:
    """``ric run``'s margin options."""
    parser.add_argument(
        "--no-margin",
        action="store_true",
        help="do not compute the stability margin along the path after the run "
        "(the verdict then comes from the torque's signals alone)",
    )
    parser.add_argument(
        "--margin-postures",
        type=int,
        default=RUN_POSTURES,
        metavar="K",
        help=f"postures of the margin along the path (default {RUN_POSTURES})",
    )


def run_margin(
    cfg: dict, duration: float, postures: int, recording: str | Path | None = None
) -> dict | None:
    """The margin along the path of a run's parameters (:meth:`Margin.as_dict`), or None when its
    parameters cannot build the cores (the run itself then says why). A realtime run's
    ``recording`` gives the command lags its parked runs replay (:func:`realtime_lags`)."""
    from ric_msgs_py.params import ParameterConfigError

    try:
        lags = realtime_lags(cfg, recording)
    except ValueError:
        lags = None  # nothing to measure (the run's metrics say it answered nothing)
    try:
        return planned_margin(cfg, duration, postures, lags=lags).as_dict()
    except ParameterConfigError:
        return None


def saved_margin(recording: Path) -> dict | None:
    """The margin a run computed (``margin.json`` in its folder), or None."""
    import json

    path = (recording if recording.is_dir() else recording.parent) / "margin.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None
