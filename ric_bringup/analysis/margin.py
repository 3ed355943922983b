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
(:func:`.margin_fit.decay_factor`); one that passes a bound far beyond the effort limits
has diverged.

``rho`` is the spectral radius of the sampled loop's linearisation at that posture, as far
as the kick excites its modes: :func:`.margin_fit.identified_radius` computes that radius
the other way, from the eigenvalues of the one-step map ``d[k+1] = A d[k]`` identified by least
squares from the same parked run (``d`` the differences of the measured state: they
remove the unknown equilibrium), and the tests hold the two to each other.

Postures come from a planned in-process run of the scenario (the run ``ric run`` would
make, before any real run: :func:`planned_margin`) or from a recorded run's params file
(the planned run of the recording's parameters is the recorded run, bit for bit: lockstep).
The states of the postures are snapshots taken during that one run: pybullet's
``saveState``/``restoreState`` (which restores the bodies' positions and velocities; the
crank's constraint and the wall are objects of the world, unchanged) and a copy of the
controller core and of the simulator core's step index and delayed states.

The fits are :mod:`.margin_fit`'s, the snapshots and the parked runs :mod:`.margin_replay`'s;
a run's verdict from the margin is :mod:`.margin_verdict`'s, ``ric margin`` and the margin's
files :mod:`.margin_cli`'s.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .margin_fit import (
    FLOOR,
    _floor,
    decay_above,
    decay_factor,
    fit_span,
    identified_radius,
    window_rms,
)
from .margin_replay import DIVERGED_NM, KICK_SHARE, _loop, _park_once, _Snapshot, _snapshot

WINDOW_S = 0.01  # the envelope's window
# rho within this of 1 cannot be told from 1 with a parked run of PARK_S (the fit's
# resolution): |sigma| below RESOLUTION_PER_S reads "marginal" (no growth resolved:
# stable), sigma above it "unstable".
RESOLUTION_PER_S = 0.5
POSTURES = 12
# the one-step map is identified from at least this many samples per state coordinate
# (fewer: the crank's solver floor is reached early, and the fit is the floor's)
LS_SAMPLES = 10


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


def from_dict(d: dict) -> Margin:
    """A :class:`Margin` from its :meth:`Margin.as_dict`."""
    names = {f.name for f in dataclasses.fields(Posture)}
    return Margin(
        rate_hz=d["rate_hz"],
        command_lag=d.get("command_lag"),
        postures=[Posture(**{k: v for k, v in p.items() if k in names}) for p in d["postures"]],
    )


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
    from ..running.run_config import resolve

    # the params the caller gives decide (not the folder's config.yaml): what it asks of
    # the recording is the run it describes
    if resolve(cfg).sim["mode"] != "realtime":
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
