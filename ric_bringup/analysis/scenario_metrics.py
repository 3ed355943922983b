"""The scenarios' metrics (docs/scenarios.md): the posture error, a position or pose
task's error by forward kinematics of the recorded states, the contact with a wall, and a
disturbance's effect and the recovery from it."""

from __future__ import annotations

import math

import numpy as np

import ric_msgs_py as contract
from ric_sim.environment import environment_kind

from .kinematics import Kinematics


def _f(x) -> float:
    return float(x)


CONTACT_THRESHOLD_N = 0.5  # a normal force above this is contact [N]
CONTACT_WINDOW_S = 1.0  # the contact force's mean and std: over the run's last second
POSTURE_TOLERANCE_DEG = 0.5  # back at θ_d: every joint within this of it [deg]


def _common(series: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps, state rows, task rows) of the stamps with both a state and a task message."""
    return np.intersect1d(series["state_t"], series["task_t"], return_indices=True)


def _max_rms(v: np.ndarray) -> tuple[float, float]:
    return (_f(np.abs(v).max()), _f(np.sqrt(np.mean(v**2)))) if len(v) else (math.nan,) * 2


def theta_d(ctl: dict, q0: np.ndarray) -> np.ndarray:
    """θ_d (m,) [rad] of the joint impedance as the controller takes it: ``q_d_deg``, or
    where unset the initial joint angles (``q0``, the first recorded posture, if those do
    not fit the arm)."""
    deg = ctl["q_d_deg"]  # resolved: the initial posture where the file set none
    return np.radians(deg) if len(deg) == len(q0) else np.asarray(q0, float)


def posture_error(series: dict, ctl: dict) -> dict:
    """|q − θ_d| [deg] of the weighted joints (weight above the smallest: those the joint
    (null-space) impedance is meant to hold), max and rms over the run and at its end;
    θ_d is ``q_d_deg``, or the initial posture where unset (as the controller takes it)."""
    names = series["joint_names"]
    weight = np.array(ctl["weight"], float)
    m = len(weight)
    if not m or m > len(names):
        return {
            "posture_error_max_deg": {},
            "posture_error_rms_deg": {},
            "posture_error_final_deg": {},
        }
    q = series["q"][:, :m]  # the controlled joints come first in /joint_states
    err = np.degrees(q - theta_d(ctl, q[0]))
    held = [i for i in range(m) if weight[i] > weight.min()] or list(range(m))
    return {
        "posture_error_max_deg": {names[i]: _f(np.abs(err[:, i]).max()) for i in held},
        "posture_error_rms_deg": {names[i]: _f(np.sqrt(np.mean(err[:, i] ** 2))) for i in held},
        "posture_error_final_deg": {names[i]: _f(abs(err[-1, i])) for i in held},
    }


def pose_metrics(series: dict, ctl: dict, sim: dict) -> dict:
    """Position and orientation error of a ``position`` or ``pose`` run, from the recorded
    joint states by forward kinematics (:class:`Kinematics`) against the X_d the controller
    published for the same stamp; the contact force when the simulator's environment is of
    kind ``wall`` (:func:`ric_sim.environment.environment_kind`: any folder of that kind).

    Position error |p − p_d| [mm]; orientation error |log(R R_dᵀ)| [deg] with R_d =
    exp(r_d) from X_d for ``pose``, the initial orientation for ``position`` (the task
    leaves it free: this is its drift). Keys ``position_error_{max,rms}_mm``,
    ``orientation_error_{max,rms}_deg``, ``orientation_reference`` and, with a wall,
    ``contact`` (:func:`contact_metrics`)."""
    import pinocchio as pin

    out: dict = {
        "position_error_max_mm": math.nan,
        "position_error_rms_mm": math.nan,
        "orientation_error_max_deg": math.nan,
        "orientation_error_rms_deg": math.nan,
        "orientation_reference": "x_d" if ctl["task"] == "pose" else "initial",
    }
    kin = Kinematics(ctl, series["joint_names"])
    if "task_t" in series:
        t, i, k = _common(series)
        p, R = kin.frames(series["q"][i], kin.shared["ee_link"])
        x_d = series["x_d"][k]
        pos = np.linalg.norm(p - x_d[:, :3], axis=1) * 1e3
        if x_d.shape[1] >= 6:
            rot = [np.linalg.norm(pin.log3(Rk @ pin.exp3(r).T)) for Rk, r in zip(R, x_d[:, 3:6])]
        else:
            rot = [np.linalg.norm(pin.log3(Rk @ R[0].T)) for Rk in R]
        rot = np.degrees(rot)
        out["position_error_max_mm"], out["position_error_rms_mm"] = _max_rms(pos)
        out["orientation_error_max_deg"], out["orientation_error_rms_deg"] = _max_rms(rot)
        out["_pose"] = (t, pos)
    if environment_kind(sim["environment"]) == "wall":
        out["contact"] = contact_metrics(series, ctl, sim, kin)
    return out


def normal_force(series: dict, sim: dict, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, normal force [N]) the end-effector presses the wall with, from
    /ft_sensor/wrench: F_ext = R f + m g in the world frame (the reading f is in the frame
    it names, ``ric_probe`` or ``world``; a probe of mass m reads F_ext − m Rᵀ g, its
    weight held by the flange), normal force −F_ext · n (n the wall's outward normal: a
    push into the wall is positive)."""
    from ric_controller.ft_sensor import GRAVITY

    if "ft_t" not in series:
        return np.zeros(0), np.zeros(0)
    t, i, k = np.intersect1d(series["state_t"], series["ft_t"], return_indices=True)
    f = series["ft"][k, :3]
    frame = series.get("ft_frame", contract.WORLD_FRAME)
    if frame != contract.WORLD_FRAME:
        _, R = kin.frames(series["q"][i], frame)
        f = np.einsum("kij,kj->ki", R, f)
    from ric_msgs_py.robot import PROBE_LINK

    if frame == PROBE_LINK:
        f = f + kin.shared["probe.mass"] * GRAVITY
    n = np.asarray(sim["wall.normal"], float)
    return t, -np.dot(f, n / np.linalg.norm(n))


def contact_metrics(series: dict, ctl: dict, sim: dict, kin: Kinematics) -> dict:
    """The contact with the wall: normal force [N] (:func:`normal_force`) mean and std over
    the run's last ``CONTACT_WINDOW_S``, its minimum over the contact phase (from the first
    sample above ``CONTACT_THRESHOLD_N`` to the end), how often it dropped to or below the
    threshold in that phase (losses of contact), when the phase began; and the force the
    target asks for at rest: K_e along the normal times the depth of X_d's probe front
    (the end-effector point less the probe's radius along n) behind the surface."""
    t, fn = normal_force(series, sim, kin)
    out = {
        "force_mean_n": math.nan,
        "force_std_n": math.nan,
        "force_min_n": math.nan,
        "losses": 0,
        "start_s": math.nan,
        "expected_force_n": math.nan,
    }
    n = np.asarray(sim["wall.normal"], float)
    n = n / np.linalg.norm(n)
    if "task_t" in series and "wall.point" in sim:
        radius = kin.shared["probe.radius"] if kin.shared["probe.parent_link"] else 0.0
        depth = -np.dot(series["x_d"][-1, :3] - radius * n - np.asarray(sim["wall.point"]), n)
        from ric_controller.node_params import task_gains_of

        K = np.asarray(task_gains_of(ctl)["K_e"], float)[:3]
        out["expected_force_n"] = _f(np.dot(n * K, n) * depth)
    touching = fn > CONTACT_THRESHOLD_N
    if not touching.any():
        return out
    first = int(np.argmax(touching))
    phase = touching[first:]
    last = t >= t[-1] - CONTACT_WINDOW_S + 1e-9
    out.update(
        force_mean_n=_f(fn[last].mean()),
        force_std_n=_f(fn[last].std()),
        force_min_n=_f(fn[first:].min()),
        start_s=_f(t[first]),
        losses=int(np.sum(phase[:-1] & ~phase[1:])),
    )
    out.update(chatter(fn[last]))
    return out


def chatter(fn: np.ndarray) -> dict:
    """How much the normal force ``fn`` [N] of a contact at rest (the run's last
    ``CONTACT_WINDOW_S``) still moves: ``force_ptp_n``, its peak-to-peak [N], and
    ``force_reversals``, how often its rate changes sign with a swing of more than 1 % of
    the mean force between (a chattering contact bounces: its force swings by about the
    mean itself, down to 0, at every reversal; sub-threshold numerical ripple is not
    counted)."""
    if not len(fn):
        return {"force_ptp_n": math.nan, "force_reversals": 0}
    swing = 0.01 * abs(float(fn.mean()))
    reversals, extreme, rising = 0, float(fn[0]), None
    for v in fn[1:]:  # a swing counts once the force has moved ``swing`` back from a peak
        if rising is not False and v < extreme - swing:
            reversals += rising is True
            rising, extreme = False, v
        elif rising is not True and v > extreme + swing:
            reversals += rising is False
            rising, extreme = True, v
        elif (rising is True and v > extreme) or (rising is False and v < extreme):
            extreme = v
    return {"force_ptp_n": _f(np.ptp(fn)), "force_reversals": reversals}


def disturbance_metrics(series: dict, ctl: dict, sim: dict, pose=None) -> dict | None:
    """The window in which the simulator pushed (/ric_sim/disturbance non-zero), the push,
    the end-effector's largest position error from its start to the end of the run [mm],
    the largest joint deviation from θ_d in that time [deg], and how long after the
    release every controlled joint was back within ``POSTURE_TOLERANCE_DEG`` of θ_d for
    good (NaN: not by the end of the run); None when nothing was pushed."""
    if "push_t" not in series:
        return None
    on = np.linalg.norm(series["push"][:, :3], axis=1) > 0.0
    if not on.any():
        return None
    t = series["push_t"]
    start, end = float(t[np.argmax(on)]), float(t[len(on) - 1 - np.argmax(on[::-1])])
    out = {
        "link": sim["disturbance.link"],
        "start_s": start,
        "end_s": end,
        "peak_force_n": _f(np.linalg.norm(series["push"][:, :3], axis=1).max()),
        "position_error_max_mm": math.nan,
    }
    if pose is not None:
        tp, pos = pose
        out["position_error_max_mm"] = _max_rms(pos[tp >= start - 1e-9])[0]
    m = len(ctl["weight"])
    q = series["q"][:, :m]
    dev = np.degrees(np.abs(q - theta_d(ctl, q[0]))).max(axis=1)
    ts = series["state_t"]
    out["posture_deviation_max_deg"] = (
        _f(dev[ts >= start - 1e-9].max()) if np.any(ts >= start - 1e-9) else math.nan
    )
    after = ts > end + 1e-9
    out_of = after & (dev > POSTURE_TOLERANCE_DEG)
    if not after.any() or out_of[-1]:
        out["recovery_s"] = math.nan
    else:
        out["recovery_s"] = (
            _f(ts[np.nonzero(out_of)[0][-1] + 1] - end)
            if out_of.any()
            else _f(ts[np.argmax(after)] - end)
        )
    out.update(push_yield(series, ctl, out["link"], start, end, dev))
    return out


RECOVERY_FRACTION = 0.1  # back: the joints' deviation below this share of its peak


def push_yield(
    series: dict, ctl: dict, link: str, start: float, end: float, dev: np.ndarray
) -> dict:
    """How far the pushed ``link``'s origin moved from where it was when the push began
    (``link_displacement_max_mm``, from the push on, by forward kinematics of the recorded
    states), and ``recovery_fraction_s``: from the release until the largest joint
    deviation from θ_d (``dev`` (K,) [deg], per state) stays below ``RECOVERY_FRACTION``
    of its peak in the push (NaN: not by the end) — a return that
    ``POSTURE_TOLERANCE_DEG`` cannot see when the push moves the joints less than that."""
    ts = series["state_t"]
    out = {"link_displacement_max_mm": math.nan, "recovery_fraction_s": math.nan}
    pushed = (ts >= start - 1e-9) & (ts <= end + 1e-9)
    if not pushed.any():
        return out
    kin = Kinematics(ctl, series["joint_names"])
    if link and link in kin.robot.link_names:
        p, _ = kin.frames(series["q"][ts >= start - 1e-9], link)
        out["link_displacement_max_mm"] = _f(np.linalg.norm(p - p[0], axis=1).max() * 1e3)
    after = ts > end + 1e-9
    out_of = after & (dev > RECOVERY_FRACTION * dev[pushed].max())
    if after.any() and not out_of[-1]:
        out["recovery_fraction_s"] = (
            _f(ts[np.nonzero(out_of)[0][-1] + 1] - end)
            if out_of.any()
            else _f(ts[np.argmax(after)] - end)
        )
    return out
