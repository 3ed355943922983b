"""Whether a run's controller did its job, beside whether the run was healthy: the
stability verdict (``stable``, as the metrics compute it), the task error against its
bound, and the controller's guard (:mod:`ric_controller.guard`) from its events in the
recording. ``ric run`` prints it beside its health and exits 4 when it failed
(docs/metrics.md); ``ric compare`` and ``ric study`` report it per run.

The task error's bound is the one the run's controller watched online: the guard's
``guard.max_position_error_m`` and ``guard.max_rotation_error_deg`` (the scenario's, else
their defaults), whether or not the guard was enabled. A task error that reaches it has
diverged: the shipped scenarios reach at most a third of the defaults in any mode, and a
loop that only oscillates within them is what ``stable`` judges.
"""

from __future__ import annotations

import math

import ric_msgs_py as contract

# ric run's exit status when the controller failed (health: 3, a crash: 1)
CONTROL_FAILED_EXIT = 4


def guard_events(topics) -> list[dict]:
    """The guard's events in a recording (``topics`` as :func:`recording.read_recording`
    gives them): [{"event": trip | recover, "t_s", "trip_t_s", "cause", "value", "limit",
    "trips", "message"}], in the order they came."""
    from ..record.recording import deserialize

    return guard_events_of(rec[-1] for rec in deserialize(topics, contract.GUARD_EVENTS))


def guard_events_of(messages) -> list[dict]:
    """:func:`guard_events` of the /ric_controller/guard messages themselves (the
    recording's, deserialized, or those an in-process run made)."""
    events = []
    for msg in messages:
        for st in msg.status:
            if st.name != contract.GUARD_STATUS:
                continue
            v = {kv.key: kv.value for kv in st.values}
            ev = {"event": v.get("event", ""), "cause": v.get("cause", ""), "message": st.message}
            for key in ("t_s", "trip_t_s", "value", "limit"):
                try:
                    ev[key] = float(v.get(key, "nan"))
                except ValueError:
                    ev[key] = math.nan
            ev["trips"] = int(v.get("trips", "0") or 0)
            events.append(ev)
    return events


def guard_peaks(topics) -> dict:
    """The largest value each of the guard's detectors saw, from the controller's last
    /diagnostics in a recording (``guard_peak_*``; {} when none came): the run's margin
    to the thresholds."""
    from ..record.recording import deserialize

    return guard_peaks_of(rec[-1] for rec in deserialize(topics, contract.DIAGNOSTICS))


def guard_peaks_of(messages) -> dict:
    """:func:`guard_peaks` of the /diagnostics messages themselves, in their order."""
    peaks: dict = {}
    for msg in messages:
        for st in msg.status:
            if st.name.startswith(contract.CONTROLLER_NODE):
                found = {
                    kv.key.removeprefix("guard_peak_"): kv.value
                    for kv in st.values
                    if kv.key.startswith("guard_peak_")
                }
                if found:
                    peaks = found
    out = {}
    for key, value in peaks.items():
        try:
            out[key] = float(value)
        except ValueError:
            out[key] = math.nan
    return out


def guard_summary(events: list[dict], peaks: dict | None = None) -> dict:
    """metrics.json's ``guard``: the trips, the first one's time and cause, whether the
    run ended tripped (no recovery after the last trip), and the detectors' ``peaks``."""
    trips = [e for e in events if e["event"] == "trip"]
    latched = bool(events) and events[-1]["event"] == "trip"
    return {
        "peaks": peaks or {},
        "trips": len(trips),
        "first_trip_s": trips[0]["t_s"] if trips else None,
        "first_cause": trips[0]["cause"] if trips else None,
        "first_trip": trips[0]["message"] if trips else None,
        "tripped_at_end": latched,
        "events": events,
    }


def task_error(m: dict, ctl: dict) -> dict:
    """metrics.json's ``task_error``: the run's largest task error (translation [mm],
    rotation [deg]: r and φ of the crank, the end-effector's position and orientation
    otherwise, the position alone for a position task), its bound, and ``diverged`` when
    it reached the bound or is not finite."""
    if m.get("task", "polar") == "polar":
        trans, rot = m.get("radius_error_max_mm"), m.get("crank_tracking_max_deg")
        names = ("r", "phi")
    else:
        trans, rot = m.get("position_error_max_mm"), m.get("orientation_error_max_deg")
        names = ("position", "orientation")
        if m.get("task") == "position":
            # a position task leaves the orientation free: its drift is not a task error
            # (the guard's rotation bound does not see it either)
            rot = None
            names = ("position", "orientation (free)")
    # ctl: every controller parameter (the run's configuration), the guard's bounds too
    bound_mm = 1e3 * float(ctl["guard.max_position_error_m"])
    bound_deg = float(ctl["guard.max_rotation_error_deg"])
    # NaN: not measured (a run without /ric_controller/task_state); a non-finite run
    # says so in "finite"
    finite = bool(m.get("finite", True))
    beyond = [
        f"{name} error {v:.4g} {unit}, bound {b:g} {unit}"
        for name, v, b, unit in (
            (names[0], trans, bound_mm, "mm"),
            (names[1], rot, bound_deg, "deg"),
        )
        if v is not None and math.isfinite(v) and v >= b
    ]
    return {
        "translation_max_mm": trans,
        "rotation_max_deg": rot,
        "coordinates": list(names),
        "bound_mm": bound_mm,
        "bound_deg": bound_deg,
        "diverged": bool(beyond) or not finite,
        "beyond": beyond if finite else [*beyond, "not finite"],
    }


def control_report(m: dict, topics, ctl: dict) -> dict:
    """The keys the control verdict adds to a run's metrics ``m``: ``guard``,
    ``task_error``, ``control_ok`` and ``control_problems`` (each reason it failed)."""
    return control_report_of(m, guard_events(topics), guard_peaks(topics), ctl)


def control_report_of(m: dict, events: list[dict], peaks: dict, ctl: dict) -> dict:
    """:func:`control_report` from the guard's ``events`` and ``peaks`` themselves."""
    out = {"guard": guard_summary(events, peaks)}
    out["task_error"] = task_error(m, ctl)
    out.update(control_verdict({**m, **out}))
    return out


def control_verdict(m: dict) -> dict:
    """``control_ok`` and ``control_problems`` of a run's metrics ``m`` from its ``stable``,
    ``task_error`` and ``guard``: computed again whenever ``stable`` changes (the margin's
    verdict, :func:`ric_bringup.analysis.margin_verdict.verdict`, decides it after the
    recording's)."""
    err, guard = m.get("task_error"), m.get("guard") or {"trips": 0}
    problems = []
    if not m.get("stable", True):
        problems.append("not stable")
    if err is not None and err["diverged"]:
        problems.append("task error diverged: " + "; ".join(err["beyond"]))
    if guard["trips"]:
        problems.append(
            f"guard tripped {guard['trips']} time(s), first at t = {guard['first_trip_s']:.4f} s "
            f"({guard['first_cause']})"
            + ("; still tripped at the end" if guard["tripped_at_end"] else "")
        )
    return {"control_ok": not problems, "control_problems": problems}


def control_line(m: dict) -> str:
    """The summary's verdict of the control, printed beside the run's health."""
    err = m.get("task_error")
    if err is None:
        return "stable" if m.get("stable") else "NOT stable"
    a, b = err["coordinates"]
    text = (
        f"task error max {err['rotation_max_deg']:.3f} deg ({b}), "
        f"{err['translation_max_mm']:.3f} mm ({a})"
        if a == "r"
        else f"task error max {err['translation_max_mm']:.3f} mm ({a})"
        + ("" if err["rotation_max_deg"] is None else f", {err['rotation_max_deg']:.3f} deg ({b})")
    )
    if m.get("control_ok", True):
        return f"stable, {text}, guard not tripped"
    return "CONTROLLER FAILED: " + "; ".join(m["control_problems"]) + f" ({text})"
