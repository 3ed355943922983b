"""Metrics of a run, computed only from what the nodes published (see ``monitor``):
:func:`compute_metrics` from its arrays, :func:`metrics_from_series` and
:func:`metrics_from_recording` (its bag, cut into segments at resets and parameter changes
by :mod:`~ric_bringup.record.recording_series`). The stability verdict is
:mod:`~ric_bringup.analysis.stability`'s, the scenarios' metrics
:mod:`~ric_bringup.analysis.scenario_metrics`', the forward kinematics of the recorded
states :mod:`~ric_bringup.analysis.kinematics`'."""

from __future__ import annotations

import math

import numpy as np

import ric_msgs_py as contract

from ..record.recording_series import recording_params, split_recording, state_resets
from .kinematics import Kinematics, tree_polylines
from .scenario_metrics import (
    CONTACT_THRESHOLD_N,
    POSTURE_TOLERANCE_DEG,
    chatter,
    disturbance_metrics,
    normal_force,
    pose_metrics,
    posture_error,
)
from .stability import (
    RATE_LIMITED_LIMIT,
    RIPPLE_GROWTH_LIMIT,
    RIPPLE_LIMIT_NM,
    SATURATION_LIMIT,
    torque_stability,
)

# the names other modules and the tests take from here (each defined where its concern is)
__all__ = [
    "CONTACT_THRESHOLD_N",
    "POSTURE_TOLERANCE_DEG",
    "RATE_LIMITED_LIMIT",
    "RIPPLE_GROWTH_LIMIT",
    "RIPPLE_LIMIT_NM",
    "SATURATION_LIMIT",
    "Kinematics",
    "chatter",
    "compute_metrics",
    "crank_tracking",
    "impedance_residual",
    "metrics_from_recording",
    "metrics_from_series",
    "normal_force",
    "recording_params",
    "split_recording",
    "torque_stability",
    "tree_polylines",
    "truncate",
    "urdf_effort_limits",
]


def _f(x) -> float:
    return float(x)


def _limits(value, fallback: np.ndarray) -> np.ndarray:
    """A torque-limit parameter's values, or ``fallback`` where it is unset (empty)."""
    v = np.array(value if isinstance(value, (list, tuple)) else [], dtype=float)
    return v if v.shape == fallback.shape and np.all(v > 0) else fallback


def urdf_effort_limits(urdf_path: str, joints: list[str]) -> np.ndarray:
    """The ``effort`` limit [Nm] of each joint of ``joints`` in the URDF (inf if none)."""
    import xml.etree.ElementTree as ET

    from ric_msgs_py.robot import resolve_urdf_path

    found = {}
    for j in ET.parse(resolve_urdf_path(urdf_path)).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("effort") is not None:
            found[j.get("name")] = float(lim.get("effort"))
    return np.array([found.get(n, math.inf) for n in joints])


def _diag(series: dict, node: str, key: str, default=0) -> int:
    d = series.get("diagnostics", {}).get(f"{node}: loop", {})
    try:
        return int(float(d.get(key, default)))
    except ValueError:
        return default


def impedance_residual(series: dict, ctl: dict) -> np.ndarray:
    """M_e dẌ + B_e dẊ + K_e dX + F_ext (K, l) along the run; dẌ by central differences of
    dẊ over the controller's stamps (task units: Nm for φ, N for r)."""
    t = series["task_t"]
    d_xdot = series["xdot"] - series["dx_d"]
    dd = np.gradient(d_xdot, t, axis=0) if len(t) > 2 else np.zeros_like(d_xdot)
    from ric_controller.node_params import task_gains_of

    M_e, B_e, K_e = (np.array(g, float) for g in task_gains_of(ctl).values())
    return dd * M_e + d_xdot * B_e + series["dx"] * K_e + series["f_task"]


def crank_tracking(series: dict) -> np.ndarray:
    """φ − φ_d [rad] at every stamp with both a state and a task message: φ the simulator's
    own crank joint angle, unwrapped (a crank turns continuously, and an error beyond π is
    an error, not a lead), φ_d the target the controller published for that stamp. The
    crank angle is taken on the 2π branch of φ_d at the first common stamp."""
    _, i, k = np.intersect1d(series["state_t"], series["task_t"], return_indices=True)
    if len(i) == 0:
        return np.zeros(0)
    crank = np.unwrap(series["crank"])[i]
    phi_d = series["x_d"][k, 0]
    crank = crank + 2.0 * math.pi * round((phi_d[0] - crank[0]) / (2.0 * math.pi))
    return crank - phi_d


def truncate(series: dict, t_end: float) -> dict:
    """The series restricted to simulation time <= ``t_end``."""
    out = dict(series)
    for time_key, keys in (
        ("state_t", ("q", "dq", "effort", "crank")),
        ("cmd_t", ("cmd_effort",)),
        ("task_t", ("x", "x_d", "dx", "xdot", "dx_d", "f_task", "ddx_d")),
        ("torque_t", ("tau", "tau_effector", "tau_comp", "tau_joint")),
        ("force_t", ("force",)),
        ("ft_t", ("ft",)),
        ("push_t", ("push",)),
    ):
        if time_key in series:
            keep = series[time_key] <= t_end + 1e-9
            out[time_key] = series[time_key][keep]
            for k in keys:
                out[k] = series[k][keep]
    return out


def compute_metrics(series: dict, ctl: dict, sim: dict, duration: float | None = None) -> dict:
    """The run's metrics (JSON-ready) from :func:`monitor.series_from_records` arrays and
    the controller's and simulator's parameters (every one: the run's configuration,
    :meth:`run_config.RunConfig.params`), over simulation time [0, duration]."""
    if duration is not None:
        series = truncate(series, duration)
    m: dict = {"mode": ctl["mode"], "sim_mode": sim["mode"]}
    if "state_t" not in series or len(series["state_t"]) < 2:
        raise ValueError("the run published fewer than two states: nothing to measure")
    q, crank = series["q"], np.unwrap(series["crank"])
    names = series["joint_names"]
    kind = ctl["task"]
    m["task"] = kind
    m["crank_angle_final_deg"] = _f(
        math.degrees(crank[-1] - crank[0]) if kind == "polar" else math.nan
    )
    exc = np.degrees(np.abs(q - q[0]).max(axis=0))
    m["joint_excursion_deg"] = {n: _f(v) for n, v in zip(names, exc)}
    # the joints nobody controls (held by the simulator, locked in the controller's
    # model): /joint_states carries them after the controlled ones
    n_ctl = _controlled_count(series, ctl, sim)
    m["held_joint_excursion_deg"] = {n: _f(v) for n, v in zip(names[n_ctl:], exc[n_ctl:])}
    m.update(posture_error(series, ctl))
    m["peak_torque_nm"] = _f(np.abs(series["effort"]).max())
    if kind != "polar":
        m.update(pose_metrics(series, ctl, sim))
        m["disturbance"] = disturbance_metrics(series, ctl, sim, m.get("_pose"))
        m.pop("_pose", None)
    if "task_t" in series and kind != "polar":
        m["crank_tracking_max_deg"] = m["crank_tracking_rms_deg"] = math.nan
        m["radius_error_max_mm"] = math.nan
        res = impedance_residual(series, ctl)
        m["ee_impedance_residual_rms"] = {
            n: _f(np.sqrt(np.mean(res[:, i] ** 2))) for i, n in enumerate(series["task_names"])
        }
    elif "task_t" in series:
        dphi = np.degrees(crank_tracking(series))
        m["crank_tracking_max_deg"] = _f(np.abs(dphi).max())
        m["crank_tracking_rms_deg"] = _f(np.sqrt(np.mean(dphi**2)))
        m["radius_error_max_mm"] = _f(np.abs(series["dx"][:, 1]).max() * 1e3)
        res = impedance_residual(series, ctl)
        m["ee_impedance_residual_rms"] = {
            n: _f(np.sqrt(np.mean(res[:, i] ** 2))) for i, n in enumerate(series["task_names"])
        }
    else:
        m["crank_tracking_max_deg"] = m["crank_tracking_rms_deg"] = math.nan
        m["radius_error_max_mm"] = math.nan
        m["ee_impedance_residual_rms"] = {}
    m["steps"] = int(len(series["state_t"]) - 1)
    m["samples"] = {
        k: int(len(series[t]))
        for k, t in (
            ("states", "state_t"),
            ("commands", "cmd_t"),
            ("task", "task_t"),
            ("torques", "torque_t"),
            ("force", "force_t"),
        )
        if t in series
    }
    m["sim_time_s"] = _f(series["state_t"][-1])
    # The counters below default to 0 when a node's diagnostics never reached the
    # recording; this says whether they did, so a 0 can be told from "not measured".
    recorded = series.get("diagnostics", {})
    m["diagnostics_recorded"] = {
        n: f"{n}: loop" in recorded for n in (contract.SIM_NODE, contract.CONTROLLER_NODE)
    }
    m["missed_deadlines"] = _diag(series, contract.SIM_NODE, "missed_deadlines")
    m["rejected_inputs"] = _diag(series, contract.SIM_NODE, "rejected_commands") + _diag(
        series, contract.CONTROLLER_NODE, "rejected_inputs"
    )
    m["control_latency_us"] = latency_us(series)
    m["finite"] = bool(np.all(np.isfinite(series["effort"])) and np.all(np.isfinite(q)))
    tau = series.get("cmd_effort", np.zeros((0, len(names))))
    # the commands drive the controlled joints, the first of /joint_states (held joints,
    # a gripper's fingers, come after them)
    urdf = urdf_effort_limits(sim["urdf_path"], names[: tau.shape[1]])
    limits = np.minimum(_limits(ctl["torque_limits"], urdf), _limits(sim["effort_limits"], urdf))
    cmd_t = series.get("cmd_t", np.zeros(0))
    dt = float(np.median(np.diff(cmd_t))) if len(cmd_t) > 1 else 1e-3
    m.update(
        torque_stability(
            tau,
            limits,
            float(ctl["max_torque_step"]),
            dt if dt > 0 else 1e-3,
            _force_at(series, cmd_t),
        )
    )
    m["stable"] = m["stable"] and m["finite"]
    m["parameters"] = {"ric_controller": ctl, "ric_sim": sim}
    return m


def _controlled_count(series: dict, ctl: dict, sim: dict) -> int:
    """How many of /joint_states' joints (the first ones) the controller drives: its
    ``controlled_joints`` (resolved: the URDF's where the file named none)."""
    return len(ctl["controlled_joints"])


def _force_at(series: dict, cmd_t: np.ndarray) -> np.ndarray | None:
    """(K, 3) the force the law was given (``force``, low-passed, world frame [N]) at
    the command stamps ``cmd_t``: the last one published at or before each (a lost sample
    holds the one before); None when none was recorded before the first command."""
    ft, f = series.get("force_t"), series.get("force")
    if ft is None or f is None or not len(ft) or not len(cmd_t) or ft[0] > cmd_t[0]:
        return None
    return f[np.searchsorted(ft, cmd_t, side="right") - 1]


def latency_us(series: dict) -> dict:
    """State published → its command received at the simulator [µs], as the simulator
    measured it over the whole run (its last diagnostics)."""
    d = series.get("diagnostics", {}).get(f"{contract.SIM_NODE}: loop", {})

    def val(key):
        try:
            return float(d[key])
        except (KeyError, ValueError):
            return math.nan

    return {
        "p50": val("latency_us_p50"),
        "p99": val("latency_us_p99"),
        "max": val("latency_us_max"),
        "n": int(val("latency_samples") or 0) if not math.isnan(val("latency_samples")) else 0,
    }


def metrics_from_series(
    series: dict,
    params: dict,
    duration: float,
    planned_s: float,
    guard_events: list[dict],
    guard_peaks: dict,
    recording: str | None,
    given: dict | None = None,
) -> dict:
    """The metrics of a run (its first epoch) from its arrays ``series``
    (:func:`monitor.series_from_records`), the nodes' parameters ``params`` {"ric_controller":
    {...}, "ric_sim": {...}}, over [0, ``duration``] of the ``planned_s`` it was to run, with
    the guard's events and peaks (:func:`control_verdict.control_report_of`); ``recording``:
    its bag, None when none was written. The one path both sources take: a bag read back
    (:func:`metrics_from_recording`) and the values an in-process run held
    (:class:`~ric_bringup.running.inproc_memory.MemoryRecording`). ``events`` and
    ``segments`` empty: the caller fills them when the run was reset or changed while it ran.
    ``params``: every value the nodes took (:meth:`run_config.RunConfig.params`); ``given``:
    those the params file set, recorded as the metrics' ``parameters`` (None: ``params``)."""
    from .control_verdict import control_report_of

    ctl = params["ric_controller"]
    m = compute_metrics(series, ctl, params["ric_sim"], duration)
    if given is not None:
        m["parameters"] = {n: dict(v) for n, v in given.items()}
    m.update(control_report_of(m, guard_events, guard_peaks, ctl))  # guard, task error
    m["recording"] = recording
    m["ended_early"] = duration < planned_s - 1e-9
    m["events"] = []
    m["segments"] = []
    return m


def metrics_from_recording(
    path, duration: float | None = None, params_file: dict | None = None
) -> dict:
    """The metrics of a run from its MCAP recording alone (parameters from its metadata,
    or ``params_file`` for a recording without them: :func:`recording_params`).

    ``duration`` defaults to the run's planned duration, or to the last recorded state
    when the run ended early (interrupted, or a node crashed). The top-level metrics are
    of the run up to its first reset (all of it, if none); when the run was reset or a
    parameter changed while it ran, ``events`` lists what happened and when, and
    ``segments`` the metrics of each stretch between them, with its parameters."""
    from ..config import node_params
    from ..record.monitor import DISTURBANCE, STEP_TOPICS, series_from_messages
    from ..record.recording import deserialize, read_recording
    from ..running.run_config import run_config_of

    topics, meta = read_recording(path)
    msgs = {
        t: deserialize(topics, t) for t in (*STEP_TOPICS, contract.DIAGNOSTICS, "/parameter_events")
    }
    events, segments, initial = split_recording(msgs)
    cfg = recording_params(meta, params_file, path)
    # every value the nodes started with (the run's config.yaml, else resolved from its
    # params file); metrics.json's "parameters" are those the files set (``given``)
    params = run_config_of(path if params_file is None else None, cfg).params()
    given = {n: node_params(cfg, n) for n in ("ric_controller", "ric_sim")}
    for ev in initial:
        params[ev["node"]].update(ev["changes"])
        given[ev["node"]].update(ev["changes"])
    # the top level: the first epoch, its segments together
    first = {
        t: [r for seg in segments if seg["epoch"] == 0 for r in seg["msgs"].get(t, [])]
        for t in STEP_TOPICS
    }
    first[contract.DIAGNOSTICS] = msgs[contract.DIAGNOSTICS]
    # the applied disturbance is no step topic (not cut into segments): the first epoch's
    resets = state_resets(msgs.get(contract.JOINT_STATES, []))
    first[DISTURBANCE] = [
        r for r in deserialize(topics, DISTURBANCE) if not resets or r[0] < resets[0][0]
    ]
    series = series_from_messages(first)
    if duration is None:
        planned = float(meta.get("duration_s", math.inf))
        last = float(series["state_t"][-1]) if "state_t" in series else 0.0
        duration = min(planned, last)
    from .control_verdict import guard_events, guard_peaks

    m = metrics_from_series(
        series,
        params,
        duration,
        float(meta.get("duration_s", duration)),
        guard_events(topics),
        guard_peaks(topics),
        str(path),
        given,
    )
    m["events"] = events
    m["segments"] = []
    if len(segments) > 1:
        for seg in segments:
            for node, changes in seg["changes"].items():
                params[node] = {**params[node], **changes}
                given[node] = {**given[node], **changes}
            row = {k: seg[k] for k in ("epoch", "t_start_s", "t_end_s", "started_by", "changes")}
            try:
                sm = compute_metrics(
                    series_from_messages(seg["msgs"], {}),
                    params["ric_controller"],
                    params["ric_sim"],
                )
            except ValueError as exc:  # fewer than two states in it
                row["error"] = str(exc)
            else:
                for k in (
                    "diagnostics_recorded",
                    "missed_deadlines",
                    "rejected_inputs",
                    "control_latency_us",
                ):
                    sm.pop(k)  # the nodes count over their whole life, not per segment
                sm["parameters"] = {n: dict(v) for n, v in given.items()}
                row.update(sm)
            m["segments"].append(row)
    return m
