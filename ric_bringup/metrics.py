"""Metrics of a run, computed only from what the nodes published (see ``monitor``)."""

from __future__ import annotations

import math

import numpy as np

import ric_msgs_py as contract

# The stability verdict (docs/metrics.md): a run is stable when its commanded torque is
# finite, sits at a torque limit or at the rate limit in at most this share of the steps,
# and its ripple (the second difference τ[k+1] − 2τ[k] + τ[k−1]) neither grows nor stays
# loud without the measured force to drive it. A linear loop whose only nonlinearities are
# the clamps either decays or grows: a ripple that grows is a loop that diverges; one that
# stays loud to the end of the run while the force the law was given explains it is the
# sensor's noise passed through the law's force feedthrough Jᵀ(I − ΛM_e⁻¹); one that
# stays loud without it is the loop's own oscillation (a limit cycle held by something
# other than the clamps: a joint stop); one that dies out is a transient.
SATURATION_LIMIT = 0.01
RATE_LIMITED_LIMIT = 0.01
RIPPLE_LIMIT_NM = 0.5  # a ripple this loud or louder is an oscillation or noise
RIPPLE_WINDOW_S = 0.05  # the ripple's envelope and the force's fit, per window
RIPPLE_GROWTH_LIMIT = 2.0  # growth over each of two spans running, into a loud ripple
RIPPLE_FLOOR_NM = 0.05  # a smooth torque's ripple (the paper's run: 0.049 Nm)
RIPPLE_TAIL = 0.25  # the share of the run, at its end, that is judged as sustained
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

    from ric_msgs_py.robot import resolve_urdf_path

    found = {}
    for j in ET.parse(resolve_urdf_path(urdf_path)).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("effort") is not None:
            found[j.get("name")] = float(lim.get("effort"))
    return np.array([found.get(n, math.inf) for n in joints])


def _default(name: str):
    """The controller's default of parameter ``name`` (for a params file without it)."""
    from ric_controller.node_params import controller_params

    return next(s.default for s in controller_params() if s.name == name)


def _window_rms(d2: np.ndarray, w: int) -> np.ndarray:
    """(n,) rms of ``d2`` (K, m) per window of ``w`` rows, worst column (last: the rest)."""
    return np.array(
        [float(np.sqrt(np.mean(d2[i : i + w] ** 2, axis=0)).max()) for i in range(0, len(d2), w)]
    )


def ripple_growth(env: np.ndarray) -> float:
    """The largest factor by which the ripple envelope ``env`` (n,) [Nm] (rms per window)
    grew over each of two spans running, into a window at least RIPPLE_LIMIT_NM loud: for
    every such window and every span of 1, 2, 4, ... windows, the smaller of (the rms of
    the span ending there / that of the span before) and (that / the one before it);
    0 when no window is that loud. The envelope is floored at RIPPLE_FLOOR_NM, the ripple
    of a smooth torque, whose own rises are no growth of an oscillation. A transient or a
    single kick rises in one span and not in the one before (about 1 or below);
    stationary noise wanders by its estimate's spread (about 1); a loop that diverges
    multiplies its ripple span after span, slowly or fast."""
    e = np.maximum(env, RIPPLE_FLOOR_NM)
    g = 0.0
    n = 1
    while 3 * n <= len(e):
        for k in range(3 * n - 1, len(e)):
            if env[k] >= RIPPLE_LIMIT_NM:
                a, b, c = (
                    float(np.sqrt(np.mean(e[k - i * n + 1 : k - (i - 1) * n + 1] ** 2)))
                    for i in (1, 2, 3)
                )
                g = max(g, min(a / b, b / c))
        n *= 2
    return g


def unexplained_ripple(d2: np.ndarray, f2: np.ndarray | None, w: int) -> np.ndarray:
    """(K, m) the torque's second difference ``d2`` less, per window of ``w`` steps, its
    least-squares fit on ``f2`` (K, c), the second difference of the force the law was
    given (None: no force, nothing explained). Per window because the feedthrough
    Jᵀ(I − ΛM_e⁻¹) turns with the arm."""
    if f2 is None:
        return d2
    res = d2.copy()
    for i in range(0, len(d2), w):
        a, b = f2[i : i + w], d2[i : i + w]
        if len(a) > 2 * a.shape[1] and np.any(a):
            res[i : i + w] = b - a @ np.linalg.lstsq(a, b, rcond=None)[0]
    return res


def torque_stability(
    tau: np.ndarray,
    limits: np.ndarray,
    max_step: float,
    dt: float = 1e-3,
    force: np.ndarray | None = None,
) -> dict:
    """Stability of a run judged from its commanded torque ``tau`` (K, m) [Nm], sampled
    every ``dt`` [s], and the force the law was given at the same steps ``force`` (K, c)
    [N] (the low-passed F_ext; None: no force measured).

    ``limits`` (m,) [Nm]: the tighter of the controller's and the simulator's torque
    limits; ``max_step`` [Nm]: the controller's rate limit (0: none). Returns the share of
    steps with some joint at its limit, the share with some joint moved by the rate limit,
    the rms of the torque's second difference (worst joint), its growth
    (:func:`ripple_growth`), the rms over the last RIPPLE_TAIL of the run of its part the
    force does not explain (:func:`unexplained_ripple`, worst joint) and the verdict (rule
    above).
    """
    finite = bool(tau.size and np.all(np.isfinite(tau)))
    k = len(tau)
    if not finite or k < 3:
        return {
            "torque_saturation_fraction": math.nan,
            "torque_rate_limited_fraction": math.nan,
            "torque_ripple_rms_nm": math.nan,
            "torque_ripple_growth": math.nan,
            "torque_ripple_unexplained_nm": math.nan,
            "stable": False,
        }
    at_limit = np.any(np.abs(tau) >= AT_LIMIT * limits, axis=1)
    step = np.abs(np.diff(tau, axis=0))
    rate_limited = (
        np.any(step >= AT_LIMIT * max_step, axis=1) if max_step > 0 else np.zeros(k - 1, bool)
    )
    d2 = np.diff(tau, n=2, axis=0)
    ripple = float(np.sqrt(np.mean(d2**2, axis=0)).max())
    w = max(1, round(RIPPLE_WINDOW_S / dt))
    growth = ripple_growth(_window_rms(d2, w))
    f2 = None
    if force is not None and len(force) == k and np.all(np.isfinite(force)):
        f2 = np.diff(force, n=2, axis=0)
    res = unexplained_ripple(d2, f2, w)
    tail = res[min(len(res) - 1, int(len(res) * (1.0 - RIPPLE_TAIL))) :]
    unexplained = float(np.sqrt(np.mean(tail**2, axis=0)).max())
    sat, rate = float(np.mean(at_limit)), float(np.mean(rate_limited))
    return {
        "torque_saturation_fraction": sat,
        "torque_rate_limited_fraction": rate,
        "torque_ripple_rms_nm": ripple,
        "torque_ripple_growth": growth,
        "torque_ripple_unexplained_nm": unexplained,
        "stable": bool(
            sat <= SATURATION_LIMIT
            and rate <= RATE_LIMITED_LIMIT
            and growth < RIPPLE_GROWTH_LIMIT
            and unexplained < RIPPLE_LIMIT_NM
        ),
    }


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


# The scenarios' metrics (position and pose tasks, contact, disturbance): docs/scenarios.md.
CONTACT_THRESHOLD_N = 0.5  # a normal force above this is contact [N]
CONTACT_WINDOW_S = 1.0  # the contact force's mean and std: over the run's last second
POSTURE_TOLERANCE_DEG = 0.5  # back at θ_d: every joint within this of it [deg]


def _shared(params: dict) -> dict:
    """The shared parameters (ric_msgs_py.robot.SHARED_PARAMS) a node's ``params`` hold,
    defaults where they do not."""
    from ric_msgs_py.robot import SHARED_PARAMS

    return {s.name: params.get(s.name, s.default) for s in SHARED_PARAMS}


class Kinematics:
    """Forward kinematics of the run's arm as both nodes load it (ric_msgs_py.robot's
    robot_text: the URDF, its probe), from recorded joint states by name, through the
    controller's model (:class:`ric_controller.model.RobotModel`, every movable joint of
    the URDF kept).

    Args:
        params: a node's parameters (the shared ones are read: urdf_path, ee_link, probe.*).
        joint_names: the names of the recorded /joint_states (controlled and held joints);
            every other joint of the URDF stays at 0 clipped into its limits.
    """

    def __init__(self, params: dict, joint_names: list[str]) -> None:
        from ric_controller.model import RobotModel
        from ric_msgs_py.robot import robot_text

        self.shared = _shared(params)
        # friction and gravity do not enter the kinematics
        self.robot = RobotModel(
            robot_text(self.shared), ee_frame=self.shared["ee_link"], friction=0.0
        )
        self.model = self.robot.model
        index = {n: k for k, n in enumerate(self.robot.joint_names)}
        # (row index, model index) of each recorded joint the model has
        self._named = [(i, index[n]) for i, n in enumerate(joint_names) if n in index]
        # a joint nobody records: 0 clipped into its limits (as the simulator holds it)
        self._rest = np.clip(0.0, self.robot.lower_limits, self.robot.upper_limits)

    def angles(self, row: np.ndarray) -> np.ndarray:
        """The model's joint angles (m,) [rad] of one recorded row of positions (n,), by
        name; a joint the row does not name at its rest (0 clipped into its limits)."""
        q = self._rest.copy()
        for i, k in self._named:
            q[k] = row[i]
        return q

    def frames(self, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """(positions (K, 3) [m], rotations (K, 3, 3)) of the link ``frame`` in the world
        (the URDF root) at every row of the recorded positions ``q`` (K, n)."""
        if frame not in self.robot.link_names:
            raise ValueError(f"the URDF has no link {frame!r}")
        p, R = np.zeros((len(q), 3)), np.zeros((len(q), 3, 3))
        for k, row in enumerate(q):
            R[k], p[k] = self.robot.link_placement(self.angles(row), frame)
        return p, R

    def chain(self, q: np.ndarray, frame: str) -> np.ndarray:
        """The arm's points (K, n_joints + 2, 3) [m], world frame, at every row of ``q``
        (K, n): the base (the URDF root's origin), every joint's origin in the model's
        order, then the link ``frame``'s origin; :meth:`branches` says which points are
        joined."""
        robot = self.robot
        n = robot.m + 1  # the model's joints, the universe (the base) included
        out = np.zeros((len(q), n + 1, 3))
        for k, row in enumerate(q):
            out[k, 1:n] = robot.joint_origins(self.angles(row))
            _, out[k, -1] = robot.link_placement(self.angles(row), frame)
        return out

    def branches(self, frame: str) -> list[list[int]]:
        """The polylines that draw the tree of :meth:`chain`'s points (indices into them):
        from the base along each joint's first child, and a new polyline from a joint to
        each other child (another arm, a finger); ``frame`` hangs from its joint."""
        model = self.model
        ee = model.njoints
        parent = {j: int(model.parents[j]) for j in range(1, model.njoints)}
        parent[ee] = int(model.frames[model.getFrameId(frame)].parentJoint)
        return tree_polylines(parent)


def tree_polylines(parent: dict[int, int], root: int = 0) -> list[list[int]]:
    """Polylines covering every edge of the tree {node: its parent} once: each starts at
    the root or at a branching node and follows first children (in node order) down to a
    leaf. A chain is one polyline."""
    children: dict[int, list[int]] = {}
    for node in sorted(parent):
        children.setdefault(parent[node], []).append(node)
    lines, starts = [], [(root, c) for c in children.get(root, [])]
    while starts:
        a, b = starts.pop(0)
        line = [a, b]
        while children.get(line[-1]):
            first, *others = children[line[-1]]
            starts += [(line[-1], c) for c in others]
            line.append(first)
        lines.append(line)
    return lines


def _common(series: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps, state rows, task rows) of the stamps with both a state and a task message."""
    return np.intersect1d(series["state_t"], series["task_t"], return_indices=True)


def _max_rms(v: np.ndarray) -> tuple[float, float]:
    return (_f(np.abs(v).max()), _f(np.sqrt(np.mean(v**2)))) if len(v) else (math.nan,) * 2


def theta_d(ctl: dict, q0: np.ndarray) -> np.ndarray:
    """θ_d (m,) [rad] of the joint impedance as the controller takes it: ``q_d_deg``, or
    where unset the initial joint angles (``q0``, the first recorded posture, if those do
    not fit the arm)."""
    deg = ctl.get("q_d_deg") or _shared(ctl)["initial_joint_angles_deg"]
    return np.radians(deg) if len(deg) == len(q0) else np.asarray(q0, float)


def posture_error(series: dict, ctl: dict) -> dict:
    """|q − θ_d| [deg] of the weighted joints (weight above the smallest: those the joint
    (null-space) impedance is meant to hold), max and rms over the run and at its end;
    θ_d is ``q_d_deg``, or the initial posture where unset (as the controller takes it)."""
    names = series["joint_names"]
    weight = np.array(ctl.get("weight") or [], float)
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
    published for the same stamp; the contact force when the simulator has a wall.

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
        "orientation_reference": "x_d" if ctl.get("task") == "pose" else "initial",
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
    if sim.get("environment") == "wall":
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
    n = np.asarray(sim.get("wall.normal", [0.0, 0.0, 1.0]), float)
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
    n = np.asarray(sim.get("wall.normal", [0.0, 0.0, 1.0]), float)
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
        "link": sim.get("disturbance.link", ""),
        "start_s": start,
        "end_s": end,
        "peak_force_n": _f(np.linalg.norm(series["push"][:, :3], axis=1).max()),
        "position_error_max_mm": math.nan,
    }
    if pose is not None:
        tp, pos = pose
        out["position_error_max_mm"] = _max_rms(pos[tp >= start - 1e-9])[0]
    m = len(ctl.get("weight") or []) or series["q"].shape[1]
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
    kind = ctl.get("task", "polar")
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
    urdf = urdf_effort_limits(sim.get("urdf_path", ctl.get("urdf_path", "")), names[: tau.shape[1]])
    limits = np.minimum(
        _limits(ctl.get("torque_limits"), urdf), _limits(sim.get("effort_limits"), urdf)
    )
    cmd_t = series.get("cmd_t", np.zeros(0))
    dt = float(np.median(np.diff(cmd_t))) if len(cmd_t) > 1 else 1e-3
    m.update(
        torque_stability(
            tau,
            limits,
            float(ctl.get("max_torque_step", _default("max_torque_step"))),
            dt if dt > 0 else 1e-3,
            _force_at(series, cmd_t),
        )
    )
    m["stable"] = m["stable"] and m["finite"]
    m["parameters"] = {"ric_controller": ctl, "ric_sim": sim}
    return m


def _controlled_count(series: dict, ctl: dict, sim: dict) -> int:
    """How many of /joint_states' joints (the first ones) the controller drives: its
    ``controlled_joints``, else as many as a command carries, else one per initial angle."""
    for p in (ctl, sim):
        if p.get("controlled_joints"):
            return len(p["controlled_joints"])
    tau = series.get("cmd_effort")
    if tau is not None and len(tau):
        return int(tau.shape[1])
    return len(_shared({**sim, **ctl})["initial_joint_angles_deg"])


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


PARAMETER_NODES = {
    f"/{contract.CONTROLLER_NODE}": "ric_controller",
    f"/{contract.SIM_NODE}": "ric_sim",
}


def _stamp(msg) -> int:
    return contract.stamp_to_ns(msg.header.stamp)


def _resets(states: list) -> list[tuple[int, int]]:
    """(log time ns, stamp ns reached before it) of every reset in the recorded states
    (in the order they were recorded): the stamps go back and the next state goes on from
    there. A lone state stamped in the past (a stray or forged message, followed by the
    run's own next state) is no reset."""
    out, newest = [], -1
    for k, (log, msg) in enumerate(states):
        s = _stamp(msg)
        if s < newest:
            nxt = _stamp(states[k + 1][1]) if k + 1 < len(states) else s
            if s <= nxt < newest:
                out.append((log, newest))
                newest = s
        else:
            newest = s
    return out


def _epoch_of(log: int, stamp: int, reset_logs: list, epoch_states: list) -> int:
    """The epoch (0: before the first reset) a message logged at ``log`` with ``stamp``
    belongs to: the one its log time falls in, unless no state of that epoch so new had
    been recorded yet (an answer to a state of the epoch before, recorded late)."""
    import bisect

    j = bisect.bisect_right(reset_logs, log)
    while j > 0:
        logs, stamps = epoch_states[j]
        i = bisect.bisect_right(logs, log)
        if i and stamps[i - 1] >= stamp:
            break
        j -= 1
    return j


def split_recording(msgs: dict) -> tuple[list[dict], list[dict], list[dict]]:
    """The recorded run cut at every reset and every accepted parameter change.

    ``msgs``: {topic: [(log time ns, message), ...]} with the step topics and
    /parameter_events. Returns (events, segments, initial): each event {"kind": "reset" |
    "parameters", "t_s": simulation time it happened at, "epoch", and for a change "node"
    and "changes" {name: value}}; each segment {"epoch", "t_start_s", "t_end_s",
    "started_by", "msgs": its messages}. Epoch k is the run after its k-th reset. A change
    is placed at the newest state recorded before it (a few steps after the node took it,
    the time its event takes to reach the recorder); changes before the first state
    (``initial``, events as above) are part of the starting parameters and cut nothing."""
    import bisect

    from rclpy.parameter import parameter_value_to_python

    from .monitor import STEP_TOPICS

    states = msgs.get(contract.JOINT_STATES, [])
    resets = _resets(states)
    reset_logs = [log for log, _ in resets]
    epoch_states = [([], []) for _ in range(len(resets) + 1)]
    for log, msg in states:
        logs, stamps = epoch_states[bisect.bisect_right(reset_logs, log)]
        if not stamps or _stamp(msg) >= stamps[-1]:  # a stray past stamp joins nothing
            logs.append(log)
            stamps.append(_stamp(msg))
    events = [
        {"kind": "reset", "t_s": newest * 1e-9, "epoch": j + 1}
        for j, (_, newest) in enumerate(resets)
    ]
    cuts = [[] for _ in epoch_states]  # per epoch: (stamp ns, event)
    initial: list[dict] = []
    for log, ev in msgs.get("/parameter_events", []):
        node = PARAMETER_NODES.get(ev.node)
        if node is None or not ev.changed_parameters:
            continue
        changes = {p.name: parameter_value_to_python(p.value) for p in ev.changed_parameters}
        j = bisect.bisect_right(reset_logs, log)
        logs, stamps = epoch_states[j]
        i = bisect.bisect_right(logs, log)
        event = {"kind": "parameters", "node": node, "changes": changes, "epoch": j}
        if i == 0 and j == 0:
            initial.append(event)
            continue
        t = stamps[i - 1] if i else 0
        event["t_s"] = t * 1e-9
        events.append(event)
        cuts[j].append((t, event))
    events.sort(key=lambda e: (e["epoch"], e["kind"] != "reset", e["t_s"]))
    segments = []
    for j, (_logs, stamps) in enumerate(epoch_states):
        bounds = [(0 if j else -1, "reset" if j else "start", [])]
        for t, ev in sorted(cuts[j], key=lambda c: c[0]):
            if bounds[-1][0] == t:
                bounds[-1][2].append(ev)
            else:
                bounds.append((t, "parameters", [ev]))
        for k, (t0, why, evs) in enumerate(bounds):
            t1 = bounds[k + 1][0] if k + 1 < len(bounds) else math.inf
            segments.append(
                {
                    "epoch": j,
                    "t_start_s": max(t0, 0) * 1e-9,
                    "t_end_s": (t1 if t1 < math.inf else (stamps[-1] if stamps else 0)) * 1e-9,
                    "started_by": why,
                    "_from": t0,
                    "_to": t1,
                    "_events": evs,
                    "msgs": {},
                }
            )
    for topic in STEP_TOPICS:
        for log, msg in msgs.get(topic, []):
            stamp = _stamp(msg)
            j = _epoch_of(log, stamp, reset_logs, epoch_states)
            for seg in segments:
                # a change cuts at its state: that state belongs to the segment after it
                if (
                    seg["epoch"] == j
                    and seg["_from"] <= stamp
                    and (stamp < seg["_to"] or seg["_to"] == math.inf)
                ):
                    seg["msgs"].setdefault(topic, []).append((log, msg))
                    break
    for seg in segments:
        seg["changes"] = {}
        for ev in seg.pop("_events"):
            seg["changes"].setdefault(ev["node"], {}).update(ev["changes"])
        del seg["_from"], seg["_to"]
    return events, segments, initial


def recording_params(meta: dict, params_file: dict | None, path) -> dict:
    """The params file of a recorded run: the one in its metadata (``ric run`` writes it
    there), or ``params_file`` for a recording that carries none (a bag recorded with
    ``ros2 bag record``, say). ValueError when both are there: the recording's own are
    the run's."""
    own = meta.get("params")
    if params_file is not None and own:
        raise ValueError(
            f"{path} carries its run's own parameters; a scenario or config is "
            "for a recording without them"
        )
    return params_file if params_file is not None else (own or {})


def metrics_from_series(
    series: dict,
    params: dict,
    duration: float,
    planned_s: float,
    guard_events: list[dict],
    guard_peaks: dict,
    recording: str | None,
) -> dict:
    """The metrics of a run (its first epoch) from its arrays ``series``
    (:func:`monitor.series_from_records`), the nodes' parameters ``params`` {"ric_controller":
    {...}, "ric_sim": {...}}, over [0, ``duration``] of the ``planned_s`` it was to run, with
    the guard's events and peaks (:func:`control_verdict.control_report_of`); ``recording``:
    its bag, None when none was written. The one path both sources take: a bag read back
    (:func:`metrics_from_recording`) and the values an in-process run held
    (:class:`~ric_bringup.inproc.MemoryRecording`). ``events`` and ``segments`` empty: the
    caller fills them when the run was reset or changed while it ran."""
    from .control_verdict import control_report_of

    ctl = params["ric_controller"]
    m = compute_metrics(series, ctl, params["ric_sim"], duration)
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
    from .config import node_params
    from .monitor import DISTURBANCE, STEP_TOPICS, series_from_messages
    from .recording import deserialize, read_recording

    topics, meta = read_recording(path)
    msgs = {
        t: deserialize(topics, t) for t in (*STEP_TOPICS, contract.DIAGNOSTICS, "/parameter_events")
    }
    events, segments, initial = split_recording(msgs)
    cfg = recording_params(meta, params_file, path)
    params = {n: node_params(cfg, n) for n in ("ric_controller", "ric_sim")}
    for ev in initial:
        params[ev["node"]].update(ev["changes"])
    # the top level: the first epoch, its segments together
    first = {
        t: [r for seg in segments if seg["epoch"] == 0 for r in seg["msgs"].get(t, [])]
        for t in STEP_TOPICS
    }
    first[contract.DIAGNOSTICS] = msgs[contract.DIAGNOSTICS]
    # the applied disturbance is no step topic (not cut into segments): the first epoch's
    resets = _resets(msgs.get(contract.JOINT_STATES, []))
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
    )
    m["events"] = events
    m["segments"] = []
    if len(segments) > 1:
        for seg in segments:
            for node, changes in seg["changes"].items():
                params[node] = {**params[node], **changes}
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
                row.update(sm)
            m["segments"].append(row)
    return m
