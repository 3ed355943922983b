"""Figures of a run, drawn from its recording (matplotlib, PNG, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import headless as _mpl
from .figures import save as _save
from .metrics import crank_tracking

STICK_PERIOD_S = 0.1


def load_run(recording: str | Path, params_file: dict | None = None) -> dict:
    """Series and parameters of a recorded run (``params_file`` for a recording without
    its own: :func:`recording_series.recording_params`), plus the arm's geometry along it.
    The parameters are the run's resolved configuration (``config``, a
    :class:`run_config.RunConfig`: the run folder's config.yaml, or resolved from the
    params file); ``ctl``, ``sim``: every parameter of each node, as dicts."""
    import ric_msgs_py as contract

    from ..record.monitor import DISTURBANCE, STEP_TOPICS, series_from_messages
    from ..record.recording import deserialize, read_recording
    from ..record.recording_series import recording_params
    from ..running.run_config import run_config_of
    from .metrics import impedance_residual

    topics, meta = read_recording(recording)
    msgs = {t: deserialize(topics, t) for t in (*STEP_TOPICS, contract.DIAGNOSTICS, DISTURBANCE)}
    series = series_from_messages(msgs)
    cfg = recording_params(meta, params_file, recording)
    config = run_config_of(recording if params_file is None else None, cfg)
    ctl = config.controller.as_dict()
    run = {
        "series": series,
        "config": config,
        "ctl": ctl,
        "sim": config.sim.as_dict(),
        "meta": meta,
        "mode": ctl["mode"],
        "task": ctl["task"],
    }
    run.update(
        _geometry(series, config)
        if run["task"] == "polar"
        else _task_geometry(series, ctl, run["sim"])
    )
    if "task_t" in series:
        run["residual"] = impedance_residual(series, ctl)
    run["tf"] = tf_chain(topics, config.robot.ee_link)
    return run


def tf_chain(topics: dict, ee_frame: str) -> dict | None:
    """The arm as the run's own /tf and /tf_static put it (what the state publisher
    sent): ``state_t`` (K,) [s], the stamps of the /tf messages that move the arm, and
    ``points`` (K, n + 2, 3) [m], world frame: the origin of the root link (the arm's base),
    of the child link of every moving joint on the path from it to ``ee_frame``, base to
    tip, then ``ee_frame``'s (as :meth:`kinematics.Kinematics.chain` of a serial arm).
    None for a recording without them (older runs)."""
    from ric_state_publisher.core import Transform, chain

    from ..record.bag import typestore

    if "/tf" not in topics or "/tf_static" not in topics:
        return None
    store = typestore()

    def transforms(data):
        out = []
        for t in store.deserialize_cdr(data, "tf2_msgs/msg/TFMessage").transforms:
            tr, r = t.transform.translation, t.transform.rotation
            stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
            out.append(
                (stamp, Transform(t.header.frame_id, t.child_frame_id,
                                  np.array([tr.x, tr.y, tr.z]), np.array([r.x, r.y, r.z, r.w])))
            )  # fmt: skip
        return out

    static_rows = topics["/tf_static"][1]
    if not static_rows:
        return None
    fixed = {t.child: t for _, t in transforms(static_rows[-1][1])}
    latest: dict[str, Transform] = {}
    stamps, points, path = [], [], None
    world = next((t.parent for t in fixed.values() if t.parent.endswith("world")), "world")
    ee_frame = world[: -len("world")] + ee_frame  # a namespaced run's frame_prefix
    for _, data in topics["/tf"][1]:
        rows = transforms(data)
        if not rows or all(t.child.endswith("target") for _, t in rows):
            continue
        latest.update({t.child: t for _, t in rows})
        tree = {**latest, **fixed}
        if path is None:  # the root link, then the links to the tip through moving joints
            try:
                link, path, root = ee_frame, [], ee_frame
                while link != world:
                    if link in latest:
                        path.append(link)
                    root, link = link, tree[link].parent
            except KeyError:
                return None
            path = path[::-1]
            if root not in path:  # the arm starts at its base (a pedestal is drawn too)
                path.insert(0, root)
        try:
            pts = [chain(list(tree.values()), link, world)[0] for link in (*path, ee_frame)]
        except KeyError:
            continue
        stamps.append(rows[0][0] * 1e-9)
        points.append(pts)
    if not points:
        return None
    return {"state_t": np.array(stamps), "points": np.array(points)}


def _animated(run: dict, dim: int) -> dict:
    """The run as the animation draws it: the arm from the run's /tf (:func:`tf_chain`)
    where the recording has it, else the points computed from its joint angles."""
    tf = run.get("tf")
    if tf is None:
        return run
    series = {**run["series"], "state_t": tf["state_t"]}
    return {**run, "series": series, "points": tf["points"][..., :dim]}


def _geometry(series: dict, config) -> dict:
    """Joint and tip positions (N, m + 1, 2) at each state, crank centre and radius, of
    the run whose configuration is ``config`` (:class:`run_config.RunConfig`): its arm
    (the URDF as both nodes load it, the probe included), its end-effector frame, the
    crank's radius and centre the controller used."""
    import pinocchio as pin

    from ric_controller.model import RobotModel
    from ric_msgs_py.robot import robot_text

    ctl = config.controller
    ee = config.robot.ee_link
    model = RobotModel(robot_text(ctl.as_dict()), ee, friction=0.0)
    radius = float(ctl["crank.radius"])
    centre = np.array(ctl["crank.centre"])
    pts = []
    for q in series.get("q", np.zeros((0, model.m))):
        pin.forwardKinematics(model.model, model.data, model.configuration(q))
        pin.updateFramePlacements(model.model, model.data)
        joints = [model.data.oMi[j].translation[:2].copy() for j in range(1, model.model.njoints)]
        tip = model.data.oMf[model.model.getFrameId(ee)].translation[:2].copy()
        pts.append(np.vstack([joints, tip]))
    return {
        "points": np.array(pts),
        "centre": centre,
        "radius": radius,
        "joint_names": list(model.joint_names),
    }


def _task_geometry(series: dict, ctl: dict, sim: dict) -> dict:
    """A position / pose run's end-effector path (forward kinematics of the recorded
    states, :class:`kinematics.Kinematics`), its target path X_d, and their errors over time
    (as the metrics take them), with the wall's normal force in an environment of kind
    ``wall``."""
    import pinocchio as pin

    from ric_sim.environment import environment_kind

    from .kinematics import Kinematics
    from .scenario_metrics import normal_force

    kin = Kinematics(ctl, series["joint_names"])
    out = {"joint_names": series["joint_names"], "ee": np.zeros((0, 3))}
    if "state_t" in series:
        out["ee"], R = kin.frames(series["q"], kin.shared["ee_link"])
    if "task_t" in series:
        t, i, k = np.intersect1d(series["state_t"], series["task_t"], return_indices=True)
        x_d = series["x_d"][k]
        R_d = [pin.exp3(r) for r in x_d[:, 3:6]] if x_d.shape[1] >= 6 else [R[i[0]]] * len(k)
        out.update(
            err_t=t,
            ee_d=x_d[:, :3],
            pos_err_mm=np.linalg.norm(out["ee"][i] - x_d[:, :3], axis=1) * 1e3,
            rot_err_deg=np.degrees(
                [np.linalg.norm(pin.log3(R[j] @ Rd.T)) for j, Rd in zip(i, R_d)]
            ),
        )
    if environment_kind(sim["environment"]) == "wall":
        out["contact_t"], out["contact_n"] = normal_force(series, sim, kin)
    return out


def draw_sticks(ax, run: dict, title: str | None = None) -> None:
    """Stick pictures of arm and crank every 0.1 s over the turn (the paper's Fig. 3a/4a)."""
    s, pts = run["series"], run["points"]
    t = s["state_t"]
    t_end = run["ctl"]["trajectory.start_s"] + run["ctl"]["trajectory.t_f"]
    marks = np.arange(0.0, min(t[-1], t_end) + 1e-9, STICK_PERIOD_S)
    idx = np.unique(np.searchsorted(t, marks).clip(0, len(t) - 1))
    cmap = _mpl().get_cmap("viridis")
    for k, i in enumerate(idx):
        c = cmap(k / max(1, len(idx) - 1))
        ax.plot(pts[i, :, 0], pts[i, :, 1], "-o", color=c, lw=1.2, ms=2.5, alpha=0.85)
    circle = _mpl().Circle(run["centre"], run["radius"], fill=False, ls="--", color="0.4")
    ax.add_patch(circle)
    ax.plot(*run["centre"], "+", color="0.3")
    ax.plot(pts[:, -1, 0], pts[:, -1, 1], color="tab:red", lw=0.8, alpha=0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{run['mode']}: posture every {STICK_PERIOD_S:g} s")
    ax.grid(alpha=0.3)


def draw_joints(ax, run: dict, title: str | None = None) -> None:
    """Joint angles over time (the paper's Fig. 3b/4b)."""
    s = run["series"]
    for i, name in enumerate(run["joint_names"]):
        ax.plot(s["state_t"], np.degrees(s["q"][:, i]), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("joint angle [deg]")
    ax.set_title(title or f"{run['mode']}: joint angles")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)


PROJECTIONS = (("y", "z", "front (y-z)"), ("x", "z", "side (x-z)"))
AXIS = {"x": 0, "y": 1, "z": 2}


def draw_path(ax, run: dict, plane: tuple[str, str, str], title: str | None = None) -> None:
    """The end-effector's path (actual, from the joint states) and X_d's, projected on
    ``plane`` (first axis, second axis, name), world frame [m]."""
    a, b, name = plane
    ee = run["ee"]
    ax.plot(ee[:, AXIS[a]], ee[:, AXIS[b]], color="tab:red", lw=1.2, label="actual")
    if "ee_d" in run:
        ax.plot(
            run["ee_d"][:, AXIS[a]],
            run["ee_d"][:, AXIS[b]],
            "--",
            color="0.3",
            lw=1.0,
            label="desired X_d",
        )
    if len(ee):
        ax.plot(ee[0, AXIS[a]], ee[0, AXIS[b]], "o", color="tab:green", ms=4, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{a} [m]")
    ax.set_ylabel(f"{b} [m]")
    ax.set_title(title or f"{run['mode']}: end-effector path, {name}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def _shade_disturbance(ax, run: dict) -> None:
    s = run["series"]
    if "push_t" in s:
        on = np.linalg.norm(s["push"][:, :3], axis=1) > 0
        if on.any():
            ax.axvspan(
                s["push_t"][on][0],
                s["push_t"][on][-1],
                color="tab:orange",
                alpha=0.15,
                label="disturbance",
            )


def draw_errors(axes, run: dict, title: str | None = None) -> None:
    """Position error [mm] and orientation error [deg] over time on ``axes`` (two axes),
    the disturbance window shaded."""
    if "err_t" in run:
        axes[0].plot(run["err_t"], run["pos_err_mm"], color="tab:blue")
        axes[1].plot(run["err_t"], run["rot_err_deg"], color="tab:purple")
    axes[0].set_ylabel("position error [mm]")
    ref = "X_d" if run["task"] == "pose" else "the start"
    axes[1].set_ylabel(f"orientation error\nfrom {ref} [deg]")
    for ax in axes:
        _shade_disturbance(ax, run)
        ax.grid(alpha=0.3)
    axes[0].set_title(title or f"{run['mode']}: end-effector errors")
    axes[-1].set_xlabel("t [s]")


def draw_torques(plt, run: dict):
    """One axis per joint: the commanded torque and its parts over time; the figure."""
    s = run["series"]
    m = s["tau"].shape[1]
    fig, axes = plt.subplots(m, 1, figsize=(9, 2.1 * m), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        for part, style in (
            ("tau", "-"),
            ("tau_effector", "--"),
            ("tau_comp", ":"),
            ("tau_joint", "-."),
        ):
            ax.plot(s["torque_t"], s[part][:, i], style, label=part, lw=1.0)
        ax.set_ylabel(f"{run['joint_names'][i]} [Nm]")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8, ncol=4)
    np.atleast_1d(axes)[0].set_title(f"{run['mode']}: torque per joint and its parts")
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    return fig


def plot_task_run(out_dir: Path, run: dict) -> list[Path]:
    """The figures of a position / pose run: ee_path.png (two projections, actual against
    X_d), errors.png (position and orientation error over time; the wall's normal force
    below them where there is a wall), joints.png, torques.png; their paths."""
    plt = _mpl()
    s = run["series"]
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, plane in zip(axes, PROJECTIONS):
        draw_path(ax, run, plane)
    paths.append(_save(fig, out_dir / "ee_path.png"))
    contact = "contact_t" in run
    fig, axes = plt.subplots(3 if contact else 2, 1, figsize=(9, 7 if contact else 5), sharex=True)
    draw_errors(axes[:2], run)
    if contact:
        axes[2].plot(run["contact_t"], run["contact_n"], color="tab:brown")
        axes[2].set_ylabel("normal force [N]")
        axes[2].grid(alpha=0.3)
        axes[2].set_xlabel("t [s]")
    paths.append(_save(fig, out_dir / "errors.png"))
    fig, ax = plt.subplots(figsize=(9, 5))
    draw_joints(ax, run)
    _shade_disturbance(ax, run)
    paths.append(_save(fig, out_dir / "joints.png"))
    if "tau" in s:
        paths.append(_save(draw_torques(plt, run), out_dir / "torques.png"))
    from .animation import animate

    paths.append(animate({run["mode"]: _with_chain(run)}, out_dir / "arm.gif"))
    return paths


def _with_chain(run: dict) -> dict:
    """A position / pose run with the points the animation draws: the base, the arm's
    joint origins and its end-effector (N, n_joints + 2, 3) at each state (every tenth
    state is enough at the animation's 20 frames per second), and the polylines of its
    tree (``branches``: one per arm, finger, head)."""
    from .kinematics import Kinematics

    s = run["series"]
    if run.get("tf") is not None:  # the run's own /tf, as a viewer sees it
        series = {
            "state_t": run["tf"]["state_t"],
            "task_t": s.get("task_t", np.zeros(0)),
            "x_d": s.get("x_d", np.zeros((0, 3))),
        }
        return {"series": series, "points": run["tf"]["points"]}
    kin = Kinematics(run["ctl"], s["joint_names"])
    keep = slice(None, None, 10)
    series = {
        "state_t": s["state_t"][keep],
        "task_t": s.get("task_t", np.zeros(0)),
        "x_d": s.get("x_d", np.zeros((0, 3))),
    }
    ee = kin.shared["ee_link"]
    return {"series": series, "points": kin.chain(s["q"][keep], ee), "branches": kin.branches(ee)}


def plot_run(
    out_dir: str | Path, recording: str | Path | None = None, params_file: dict | None = None
) -> list[Path]:
    """Write the run's figures into ``out_dir``; their paths (``params_file``: see
    :func:`load_run`)."""
    plt = _mpl()
    out_dir = Path(out_dir)
    run = load_run(recording or out_dir, params_file)
    if run["task"] != "polar":
        return plot_task_run(out_dir, run)
    s = run["series"]
    paths = []

    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    draw_sticks(axes[0], run)
    draw_joints(axes[1], run)
    paths.append(_save(fig, out_dir / "posture_and_joints.png"))

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    # the simulator's own crank angle (unwrapped), as the metrics take it
    t = np.intersect1d(s["state_t"], s["task_t"])
    phi_d = s["x_d"][np.searchsorted(s["task_t"], t), 0]
    err = crank_tracking(s)
    axes[0].plot(t, np.degrees(phi_d + err - phi_d[0]), label="crank angle φ (simulator)")
    axes[0].plot(t, np.degrees(phi_d - phi_d[0]), "--", label="target φ_d")
    axes[0].set_ylabel("angle turned [deg]")
    axes[0].legend()
    axes[1].plot(t, np.degrees(err), color="tab:red")
    axes[1].set_ylabel("φ − φ_d [deg]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(f"{run['mode']}: crank angle and tracking error")
    for ax in axes:
        ax.grid(alpha=0.3)
    paths.append(_save(fig, out_dir / "crank.png"))

    paths.append(_save(draw_torques(plt, run), out_dir / "torques.png"))

    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    res = run["residual"]
    for i, (name, unit) in enumerate(zip(s["task_names"], ("Nm", "N"))):
        axes[i].plot(t, res[:, i])
        axes[i].set_ylabel(f"{name} [{unit}]")
        axes[i].grid(alpha=0.3)
    axes[0].set_title(
        f"{run['mode']}: end-effector impedance residual M_e dẌ + B_e dẊ + K_e dX + F_ext"
    )
    axes[-1].set_xlabel("t [s]")
    paths.append(_save(fig, out_dir / "impedance_residual.png"))
    from .animation import animate

    paths.append(animate({run["mode"]: _animated(run, 2)}, out_dir / "arm.gif"))
    return paths


def plot_compare(runs: dict, out_dir: str | Path) -> Path:
    """One figure with a column per mode: stick pictures above, joint angles below
    (conventional vs. ric is the paper's Fig. 3 vs. Fig. 4); and ``compare.gif``, the runs
    animated side by side."""
    plt = _mpl()
    loaded = {mode: load_run(rec) for mode, rec in runs.items()}
    if any(r["task"] != "polar" for r in loaded.values()):
        return plot_task_compare(loaded, Path(out_dir))
    n = len(loaded)
    fig, axes = plt.subplots(2, n, figsize=(5.2 * n, 9.5))
    axes = np.array(axes).reshape(2, n)
    lims = np.array(
        [
            [
                r["points"][..., 0].min(),
                r["points"][..., 0].max(),
                r["points"][..., 1].min(),
                r["points"][..., 1].max(),
            ]
            for r in loaded.values()
        ]
    )
    for col, (mode, run) in enumerate(loaded.items()):
        draw_sticks(axes[0, col], run, title=f"{mode}")
        axes[0, col].set_xlim(lims[:, 0].min() - 0.05, lims[:, 1].max() + 0.05)
        axes[0, col].set_ylim(lims[:, 2].min() - 0.05, lims[:, 3].max() + 0.05)
        draw_joints(axes[1, col], run, title=f"{mode}: joint angles")
    ymin = min(ax.get_ylim()[0] for ax in axes[1])
    ymax = max(ax.get_ylim()[1] for ax in axes[1])
    for ax in axes[1]:
        ax.set_ylim(ymin, ymax)
    fig.suptitle("Crank turn under each control law (posture every 0.1 s; joint angles)")
    path = _save(fig, Path(out_dir) / "compare.png")
    from .animation import animate

    # the three modes side by side, one clock
    animate({m: _animated(r, 2) for m, r in loaded.items()}, Path(out_dir) / "compare.gif")
    return path


def plot_task_compare(loaded: dict, out_dir: Path) -> Path:
    """``compare.png`` of position / pose runs, a column per mode: the end-effector path
    (front projection, actual against X_d), its position and orientation errors, and the
    joint angles, every row on one scale."""
    plt = _mpl()
    n = len(loaded)
    fig, axes = plt.subplots(4, n, figsize=(5.2 * n, 14), squeeze=False)
    for col, (mode, run) in enumerate(loaded.items()):
        draw_path(axes[0, col], run, PROJECTIONS[0], title=f"{mode}: {PROJECTIONS[0][2]}")
        draw_errors(axes[1:3, col], run, title=f"{mode}: end-effector errors")
        draw_joints(axes[3, col], run, title=f"{mode}: joint angles")
    for row in range(1, 4):
        lo = min(ax.get_ylim()[0] for ax in axes[row])
        hi = max(ax.get_ylim()[1] for ax in axes[row])
        for ax in axes[row]:
            ax.set_ylim(lo, hi)
    fig.suptitle("End-effector path, errors and joint angles under each control law")
    path = _save(fig, out_dir / "compare.png")
    from .animation import animate

    # the modes side by side, one clock: the arm from the front and from above
    animate({mode: _with_chain(run) for mode, run in loaded.items()}, out_dir / "compare.gif")
    return path
