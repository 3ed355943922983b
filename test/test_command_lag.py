"""A realtime run's command lags (ric_bringup.analysis.command_lag) and the stability margin that
replays them (ric_bringup.analysis.margin): the lags measured on series whose answer is known by
construction and on a realtime run's bag against the simulator's own count of missed
deadlines; a replayed constant lag against the simulator's measurement delay of as many
steps (the same linear loop), and a replayed lag of 0 against the lockstep margin."""

from __future__ import annotations

import numpy as np
import pytest

from ric_bringup.analysis import command_lag as cl
from ric_bringup.analysis import margin as mg
from ric_bringup.running.scenarios import prepare_config


def _series(applied_from: list[int | None], answered: list[int]) -> dict:
    """A 2-joint run of len(applied_from) steps: state i + 1's effort is the command that
    answered state applied_from[i] (None: zero torque); commands answer the states
    ``answered``, each a distinct torque."""
    n = len(applied_from)
    cmd = {k: np.array([1.0 + k, -2.0 - k]) for k in answered}
    effort = np.zeros((n + 1, 2))
    for i, k in enumerate(applied_from):
        if k is not None:
            effort[i + 1] = cmd[k]
    return {
        "state_t": np.arange(n + 1) * 2e-3,  # 500 Hz
        "effort": effort,
        "cmd_t": np.array(sorted(cmd)) * 2e-3,
        "cmd_effort": np.array([cmd[k] for k in sorted(cmd)]),
    }


def test_lags_of_a_known_sequence():
    """Steps 0..7: on time, on time, the answer to 1 held (2's came late), 2's applied
    late (3 skipped by the controller), 4 on time, zero torque (the watchdog), 4's again
    two steps late... each lag is the step minus the state its torque answered."""
    s = _series([0, 1, 1, 2, 4, None, 4, 7], answered=[0, 1, 2, 4, 7])
    lags = cl.command_lags(s)
    assert lags.tolist() == [0, 0, 1, 1, 0, cl.NO_LAG, 2, 0]
    summary = cl.summary(lags)
    assert summary["steps"] == 8 and summary["unmatched"] == 1 and summary["max"] == 2
    assert summary["share"] == {"0": 4 / 7, "1": 2 / 7, "2": 1 / 7}
    assert summary["mean"] == pytest.approx(4 / 7)
    # replayed: the zero-torque step holds what the drive had, one step older
    assert cl.replayed(lags).tolist() == [0, 0, 1, 1, 0, 1, 2, 0]
    assert cl.replayed(np.array([cl.NO_LAG, cl.NO_LAG, 0])).tolist() == [0, 1, 0]


def test_lags_refuse_a_run_without_commands():
    s = _series([None, None], answered=[])
    s["cmd_t"], s["cmd_effort"] = np.zeros(0), np.zeros((0, 2))
    with pytest.raises(ValueError, match="states and its commands"):
        cl.command_lags(s)


def test_a_replayed_lag_of_zero_is_the_lockstep_margin():
    """Lag 0 at every step: each command answers its own state, the lockstep loop: the
    same parked runs, bit for bit."""
    cfg = prepare_config(None, "ric", True, None, None)
    plain = mg.planned_margin(cfg, 0.1, at_s=[0.05])
    zero = mg.planned_margin(cfg, 0.1, at_s=[0.05], lags=np.zeros(100, dtype=int))
    assert zero.postures[0].rho == plain.postures[0].rho
    assert zero.command_lag["share"] == {"0": 1.0} and plain.command_lag is None
    assert "command lags replayed" in zero.as_dict()["method"]


def test_a_replayed_constant_lag_is_a_measurement_delay_of_as_many_steps():
    """A loop delayed by two steps at the command (the lag replayed) or at the
    measurement (the simulator's perturb.delay_steps 2) is the same linear loop: iiwa_circle
    under ric, parked 50 ms into its path. The two margins within 1 % (the postures are
    those of two planned paths that differ by the delay for 50 ms: a state a little
    apart) and both 10 % or more from the undelayed loop's (the delay matters here)."""
    n = 100
    at = [0.05]
    plain = mg.planned_margin(prepare_config(None, "ric", True, None, "iiwa_circle"), 0.1, at_s=at)
    lagged = mg.planned_margin(
        prepare_config(None, "ric", True, None, "iiwa_circle"),
        0.1,
        at_s=at,
        lags=np.full(n, 2),
    )
    delayed = mg.planned_margin(
        prepare_config(None, "ric", True, {"ric_sim": {"perturb.delay_steps": 2}}, "iiwa_circle"),
        0.1,
        at_s=at,
    )
    s_plain, s_lag, s_delay = (m.postures[0].sigma_per_s for m in (plain, lagged, delayed))
    assert s_lag == pytest.approx(s_delay, rel=0.01), (s_lag, s_delay)
    assert abs(s_lag - s_plain) > 0.1 * abs(s_plain), (s_lag, s_plain)
    assert lagged.postures[0].rho_identified == pytest.approx(
        delayed.postures[0].rho_identified, abs=1e-4
    )


def test_a_lockstep_runs_bag_has_lag_zero_and_no_realtime_lags(tmp_path):
    """An in-process (lockstep) run's bag: every step applied its own state's answer."""
    from ric_bringup.analysis.run_metrics import run

    run(duration=0.2, out=tmp_path / "r", transport="inproc")
    lags = cl.lags_of_recording(tmp_path / "r")
    assert len(lags) == 200 and np.all(lags == 0)
    cfg = prepare_config(None, "ric", True, None, None)
    assert mg.realtime_lags(cfg, tmp_path / "r") is None  # lockstep: nothing to replay
    cfg["ric_sim"]["ros__parameters"]["mode"] = "realtime"
    assert np.array_equal(mg.realtime_lags(cfg, tmp_path / "r"), lags)
    assert mg.realtime_lags(cfg, tmp_path / "nothing") is None


def test_a_realtime_run_replays_its_measured_lags(tmp_path):
    """`ric run --realtime`: its margin replays the lags of its own bag, and the lags
    agree with the simulator's count of missed deadlines (a step whose state's answer had
    not come by its tick: it applied an older answer, lag >= 1, or zero torque). Two
    answers of equal torque (at the limits) cannot be told apart: such a step may read
    lag 0 though it missed (the same torque either way)."""
    from test_run_health import RicRun

    r = RicRun(tmp_path, "--realtime", "--duration", "0.6", "--margin-postures", "1")
    try:
        code, out, err = r.finish(timeout=180)
    finally:
        r.kill()
    assert code in (0, 3, 4), (
        code,
        out,
        err,
    )  # completed; its health and control are the machine's
    m = r.metrics()
    lag = m["stability_margin"]["command_lag"]
    lags = cl.lags_of_recording(r.out)
    assert lag == cl.summary(lags) and lag["steps"] == m["steps"] == 600
    assert "command lags replayed" in out
    from ric_bringup.record.monitor import STEP_TOPICS, series_from_messages
    from ric_bringup.record.recording import deserialize, read_recording

    topics, _ = read_recording(r.out)
    s = series_from_messages({t: deserialize(topics, t) for t in STEP_TOPICS}, {})
    ties = int(np.count_nonzero(np.all(np.diff(s["cmd_effort"], axis=0) == 0, axis=1)))
    late = int(np.count_nonzero(lags >= 1))
    unmatched = int(np.count_nonzero(lags < 0))
    assert late <= m["missed_deadlines"] <= late + unmatched + ties, (m["missed_deadlines"], late)


# the lags a realtime paper run at 500 Hz over forward_effort had (its nodes each on a CPU
# of its own at SCHED_FIFO priority): 12 of its first 946 steps late, one by two steps
MEASURED_LATE = [21, 44, 45, 76, 349, 392, 504, 592, 609, 722, 846, 892]
MEASURED_LAG = [1, 1, 2, 1, 1, 1, 1, 1, 1, 1, 1, 1]


def test_sporadic_lags_at_the_floor_leave_the_margin_of_the_loop():
    """The paper at 500 Hz parked at 0.818 s (its weakest posture), the lags of a
    realtime run replayed: six of them fall in the parked second, all after the
    deviation has decayed to the simulator's floor (the crank's creep, some 1e-3 of the
    start, reached within 0.25 s). They bump that floor; they do not change the decay
    before it, so the margin is the lockstep one (within 2 %: the same decay, fitted down
    to the same floor found in two ways), not the bumped floor read as a neutral mode
    (which the floor rule alone made of it: +0.24 1/s, "marginal")."""
    cfg = prepare_config(None, "ric", True, {"ric_sim": {"rate_hz": 500.0}}, None)
    lags = np.zeros(946, dtype=int)
    lags[MEASURED_LATE] = MEASURED_LAG
    plain = mg.planned_margin(cfg, 1.0, at_s=[0.818])
    late = mg.planned_margin(cfg, 1.0, at_s=[0.818], lags=lags)
    s_plain, s_late = plain.postures[0].sigma_per_s, late.postures[0].sigma_per_s
    assert s_plain < -10.0
    assert s_late == pytest.approx(s_plain, rel=0.02), (s_late, s_plain)
    assert late.command_lag["max"] == 2 and late.command_lag["share"]["1"] == 11 / 946
