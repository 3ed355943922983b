"""How late a run applied its commands: the lag, in control steps, of the command each
step applied behind the state that step started from.

In lockstep the simulator steps from state k with the command that answered state k: a
lag of 0 at every step, the loop the controller was designed for. In realtime it steps on
the wall clock with the newest command it has (:mod:`ric_sim.node`): the answer to state k
when it came within the period, else the answer to an older state (the controller was
late, skipped states, or the transport was slow), held for one more period. A lag of l
at a step is l periods of loop delay there, on top of the measurement delay the
simulator adds (``perturb.delay_steps``). How often each lag occurs depends on the
machine's load, not on the parameters: it is measured from the run's recording, step by
step (:func:`command_lags`), and the stability margin of a realtime run replays it
(:mod:`ric_bringup.analysis.margin`).

The measurement: /joint_states of state k + 1 carries, as its effort, the torque the
motors applied over the step from state k (after the simulator's clamp), and each
command carries the stamp of the state it answered (a forward_effort command carries
none: /ric_controller/torques' first part, stamped alike, stands in for it). A step's
lag is k minus the stamp's step of the newest command, answering a state not after k,
whose torque equals the applied one exactly (the values travel as float64, unchanged).
A step whose applied torque no command has (zero torque: before the first answer, or
the watchdog's brake) has no lag (-1 in the array).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# a command this many steps older than the step is not looked for (a watchdog brakes
# long before: its default is 0.1 s, 100 steps at 1 kHz)
MAX_LAG = 256
NO_LAG = -1  # a step whose applied torque no command has


def command_lags(series: dict) -> np.ndarray:
    """The lag [control steps] of each step's applied command: (N - 1,) ints, entry i
    for the step from the i-th state to the next (NO_LAG where no command has the
    torque applied).

    ``series``: a run's arrays (:func:`ric_bringup.record.monitor.series_from_messages`):
    ``state_t`` (N,) [s], ``effort`` (N, >= m) [Nm], ``cmd_t`` (K,) [s], ``cmd_effort``
    (K, m) [Nm]. ValueError when it holds fewer than two states or no command."""
    if len(series.get("state_t", ())) < 2 or len(series.get("cmd_t", ())) == 0:
        raise ValueError("a run's lags need its states and its commands: the recording has none")
    t = np.asarray(series["state_t"], float)
    step = float(np.median(np.diff(t)))
    k_state = np.rint(t / step).astype(np.int64)
    cmd = np.asarray(series["cmd_effort"], float)
    m = cmd.shape[1]
    by_step = {int(k): i for i, k in enumerate(np.rint(np.asarray(series["cmd_t"]) / step))}
    applied = np.asarray(series["effort"], float)[:, :m]
    lags = np.full(len(t) - 1, NO_LAG, dtype=np.int64)
    for i in range(1, len(t)):
        k = int(k_state[i]) - 1  # the step from state k to this state
        for lag in range(MAX_LAG + 1):
            j = by_step.get(k - lag)
            if j is not None and np.array_equal(cmd[j], applied[i]):
                lags[i - 1] = lag
                break
    return lags


def lags_of_recording(path: str | Path) -> np.ndarray:
    """:func:`command_lags` of a recording's first epoch (up to its first reset)."""
    from ..record.monitor import STEP_TOPICS, series_from_messages
    from ..record.recording import deserialize, read_recording
    from ..record.recording_series import split_recording

    topics, _ = read_recording(path)
    msgs = {t: deserialize(topics, t) for t in (*STEP_TOPICS, "/parameter_events")}
    _, segments, _ = split_recording(msgs)
    first = {
        t: [r for seg in segments if seg["epoch"] == 0 for r in seg["msgs"].get(t, [])]
        for t in STEP_TOPICS
    }
    return command_lags(series_from_messages(first, {}))


def summary(lags: np.ndarray) -> dict:
    """The lags' distribution: ``steps``, ``mean`` and ``max`` [steps] (of the steps that
    have one), ``share`` {lag (a string, as JSON keeps it): share of those steps},
    ``unmatched`` (steps without)."""
    lags = np.asarray(lags)
    known = lags[lags >= 0]
    values, counts = np.unique(known, return_counts=True)
    return {
        "steps": int(len(lags)),
        "unmatched": int(np.count_nonzero(lags < 0)),
        "mean": float(known.mean()) if len(known) else float("nan"),
        "max": int(known.max()) if len(known) else 0,
        "share": {str(int(v)): float(c) / len(known) for v, c in zip(values, counts)},
    }


def replayed(lags: np.ndarray) -> np.ndarray:
    """The lags a parked run replays: an unmatched step (zero torque) as the step before
    it plus one (the drive held what it had: the loop open for that step), the first
    ones as 0."""
    out = np.asarray(lags, dtype=np.int64).copy()
    prev = -1
    for i, v in enumerate(out):
        if v < 0:
            out[i] = prev + 1
        prev = int(out[i])
    return out
