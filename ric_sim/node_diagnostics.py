"""The ``ric_sim`` node's /diagnostics: the values of a report and its verdict.

The node reads what the control path changes at one instant, under its lock (its
latency window ``SimNode.latency_us`` and ``SimNode._snapshot``); :func:`report_values`
formats that snapshot and :func:`report_verdict` gives the report's level from the rates
over the last reports (:mod:`ric_msgs_py.diagnostics` holds the window and its
thresholds). Both run outside the lock, while the control path goes on.

Plain Python: no rclpy.
"""

from __future__ import annotations

import numpy as np

from ric_msgs_py import diagnostics as diag
from ric_msgs_py.diagnostics import ERROR, OK, Verdict, Window

# Percentiles of the state-to-command latency are over this many recent commands.
LATENCY_WINDOW = 20_000


def report_values(mode: str, lat: np.ndarray, s: dict) -> dict:
    """What /diagnostics reports but the rejection counts and the window's rates, in
    ``mode`` (lockstep or realtime): ``lat`` the state-to-command latencies of the last
    commands [µs], ``s`` the node's snapshot (``SimNode._snapshot``)."""
    # NaN with no sample yet, computed all the same: the start-up report runs
    # np.percentile's code for the first time (ten times slower than later) before
    # the loop instead of in it. One call for both: each sorts a copy of the window.
    p50, p99 = np.percentile(lat if lat.size else np.full(1, np.nan), [50, 99])
    run_wall = s["run_wall"]
    return {
        "mode": mode,
        "steps": s["steps"],
        "sim_time_s": f"{s['stamp_ns'] * 1e-9:.6f}",
        "achieved_rate_hz": f"{s['achieved_rate']:.1f}",
        # first step to stop_at_s: the run's own pace, free of start-up and the 1 Hz
        # sampling of these diagnostics
        "run_wall_s": "" if run_wall is None else f"{run_wall[0]:.6f}",
        "run_steps": "" if run_wall is None else run_wall[1],
        "missed_deadlines": s["missed_deadlines"],
        "missed_ticks": s["missed_ticks"],
        "stale_commands": s["stale_commands"],
        "clamped_commands": s["clamped_commands"],
        "watchdog_active": s["watchdog_active"],
        "watchdog_trips": s["watchdog_trips"],
        "watchdog_steps": s["watchdog_steps"],
        "latency_us_p50": f"{p50:.1f}",
        "latency_us_p99": f"{p99:.1f}",
        "latency_us_max": f"{s['latency_max_us']:.1f}",
        "latency_samples": s["latency_samples"],
    }


def report_verdict(
    window: Window, mode: str, period_s: float, s: dict, rejected: int, now: float
) -> tuple[int, str, dict]:
    """Level, message and the window's rates of a report of the snapshot ``s`` with
    ``rejected`` commands so far, in ``mode`` at a configured step of ``period_s`` [s];
    ``window`` (the reports' counts) is updated with this one's at ``now`` (monotonic
    [s])."""
    span, (steps, missed, watchdog, rej) = window.update(
        now, (s["steps"], s["missed_deadlines"], s["watchdog_steps"], rejected)
    )
    v = Verdict()
    rates = dict.fromkeys(
        ("rejections_per_s", "missed_deadline_share", "watchdog_share", "rate_fraction"), ""
    )
    rates["window_s"] = f"{span:.1f}"
    if s["watchdog_active"]:
        v.add(ERROR, "watchdog: stale commands, zero torque")
    if span > 0:
        per_step = 1.0 / max(steps, 1)
        rates.update(
            rejections_per_s=f"{rej / span:.1f}",
            missed_deadline_share=f"{missed * per_step:.3f}",
            watchdog_share=f"{watchdog * per_step:.3f}",
        )
        v.check(
            rej / span,
            diag.REJECTED_PER_S,
            f"{rej / span:.1f} rejected commands/s over {span:.0f} s",
        )
        v.check(
            missed * per_step,
            diag.MISSED_DEADLINE_SHARE,
            f"missed deadlines: {100 * missed * per_step:.1f} % of the steps of {span:.0f} s",
        )
        if not s["watchdog_active"]:
            v.check(
                watchdog * per_step,
                diag.WATCHDOG_SHARE,
                f"watchdog braked {100 * watchdog * per_step:.1f} % of the steps of {span:.0f} s",
            )
        # realtime, stepping throughout the window: its rate against the configured
        started = s["run_started"]
        if (
            mode == "realtime"
            and not s["finished"]
            and started is not None
            and started[0] <= now - span
        ):
            fraction = steps / span * period_s
            rates["rate_fraction"] = f"{fraction:.3f}"
            v.check(
                fraction,
                diag.RATE_FRACTION,
                f"{steps / span:.0f} steps/s of {1 / period_s:g} configured",
                below=True,
            )
    if v.problems:
        return v.level, v.message(""), rates
    if s["finished"]:
        message = f"finished at t = {s['stamp_ns'] * 1e-9:.3f} s"
    elif not s["started"]:
        message = "holding at t = 0 until ~/start"
    elif mode == "lockstep" and not s["engaged"]:
        message = "waiting for a controller"
    else:
        message = "running"
    return OK, message, rates
