"""The ``ric_controller`` node's /diagnostics: the values of a report and its verdict,
and the node's side of them.

The node reads what the control path changes at one instant, under its lock
(:meth:`ControllerReports.diagnostics_values`); :func:`report_values` formats that
snapshot and :func:`report_verdict` gives the report's level from the rates over the
last reports (:mod:`ric_msgs_py.diagnostics` holds the window and its thresholds). Both
run outside the lock, while the control path goes on.

:class:`ControllerReports` is a part of :class:`~ric_controller.node.ControllerNode` (a
mixin): the ring of compute times the control path fills, and the 1 Hz report (the
executor's timer). Plain Python: no rclpy.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

import ric_msgs_py as contract
from ric_msgs_py import diagnostics as diag
from ric_msgs_py.diagnostics import ERROR, OK, WARN, DiagnosticsReport, Verdict, Window

COMPUTE_WINDOW = 1000  # compute times behind /diagnostics' percentiles: the last steps


def guard_values(guard) -> dict:
    """The guard's part of /diagnostics (a :class:`~ric_controller.guard.Guard`): whether
    it is tripped, how often it tripped, the cause, and the largest value each detector
    has seen (its margin to the thresholds)."""
    trip = guard.tripped
    pk = guard.peaks
    return {
        "guard_tripped": trip is not None,
        "guard_trips": guard.trips,
        "guard_cause": "" if trip is None else trip.cause,
        "guard_trip_s": "" if trip is None else f"{trip.t_ns * 1e-9:.4f}",
        "guard_peak_position_error_m": f"{pk['position_error_m']:.6g}",
        "guard_peak_rotation_error_deg": f"{pk['rotation_error_deg']:.6g}",
        "guard_peak_saturation_s": f"{pk['saturation_s']:.6g}",
        "guard_peak_ripple_rms_nm": f"{pk['ripple_rms_nm']:.6g}",
        "guard_peak_ripple_growth": f"{pk['ripple_growth']:.6g}",
    }


def guard_event_messages(guard) -> list[DiagnosticArray]:
    """The guard's new events, taken from it (:meth:`~ric_controller.guard.Guard.take_events`),
    each as /ric_controller/guard carries it, stamped with its state's stamp: what the node
    publishes after a step, and an in-process run records."""
    return [guard_event_message(e, contract.ns_to_stamp(e.t_ns)) for e in guard.take_events()]


def guard_event_message(event, stamp) -> DiagnosticArray:
    """The guard's ``event`` (:class:`~ric_controller.guard.GuardEvent`) as
    /ric_controller/guard carries it (:data:`ric_msgs_py.contract.GUARD_EVENTS`), stamped
    ``stamp`` (builtin_interfaces/Time, the state's)."""
    trip = event.trip
    tripped = event.kind == "trip"
    status = DiagnosticStatus(
        level=ERROR if tripped else OK,
        name=contract.GUARD_STATUS,
        hardware_id="ric",
        message=trip.text
        if tripped
        else f"recovered at t = {event.t_ns * 1e-9:.4f} s from: {trip.text}",
        values=[
            KeyValue(key=k, value=str(v))
            for k, v in (
                ("event", event.kind),
                ("cause", trip.cause),
                ("value", f"{trip.value:.6g}"),
                ("limit", f"{trip.limit:.6g}"),
                ("trips", event.trips),
                ("t_s", f"{event.t_ns * 1e-9:.6f}"),
                ("trip_t_s", f"{trip.t_ns * 1e-9:.6f}"),
            )
        ],
    )
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = stamp
    return msg


def report_values(snap: dict, achieved_rate: float) -> dict:
    """What /diagnostics reports but the window's rates, from the node's snapshot ``snap``:
    ``compute_us`` (the last steps' compute times [µs], a copy), ``rejected`` ({kind:
    count}), the counters, ``last_valid_wall`` (monotonic time of the last valid state
    [s]), ``mode``, ``blending`` and ``input_timeout_s``."""
    us = snap["compute_us"]
    # also with no step yet (0.0): the start-up report runs np.percentile's code for
    # the first time, ten times slower than later, before the loop instead of in it
    p50, p99 = np.percentile(us if us.size else np.zeros(1), [50, 99])
    stale = time.monotonic() - snap["last_valid_wall"]
    rejected = snap["rejected"]
    return {
        "mode": snap["mode"],
        "steps": snap["steps"],
        "achieved_rate_hz": f"{achieved_rate:.1f}",
        "compute_us_p50": f"{p50:.1f}",
        "compute_us_p99": f"{p99:.1f}",
        "rejected_inputs": sum(rejected.values()),
        **{f"rejected_{k}": v for k, v in sorted(rejected.items())},
        "skipped_late_states": snap["skipped_late_states"],
        "non_finite_torques": snap["non_finite_torques"],
        "clamped_torques": snap["clamped_torques"],
        "rate_limited_torques": snap["rate_limited_torques"],
        "force_fallback_steps": snap["force_fallback_steps"],
        "state_age_s": f"{stale:.3f}",
        "stale_state": stale > snap["input_timeout_s"],
        "blending": snap["blending"],
        **snap.get("guard", {}),
    }


def report_verdict(window: Window, values: dict, now: float) -> tuple[int, str, dict]:
    """Level, message and the window's rates of a report of :func:`report_values`;
    ``window`` (the reports' counts) is updated with this one's at ``now`` (monotonic
    [s])."""
    span, (steps, skipped, rejected, non_finite) = window.update(
        now,
        (
            values["steps"],
            values["skipped_late_states"],
            values["rejected_inputs"],
            values["non_finite_torques"],
        ),
    )
    v = Verdict()
    rates = dict.fromkeys(("rejections_per_s", "skipped_state_share"), "")
    rates["window_s"] = f"{span:.1f}"
    if values.get("guard_tripped"):
        v.add(
            ERROR,
            f"guard tripped at t = {values['guard_trip_s']} s ({values['guard_cause']}): "
            "its reaction holds the arm until ~/recover",
        )
    if values["stale_state"]:
        v.add(
            WARN,
            f"no valid state for {values['state_age_s']} s: sending nothing "
            "(the simulator's watchdog brakes the arm)",
        )
    if span > 0:
        share = skipped / max(steps + skipped, 1)
        rates.update(rejections_per_s=f"{rejected / span:.1f}", skipped_state_share=f"{share:.3f}")
        v.check(
            rejected / span,
            diag.REJECTED_PER_S,
            f"{rejected / span:.1f} rejected inputs/s over {span:.0f} s",
        )
        v.check(
            share,
            diag.SKIPPED_STATE_SHARE,
            f"skipped {100 * share:.1f} % of the states of {span:.0f} s as late",
        )
        v.check(
            non_finite / span,
            diag.NON_FINITE_PER_S,
            f"{non_finite} non-finite torques (not sent) in {span:.0f} s",
        )
    return v.level, v.message("running"), rates


class ControllerReports:
    """The node's /diagnostics (see module docstring): ``pub_diag`` publishes them."""

    def _init_reports(self) -> None:
        """The timing kept for the reports, and the report itself."""
        self._last_valid_wall = time.monotonic()
        self._compute_us = np.full(COMPUTE_WINDOW, np.nan)  # ring of the last steps' [µs]
        self._compute_n = 0
        self._rate_window = (time.monotonic(), 0)
        self.achieved_rate = 0.0
        self._report = DiagnosticsReport(f"{contract.CONTROLLER_NODE}: loop", "ric")
        self._window = Window()  # the reports' counts, for the rates of their level

    def _record_compute(self, compute_us: float) -> None:
        """A step's compute time [µs], into the ring."""
        self._compute_us[self._compute_n % COMPUTE_WINDOW] = compute_us
        self._compute_n += 1

    def diagnostics_values(self) -> dict:
        """What /diagnostics reports but the window's rates. What the control path changes
        is read under the lock at one instant (plain reads and one copy of the compute
        times); the percentiles are computed while it goes on."""
        with self.lock:
            snap = {
                "compute_us": self._compute_us[: min(self._compute_n, COMPUTE_WINDOW)].copy(),
                "rejected": dict(self.rejected),
                "steps": self.steps,
                "skipped_late_states": self.skipped_late_states,
                "non_finite_torques": self.non_finite_torques,
                "clamped_torques": self.clamped_torques,
                "rate_limited_torques": self.rate_limited_torques,
                "last_valid_wall": self._last_valid_wall,
                "mode": self.gains.mode,
                "blending": self.blend is not None,
                "input_timeout_s": self.params["input_timeout_s"],
                "force_fallback_steps": self.force_fallback_steps,
                "guard": guard_values(self.core.guard),
            }
        return report_values(snap, self.achieved_rate)

    def _publish_diagnostics(self) -> None:
        # Not under the lock as a whole (diagnostics_values takes it for its copies): on
        # cold caches a report takes up to a millisecond, longer than a control step.
        now = time.monotonic()
        values = self.diagnostics_values()
        # the rate from this report's own step count (read with the rest under the lock)
        t0, n0 = self._rate_window
        self.achieved_rate = (values["steps"] - n0) / max(now - t0, 1e-9)
        self._rate_window = (now, values["steps"])
        values["achieved_rate_hz"] = f"{self.achieved_rate:.1f}"
        level, message, rates = report_verdict(self._window, values, now)
        values.update(rates)
        self.pub_diag.publish(
            self._report.fill(level, message, values, self.get_clock().now().to_msg())
        )
