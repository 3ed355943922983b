"""A run's outcome, computed from what the running zone returns: its metrics from its
recording (:func:`run_metrics`, from a :class:`~ric_bringup.running.orchestrator.RunResult`),
its health (:func:`run_health`), its stability verdict, and the summary ``ric run`` prints
(:func:`format_summary`). :func:`run` runs and computes them: ``ric_bringup.run``."""

from __future__ import annotations

import json
import math

from ..record.bag import bag_file
from ..running.orchestrator import RunResult, execute
from .metrics import metrics_from_recording


def run(*args, margin_postures: int = 0, on_stage=None, **kwargs) -> dict:
    """Run the crank experiment once and return its metrics (also in ``out/metrics.json``).

    Args:
        args, kwargs: the run's, as :func:`~ric_bringup.running.orchestrator.execute`
            takes them (``config``, ``scenario``, ``mode``, ``lockstep``, ``duration``,
            ``out``, ``params``, ``limits``, ``transport``, ``keep``, ...); its errors.
        margin_postures: compute the stability margin at this many postures along the
            path after the run (:mod:`.margin`; 0: none): ``stable`` then comes from it
            and the run (``margin.json`` in ``out``), else from the torque's signals.
        on_stage: callable(text) told when a long stage after the run starts.
    """
    result = execute(*args, **kwargs)
    margin = None
    # computed once the run has ended (before, it would delay the nodes' start by seconds:
    # they do not need it); a ROS run's with the command lags its recording shows
    # (.margin.realtime_lags)
    if margin_postures > 0:
        from .margin import run_margin

        if on_stage is not None:
            on_stage(f"the run has ended; its stability margin at {margin_postures} postures")
        recording = result.recording if result.transport == "ros" else None
        margin = run_margin(result.cfg, float(result.duration), margin_postures, recording)
    return run_metrics(result, margin)


def run_metrics(result: RunResult, margin: dict | None = None) -> dict:
    """The metrics of a run from its recording (or from ``result.memory``, the values an
    in-process run held: :class:`~ric_bringup.running.inproc_memory.MemoryRecording`, by the same
    code), with the facts of the run itself (wall time, start-up, health) added, and the
    stability verdict from ``margin`` (the margin along its path, also written to
    ``out/margin.json``; None: from the torque's signals); written to
    ``out/metrics.json`` unless not ``result.write``."""
    r, duration, recording, out = result, result.duration, result.recording, result.out
    if r.memory is None:
        metrics = metrics_from_recording(recording, duration)
    else:
        metrics = memory_metrics(r.memory, duration, duration, recording)
    metrics["complete"] = (
        r.complete
        and metrics["samples"].get("states", 0) == metrics["steps"] + 1
        and len(set(metrics["samples"].values())) == 1
    )
    metrics["wall_time_s"] = r.wall_s
    metrics["simulated_s"] = simulated_span(metrics, duration)
    metrics["realtime_factor"] = metrics["simulated_s"] / r.wall_s if r.wall_s > 0 else math.nan
    metrics["startup_s"] = r.startup_s
    metrics["low_latency_idle"] = r.low_latency
    metrics["domain_id"] = r.domain_id
    metrics["transport"] = r.transport
    metrics["out"] = str(out)
    metrics["recording_bytes"] = 0 if recording is None else bag_file(recording).stat().st_size
    signals, problems = run_health(metrics, r.diagnostics, r.limits)
    metrics["health"] = {"signals": signals, "limits": r.limits}
    metrics["healthy"] = not problems
    metrics["health_problems"] = problems
    from .margin_verdict import verdict

    verdict(metrics, margin)
    if r.write and margin is not None:
        (out / "margin.json").write_text(json.dumps(margin, indent=2))
    if r.write:
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def memory_metrics(memory, duration: float, planned_s: float, recording=None) -> dict:
    """The metrics of an in-process run over [0, ``duration``] of the ``planned_s`` it was
    to run, from the values it held (``memory``, a
    :class:`~ric_bringup.running.inproc_memory.MemoryRecording`), as
    :func:`~ric_bringup.analysis.metrics.metrics_from_recording` gives them from its bag. An
    in-process run has no reset and no parameter change: no events, one segment."""
    from ..config import node_params
    from ..running.run_config import run_config_of
    from .control_verdict import guard_events_of, guard_peaks_of
    from .metrics import metrics_from_series

    given = {n: node_params(memory.cfg, n) for n in ("ric_controller", "ric_sim")}
    return metrics_from_series(
        memory.series(),
        run_config_of(recording, memory.cfg).params(),  # as a ROS run's bag gives them
        duration,
        planned_s,
        guard_events_of(memory.guard),
        guard_peaks_of(memory.diagnostics),
        None if recording is None else str(recording),
        given,
    )


def run_health(m: dict, diagnostics: dict, limits: dict) -> tuple[dict, list[str]]:
    """The run's health signals, from its metrics ``m`` and the nodes' last
    ``diagnostics`` ({status name: {key: value}}), and every limit they break (text naming
    the cause, the count and the limit); no problem: a healthy run."""

    def diag(node, key):
        try:
            return int(float(diagnostics.get(f"{node}: loop", {}).get(key, 0)))
        except ValueError:
            return 0

    import ric_msgs_py as contract

    steps = max(m["steps"], 1)
    counts = {
        "missed_deadlines": diag(contract.SIM_NODE, "missed_deadlines"),
        "watchdog_steps": diag(contract.SIM_NODE, "watchdog_steps"),
        "skipped_states": diag(contract.CONTROLLER_NODE, "skipped_late_states"),
        # forward_effort commands carry no stamp: the series counts the torques the
        # controller sent, by the stamp of the state each answers (the simulator's count
        # of states answered, each timed by its first command, where there is neither)
        "answered_states": (
            m["samples"].get("commands", 0) or diag(contract.SIM_NODE, "latency_samples")
        ),
        "rejected_inputs": m["rejected_inputs"],
        "non_finite_torques": diag(contract.CONTROLLER_NODE, "non_finite_torques"),
    }
    states = max(m["samples"].get("states", 0), 1)
    signals = {
        **counts,
        "steps": m["steps"],
        "missed_deadline_share": counts["missed_deadlines"] / steps,
        "watchdog_share": counts["watchdog_steps"] / steps,
        "skipped_state_share": counts["skipped_states"] / steps,
        "answered_state_share": counts["answered_states"] / states,
        "rejected_input_share": counts["rejected_inputs"] / steps,
        "realtime_factor": m["realtime_factor"],
    }
    problems = []

    def share(what, count, of, value, limit, most=True):
        if (value > limit) if most else (value < limit):
            problems.append(
                f"{what}: {count} of {of} ({100 * value:.1f} %), "
                f"{'at most' if most else 'at least'} {100 * limit:g} %"
            )

    share(
        "missed deadlines",
        counts["missed_deadlines"],
        f"{m['steps']} steps",
        signals["missed_deadline_share"],
        limits["max_missed_deadline_share"],
    )
    share(
        "watchdog (zero torque)",
        counts["watchdog_steps"],
        f"{m['steps']} steps",
        signals["watchdog_share"],
        limits["max_watchdog_share"],
    )
    share(
        "states skipped by the controller",
        counts["skipped_states"],
        f"{m['steps']} steps",
        signals["skipped_state_share"],
        limits["max_skipped_state_share"],
    )
    share(
        "states answered",
        counts["answered_states"],
        f"{states} states",
        signals["answered_state_share"],
        limits["min_answered_state_share"],
        most=False,
    )
    share(
        "rejected inputs",
        counts["rejected_inputs"],
        f"{m['steps']} steps",
        signals["rejected_input_share"],
        limits["max_rejected_input_share"],
    )
    if counts["non_finite_torques"] or not m["finite"]:
        problems.append(
            f"non-finite values: {counts['non_finite_torques']} torques not "
            f"sent, {'finite' if m['finite'] else 'NaN or inf in'} the recorded "
            "state and effort"
        )
    if not m["realtime_factor"] >= limits["min_realtime_factor"]:
        problems.append(
            f"realtime factor {m['realtime_factor']:.2f}, at least "
            f"{limits['min_realtime_factor']:g}"
        )
    return signals, problems


def simulated_span(metrics: dict, duration: float) -> float:
    """The simulated time a run advanced [s]: ``duration``, or, when the run was cut into
    segments (a reset sends the simulation back to t = 0), the sum of their spans — so the
    realtime factor of a run that kept up reads 1 across resets too."""
    segments = metrics.get("segments") or []
    span = sum(seg["t_end_s"] - seg["t_start_s"] for seg in segments)
    return span if segments and span > 0 else float(duration)


def _task_summary(m: dict) -> list[str]:
    """The lines of a position / pose run's result (task, errors, contact, disturbance)."""
    lines = [
        f"mode {m['mode']}, task {m['task']}: position error max "
        f"{m['position_error_max_mm']:.3f} mm, rms {m['position_error_rms_mm']:.3f} mm; "
        f"orientation error max {m['orientation_error_max_deg']:.3f} deg, rms "
        f"{m['orientation_error_rms_deg']:.3f} deg"
        + (" (from the start)" if m["orientation_reference"] == "initial" else "")
    ]
    if m.get("posture_error_max_deg"):
        lines.append(
            "posture error |q - theta_d|, max [deg]: "
            + ", ".join(f"{k} {v:.3f}" for k, v in m["posture_error_max_deg"].items())
        )
    c = m.get("contact")
    if c:
        lines.append(
            f"contact: normal force over the last 1 s {c['force_mean_n']:.3f} N "
            f"(std {c['force_std_n']:.4f} N; asked for {c['expected_force_n']:.3f} N)"
            f", min in contact {c['force_min_n']:.3f} N, {c['losses']} losses of "
            f"contact, first contact at {c['start_s']:.3f} s"
        )
    d = m.get("disturbance")
    if d:
        lines.append(
            f"disturbance: {d['peak_force_n']:.1f} N on {d['link'] or '?'} "
            f"{d['start_s']:.3f}-{d['end_s']:.3f} s; position error from then on "
            f"max {d['position_error_max_mm']:.3f} mm; joints off theta_d by up to "
            f"{d['posture_deviation_max_deg']:.3f} deg, back within "
            f"{d['recovery_s']:.3f} s of the release"
        )
    return lines


def format_summary(m: dict) -> str:
    crank = [
        f"mode {m['mode']}: crank turned {m['crank_angle_final_deg']:.2f} deg; tracking error "
        f"max {m['crank_tracking_max_deg']:.3f} deg, rms {m['crank_tracking_rms_deg']:.3f} deg; "
        f"radius error max {m['radius_error_max_mm']:.3f} mm"
    ]
    lines = [
        *(crank if m.get("task", "polar") == "polar" else _task_summary(m)),
        "joint excursion [deg]: "
        + ", ".join(f"{k} {v:.2f}" for k, v in m["joint_excursion_deg"].items()),
        f"{m['steps']} steps, {m['missed_deadlines']} missed deadlines, "
        f"{m['rejected_inputs']} rejected inputs; wall {m['wall_time_s']:.2f} s "
        f"(x{m['realtime_factor']:.2f} real time); latency p50 "
        f"{m['control_latency_us']['p50']:.0f} us, p99 {m['control_latency_us']['p99']:.0f} us",
    ]
    if m.get("segments"):
        n_resets = sum(e["kind"] == "reset" for e in m["events"])
        lines.append(
            f"{len(m['segments'])} segments, cut at {n_resets} resets and "
            f"{len(m['events']) - n_resets} parameter changes (the figures above: "
            "the run up to its first reset; metrics.json 'segments': each one's)"
        )
        for k, seg in enumerate(m["segments"]):
            what = seg["started_by"] + "".join(
                f" {node} {', '.join(f'{name}={value}' for name, value in ch.items())}"
                for node, ch in seg["changes"].items()
            )
            after = f" after reset {seg['epoch']}" if seg["epoch"] else ""
            lines.append(
                f"  segment {k}: t {seg['t_start_s']:.3f}-{seg['t_end_s']:.3f} s"
                f"{after} ({what}): "
                + (
                    seg["error"]
                    if "error" in seg
                    else f"mode {seg['mode']}, tracking max "
                    f"{seg['crank_tracking_max_deg']:.3f} deg, "
                    f"{'stable' if seg['stable'] else 'NOT stable'}"
                )
            )
    from .margin_verdict import summary_line

    if summary_line(m):
        lines.append(summary_line(m))
    if "healthy" in m:
        from .control_verdict import control_line

        lines.append(
            (
                "run healthy"
                if m["healthy"]
                else "RUN NOT HEALTHY: " + "; ".join(m["health_problems"])
            )
            + f"; control: {control_line(m)}"
        )
    return "\n".join(lines)
