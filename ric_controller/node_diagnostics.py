"""The ``ric_controller`` node's /diagnostics: the values of a report and its verdict.

The node reads what the control path changes at one instant, under its lock
(``ControllerNode.diagnostics_values``); :func:`report_values` formats that snapshot and
:func:`report_verdict` gives the report's level from the rates over the last reports
(:mod:`ric_msgs_py.diagnostics` holds the window and its thresholds). Both run outside
the lock, while the control path goes on.

Plain Python: no rclpy.
"""

from __future__ import annotations

import time

import numpy as np

from ric_msgs_py import diagnostics as diag
from ric_msgs_py.diagnostics import WARN, Verdict, Window

COMPUTE_WINDOW = 1000  # compute times behind /diagnostics' percentiles: the last steps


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
