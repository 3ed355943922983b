"""The ``ric_sim`` node's /diagnostics and timing: the values of a report and its
verdict, and the node's side of them.

The node reads what the control path changes at one instant, under its lock (its
latency window :meth:`SimReports.latency_us` and :meth:`SimReports._snapshot`);
:func:`report_values` formats that snapshot and :func:`report_verdict` gives the report's
level from the rates over the last reports (:mod:`ric_msgs_py.diagnostics` holds the
window and its thresholds). Both run outside the lock, while the control path goes on.

:class:`SimReports` is a part of :class:`~ric_sim.node.SimNode` (a mixin): the latency
ring the commands fill, the missed deadlines, the 1 Hz report (the executor's timer) and
``timing_log``, written when the node is destroyed. Plain Python: no rclpy.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque

import numpy as np

import ric_msgs_py as contract
from ric_msgs_py import diagnostics as diag
from ric_msgs_py.diagnostics import ERROR, OK, DiagnosticsReport, Verdict, Window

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


class SimReports:
    """The node's timing and /diagnostics (see module docstring): ``pub_diag`` publishes
    them."""

    def _init_reports(self) -> None:
        """The timing kept for the reports and ``timing_log``, and the report itself."""
        self.missed_deadlines = 0
        # Latency of the last LATENCY_WINDOW commands (a ring), and the worst of the run.
        self._latency = np.full(LATENCY_WINDOW, np.nan)
        self._latency_sent = np.full(LATENCY_WINDOW, np.nan)  # when each of those went out
        self._missed_at = deque(maxlen=LATENCY_WINDOW)  # monotonic time of each miss
        self.latency_samples = 0
        self.latency_max_us = math.nan
        self._rate_window = (time.monotonic(), 0)
        self.achieved_rate = 0.0
        self._run_started = None  # (wall time, step) of the first step
        self._run_wall = None  # (wall seconds, steps) from the first step to stop_at_s
        self._report = DiagnosticsReport(f"{contract.SIM_NODE}: loop", "pybullet")
        self._window = Window()  # the reports' counts, for the rates of their level

    def _restart_timing(self) -> None:
        """~/reset: the latencies and the run's pace start over (the missed deadlines and
        their times are kept)."""
        self._run_started, self._run_wall = None, None
        self._latency[:] = np.nan
        self._latency_sent[:] = np.nan
        self.latency_samples, self.latency_max_us = 0, math.nan

    def _record_latency(self, us: float, sent: float) -> None:
        """A command's latency ``us`` [µs] after its state went out at ``sent`` (monotonic
        [s]), into the ring."""
        i = self.latency_samples % LATENCY_WINDOW
        self._latency[i] = us
        self._latency_sent[i] = sent
        self.latency_samples += 1
        if not us <= self.latency_max_us:  # also the first (max is NaN)
            self.latency_max_us = us

    def _missed_deadline(self, at: float) -> None:
        """Count a missed deadline and keep when it was (monotonic [s], for timing_log)."""
        self.missed_deadlines += 1
        self._missed_at.append(at)

    def latency_us(self) -> np.ndarray:
        """State-to-command latencies [µs] of the last LATENCY_WINDOW commands."""
        return self._latency[: min(self.latency_samples, LATENCY_WINDOW)].copy()

    def _snapshot(self) -> dict:
        """What a report reads of the control path's state, at one instant: taken under
        ``self.lock`` (plain reads, a few microseconds), formatted outside it."""
        return {
            "steps": self.k,
            "stamp_ns": self.stamp_ns,
            "achieved_rate": self.achieved_rate,
            "run_started": self._run_started,
            "run_wall": self._run_wall,
            "missed_deadlines": self.missed_deadlines,
            "missed_ticks": self.missed_ticks,
            "stale_commands": self.stale_commands,
            "clamped_commands": self.clamped_commands,
            "watchdog_active": self.watchdog_active,
            "watchdog_trips": self.watchdog_trips,
            "watchdog_steps": self.watchdog_steps,
            "latency_max_us": self.latency_max_us,
            "latency_samples": self.latency_samples,
            "finished": self.finished,
            "started": self.started,
            "engaged": self._engaged,
        }

    def diagnostics_values(self, lat: np.ndarray | None = None, snap: dict | None = None) -> dict:
        """What /diagnostics reports but the rejection counts and the window's rates;
        ``lat``: :meth:`latency_us` and ``snap``: :meth:`_snapshot`, taken by the caller
        under the lock (None: taken here)."""
        lat = self.latency_us() if lat is None else lat
        s = self._snapshot() if snap is None else snap
        return report_values(self.mode, lat, s)

    def _publish_diagnostics(self) -> None:
        # Only the copies under the lock: the percentiles are computed while the control
        # path goes on.
        with self.lock:
            lat = self.latency_us()
            rejected = Counter(self.rejected)
            snap = self._snapshot()
        now = time.monotonic()
        values = self.diagnostics_values(lat, snap)
        total = sum(rejected.values())
        level, message, rates = report_verdict(
            self._window, self.mode, self.period_s, snap, total, now
        )
        values.update(
            {
                "rejected_commands": total,
                **{f"rejected_{k}": v for k, v in sorted(rejected.items())},
                **rates,
            }
        )
        self.pub_diag.publish(
            self._report.fill(level, message, values, contract.ns_to_stamp(snap["stamp_ns"]))
        )

    def timing(self) -> dict:
        """What ``timing_log`` holds, oldest first: ``sent_s`` (n,) when each answered
        state was published and ``latency_us`` (n,) the arrival of its command after that
        (both of the last LATENCY_WINDOW answers), ``missed_s`` (k,) when each deadline was
        missed; times on the monotonic clock [s], which every process shares."""
        n = min(self.latency_samples, LATENCY_WINDOW)
        start = self.latency_samples % LATENCY_WINDOW if n == LATENCY_WINDOW else 0
        order = (np.arange(n) + start) % LATENCY_WINDOW
        return {
            "sent_s": self._latency_sent[order],
            "latency_us": self._latency[order],
            "missed_s": np.array(self._missed_at, dtype=float),
        }

    def _write_timing_log(self) -> None:
        path = self.params["timing_log"]
        if not path:
            return
        try:
            with open(path, "wb") as f:  # the path as given (np.savez would add .npz)
                np.savez(f, **self.timing())
        except OSError as exc:
            self.get_logger().error(f"timing_log: could not write {path!r} ({exc})")
