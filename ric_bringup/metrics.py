"""Metrics of a run, computed only from what the nodes published (see ``monitor``)."""

from __future__ import annotations

import math

import numpy as np

import ric_msgs_py as contract


# The stability verdict (README "Metrics"): a run is stable when its commanded torque is
# finite, sits at a torque limit or at the rate limit in at most this share of the steps,
# and the rms of its second difference (τ[k+1] − 2τ[k] + τ[k−1], the worst joint) stays
# below this: a smooth torque changes by micro- to millinewton-metres per step squared,
# a limit cycle held by the clamps by newton-metres.
SATURATION_LIMIT = 0.01
RATE_LIMITED_LIMIT = 0.01
RIPPLE_LIMIT_NM = 0.5
AT_LIMIT = 1.0 - 1e-9  # a torque within this fraction of its limit is at the limit


def _f(x) -> float:
    return float(x)


def _limits(value, fallback: np.ndarray) -> np.ndarray:
    """A torque-limit parameter's values, or ``fallback`` where it is unset (empty)."""
    v = np.array(value if isinstance(value, (list, tuple)) else [], dtype=float)
    return v if v.shape == fallback.shape and np.all(v > 0) else fallback


def urdf_effort_limits(urdf_path: str, joints: list[str]) -> np.ndarray:
    """The ``effort`` limit [Nm] of each joint of ``joints`` in the URDF (inf if none)."""
    import xml.etree.ElementTree as ET

    if not urdf_path:
        from ric_sim.node import package_urdf

        urdf_path = package_urdf()
    found = {}
    for j in ET.parse(urdf_path).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("effort") is not None:
            found[j.get("name")] = float(lim.get("effort"))
    return np.array([found.get(n, math.inf) for n in joints])


def _default(name: str):
    """The controller's default of parameter ``name`` (for a params file without it)."""
    from ric_controller.node import controller_params

    return next(s.default for s in controller_params() if s.name == name)


def torque_stability(tau: np.ndarray, limits: np.ndarray, max_step: float) -> dict:
    """Stability of a run judged from its commanded torque ``tau`` (K, m) [Nm] alone.

    ``limits`` (m,) [Nm]: the tighter of the controller's and the simulator's torque
    limits; ``max_step`` [Nm]: the controller's rate limit (0: none). Returns the share of
    steps with some joint at its limit, the share with some joint moved by the rate limit,
    the rms of the torque's second difference (worst joint) and the verdict (rule above).
    """
    finite = bool(tau.size and np.all(np.isfinite(tau)))
    k = len(tau)
    if not finite or k < 3:
        return {"torque_saturation_fraction": math.nan, "torque_rate_limited_fraction": math.nan,
                "torque_ripple_rms_nm": math.nan, "stable": False}
    at_limit = np.any(np.abs(tau) >= AT_LIMIT * limits, axis=1)
    step = np.abs(np.diff(tau, axis=0))
    rate_limited = (np.any(step >= AT_LIMIT * max_step, axis=1) if max_step > 0
                    else np.zeros(k - 1, bool))
    ripple = float(np.sqrt(np.mean(np.diff(tau, n=2, axis=0) ** 2, axis=0)).max())
    sat, rate = float(np.mean(at_limit)), float(np.mean(rate_limited))
    return {"torque_saturation_fraction": sat, "torque_rate_limited_fraction": rate,
            "torque_ripple_rms_nm": ripple,
            "stable": bool(sat <= SATURATION_LIMIT and rate <= RATE_LIMITED_LIMIT
                           and ripple < RIPPLE_LIMIT_NM)}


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
    M_e, B_e, K_e = (np.array(ctl.get(k, [0.0, 0.0]), float) for k in ("M_e", "B_e", "K_e"))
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
    for time_key, keys in (("state_t", ("q", "dq", "effort", "crank")),
                           ("cmd_t", ("cmd_effort",)),
                           ("task_t", ("x", "x_d", "dx", "xdot", "dx_d", "f_task", "ddx_d")),
                           ("torque_t", ("tau", "tau_effector", "tau_comp", "tau_joint")),
                           ("force_t", ("force",))):
        if time_key in series:
            keep = series[time_key] <= t_end + 1e-9
            out[time_key] = series[time_key][keep]
            for k in keys:
                out[k] = series[k][keep]
    return out


def compute_metrics(series: dict, ctl: dict, sim: dict, duration: float | None = None) -> dict:
    """The run's metrics (JSON-ready) from :func:`monitor.series_from_records` arrays and
    the controller's and simulator's parameters, over simulation time [0, duration]."""
    if duration is not None:
        series = truncate(series, duration)
    m: dict = {"mode": ctl.get("mode", "ric"), "sim_mode": sim.get("mode", "lockstep")}
    if "state_t" not in series or len(series["state_t"]) < 2:
        raise ValueError("the run published fewer than two states: nothing to measure")
    q, crank = series["q"], np.unwrap(series["crank"])
    names = series["joint_names"]
    m["crank_angle_final_deg"] = _f(math.degrees(crank[-1] - crank[0]))
    exc = np.degrees(np.abs(q - q[0]).max(axis=0))
    m["joint_excursion_deg"] = {n: _f(v) for n, v in zip(names, exc)}
    m["peak_torque_nm"] = _f(np.abs(series["effort"]).max())
    if "task_t" in series:
        dphi = np.degrees(crank_tracking(series))
        m["crank_tracking_max_deg"] = _f(np.abs(dphi).max())
        m["crank_tracking_rms_deg"] = _f(np.sqrt(np.mean(dphi ** 2)))
        m["radius_error_max_mm"] = _f(np.abs(series["dx"][:, 1]).max() * 1e3)
        res = impedance_residual(series, ctl)
        m["ee_impedance_residual_rms"] = {n: _f(np.sqrt(np.mean(res[:, i] ** 2)))
                                          for i, n in enumerate(series["task_names"])}
    else:
        m["crank_tracking_max_deg"] = m["crank_tracking_rms_deg"] = math.nan
        m["radius_error_max_mm"] = math.nan
        m["ee_impedance_residual_rms"] = {}
    m["steps"] = int(len(series["state_t"]) - 1)
    m["samples"] = {k: int(len(series[t])) for k, t in (
        ("states", "state_t"), ("commands", "cmd_t"), ("task", "task_t"),
        ("torques", "torque_t"), ("force", "force_t")) if t in series}
    m["sim_time_s"] = _f(series["state_t"][-1])
    # The counters below default to 0 when a node's diagnostics never reached the
    # recording; this says whether they did, so a 0 can be told from "not measured".
    recorded = series.get("diagnostics", {})
    m["diagnostics_recorded"] = {n: f"{n}: loop" in recorded
                                 for n in (contract.SIM_NODE, contract.CONTROLLER_NODE)}
    m["missed_deadlines"] = _diag(series, contract.SIM_NODE, "missed_deadlines")
    m["rejected_inputs"] = (_diag(series, contract.SIM_NODE, "rejected_commands")
                            + _diag(series, contract.CONTROLLER_NODE, "rejected_inputs"))
    m["control_latency_us"] = latency_us(series)
    m["finite"] = bool(np.all(np.isfinite(series["effort"])) and np.all(np.isfinite(q)))
    urdf = urdf_effort_limits(sim.get("urdf_path", ctl.get("urdf_path", "")), names)
    limits = np.minimum(_limits(ctl.get("torque_limits"), urdf),
                        _limits(sim.get("effort_limits"), urdf))
    tau = series.get("cmd_effort", np.zeros((0, len(names))))
    m.update(torque_stability(tau, limits, float(ctl.get("max_torque_step",
                                                         _default("max_torque_step")))))
    m["stable"] = m["stable"] and m["finite"]
    m["parameters"] = {"ric_controller": ctl, "ric_sim": sim}
    return m


def latency_us(series: dict) -> dict:
    """State published → its command received at the simulator [µs], as the simulator
    measured it over the whole run (its last diagnostics)."""
    d = series.get("diagnostics", {}).get(f"{contract.SIM_NODE}: loop", {})

    def val(key):
        try:
            return float(d[key])
        except (KeyError, ValueError):
            return math.nan

    return {"p50": val("latency_us_p50"), "p99": val("latency_us_p99"),
            "max": val("latency_us_max"), "n": int(val("latency_samples") or 0)
            if not math.isnan(val("latency_samples")) else 0}


def metrics_from_recording(path, duration: float | None = None) -> dict:
    """The metrics of a run from its MCAP recording alone (parameters from its metadata).

    ``duration`` defaults to the run's planned duration, or to the last recorded state
    when the run ended early (interrupted, or a node crashed)."""
    from .monitor import STEP_TOPICS, series_from_messages
    from .recording import deserialize, read_recording
    from .orchestrator import node_params

    topics, meta = read_recording(path)
    msgs = {t: deserialize(topics, t) for t in (*STEP_TOPICS, contract.DIAGNOSTICS)}
    series = series_from_messages(msgs)
    cfg = meta.get("params", {})
    if duration is None:
        planned = float(meta.get("duration_s", math.inf))
        last = float(series["state_t"][-1]) if "state_t" in series else 0.0
        duration = min(planned, last)
    m = compute_metrics(series, node_params(cfg, "ric_controller"),
                        node_params(cfg, "ric_sim"), duration)
    m["recording"] = str(path)
    m["ended_early"] = duration < float(meta.get("duration_s", duration)) - 1e-9
    return m
