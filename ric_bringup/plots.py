"""Figures of a run, drawn from its recording (matplotlib, PNG, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import headless as _mpl
from .figures import save as _save
from .metrics import crank_tracking

STICK_PERIOD_S = 0.1


def load_run(recording: str | Path) -> dict:
    """Series and parameters of a recorded run, plus the arm's joint points along it."""
    import ric_msgs_py as contract

    from .config import node_params
    from .metrics import impedance_residual
    from .monitor import STEP_TOPICS, series_from_messages
    from .recording import deserialize, read_recording

    topics, meta = read_recording(recording)
    msgs = {t: deserialize(topics, t) for t in (*STEP_TOPICS, contract.DIAGNOSTICS)}
    series = series_from_messages(msgs)
    cfg = meta.get("params", {})
    ctl = node_params(cfg, "ric_controller")
    run = {"series": series, "ctl": ctl, "meta": meta, "mode": ctl.get("mode", "ric")}
    run.update(_geometry(series, ctl))
    if "task_t" in series:
        run["residual"] = impedance_residual(series, ctl)
    return run


def _geometry(series: dict, ctl: dict) -> dict:
    """Joint and tip positions (N, m + 1, 2) at each state, crank centre and radius."""
    import pinocchio as pin

    from ric_controller.model import RobotModel
    from ric_sim.node import package_urdf

    model = RobotModel(ctl.get("urdf_path") or package_urdf(), "ee", friction=0.0)
    q0 = np.deg2rad(ctl.get("initial_joint_angles_deg", [90.0, 30.0, -110.0, -40.0]))
    radius = float(ctl.get("crank.radius", 0.15))
    p0 = model.evaluate(q0, np.zeros(model.m)).p
    centre = np.array(ctl.get("crank.centre") or (p0[:2] + [radius, 0.0]))
    pts = []
    for q in series.get("q", np.zeros((0, model.m))):
        pin.forwardKinematics(model.model, model.data, q)
        pin.updateFramePlacements(model.model, model.data)
        joints = [model.data.oMi[j].translation[:2].copy() for j in range(1, model.model.njoints)]
        tip = model.data.oMf[model.model.getFrameId("ee")].translation[:2].copy()
        pts.append(np.vstack([joints, tip]))
    return {"points": np.array(pts), "centre": centre, "radius": radius,
            "joint_names": list(model.joint_names)}


def draw_sticks(ax, run: dict, title: str | None = None) -> None:
    """Stick pictures of arm and crank every 0.1 s over the turn (the paper's Fig. 3a/4a)."""
    s, pts = run["series"], run["points"]
    t = s["state_t"]
    t_end = run["ctl"].get("trajectory.start_s", 0.0) + run["ctl"].get("trajectory.t_f", 2.0)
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


def plot_run(out_dir: str | Path, recording: str | Path | None = None) -> list[Path]:
    """Write the run's figures into ``out_dir``; their paths."""
    plt = _mpl()
    out_dir = Path(out_dir)
    run = load_run(recording or out_dir)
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

    m = s["tau"].shape[1]
    fig, axes = plt.subplots(m, 1, figsize=(9, 2.1 * m), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        for part, style in (("tau", "-"), ("tau_effector", "--"), ("tau_comp", ":"),
                            ("tau_joint", "-.")):
            ax.plot(s["torque_t"], s[part][:, i], style, label=part, lw=1.0)
        ax.set_ylabel(f"{run['joint_names'][i]} [Nm]")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8, ncol=4)
    np.atleast_1d(axes)[0].set_title(f"{run['mode']}: torque per joint and its parts")
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    paths.append(_save(fig, out_dir / "torques.png"))

    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    res = run["residual"]
    for i, (name, unit) in enumerate(zip(s["task_names"], ("Nm", "N"))):
        axes[i].plot(t, res[:, i])
        axes[i].set_ylabel(f"{name} [{unit}]")
        axes[i].grid(alpha=0.3)
    axes[0].set_title(f"{run['mode']}: end-effector impedance residual "
                      "M_e dẌ + B_e dẊ + K_e dX + F_ext")
    axes[-1].set_xlabel("t [s]")
    paths.append(_save(fig, out_dir / "impedance_residual.png"))
    from .animation import animate

    paths.append(animate({run["mode"]: run}, out_dir / "arm.gif"))
    return paths


def plot_compare(runs: dict, out_dir: str | Path) -> Path:
    """One figure with a column per mode: stick pictures above, joint angles below
    (conventional vs. ric is the paper's Fig. 3 vs. Fig. 4); and ``compare.gif``, the runs
    animated side by side."""
    plt = _mpl()
    loaded = {mode: load_run(rec) for mode, rec in runs.items()}
    n = len(loaded)
    fig, axes = plt.subplots(2, n, figsize=(5.2 * n, 9.5))
    axes = np.array(axes).reshape(2, n)
    lims = np.array([[r["points"][..., 0].min(), r["points"][..., 0].max(),
                      r["points"][..., 1].min(), r["points"][..., 1].max()]
                     for r in loaded.values()])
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

    animate(loaded, Path(out_dir) / "compare.gif")  # the three modes side by side, one clock
    return path
