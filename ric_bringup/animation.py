"""An animation of a run (GIF), drawn headless from its recording.

The arm in the plane of the crank at the recording's own pace: links and joints, the crank
circle, the end-effector's path so far, the target point X_d of the controller, and the
simulated time in a corner. ``animate_compare`` draws several runs side by side, one panel
per mode, on the same axes and the same clock.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FPS = 20  # frames per simulated second: the GIF plays at the run's own pace
DPI = 80


def frame_times(runs: list[dict], fps: int = FPS) -> np.ndarray:
    """Simulated time of each frame [s]: every 1/fps from the first state to the last
    state of the longest run."""
    t = max((r["series"]["state_t"] for r in runs), key=len)
    return np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)


def at(times: np.ndarray, t: float) -> int:
    """Index of the first sample at or after ``t`` (the last one past the end)."""
    return min(int(np.searchsorted(times, t - 1e-12)), len(times) - 1)


def frame(run: dict, t: float) -> dict:
    """What one panel shows at simulated time ``t``: ``arm`` (m + 1, 2) joint and tip
    points, ``trail`` (k, 2) the tip's path so far, ``target`` (2,) X_d or None, and
    ``t`` the stamp of the state shown [s]."""
    st = run["series"]["state_t"]
    i = at(st, t)
    t_task, p_task = target_points(run)
    target = p_task[at(t_task, t)] if len(t_task) else None
    pts = run["points"]
    return {"arm": pts[i], "trail": pts[:i + 1, -1], "target": target, "t": float(st[i])}


def target_points(run: dict) -> tuple[np.ndarray, np.ndarray]:
    """The controller's target X_d as a world point (K, 2) at its stamps (K,): the point
    at angle φ_d and distance r_d from the crank centre (polar task)."""
    s = run["series"]
    if "task_t" not in s or not len(s["task_t"]):
        return np.zeros(0), np.zeros((0, 2))
    phi_d, r_d = s["x_d"][:, 0], s["x_d"][:, 1]
    pts = run["centre"] + np.column_stack([np.cos(phi_d), np.sin(phi_d)]) * r_d[:, None]
    return s["task_t"], pts


def _limits(runs: list[dict]) -> tuple[tuple[float, float], tuple[float, float]]:
    pts = np.concatenate([r["points"].reshape(-1, 2) for r in runs])
    centre = np.array([r["centre"] for r in runs])
    radius = max(r["radius"] for r in runs)
    lo = np.minimum(pts.min(axis=0), centre.min(axis=0) - radius) - 0.05
    hi = np.maximum(pts.max(axis=0), centre.max(axis=0) + radius) + 0.05
    return (lo[0], hi[0]), (lo[1], hi[1])


def animate(runs: dict[str, dict], path: str | Path, fps: int = FPS) -> Path:
    """Write one GIF with a panel per run ({title: run of :func:`plots.load_run`}); every
    panel shows the state of the same simulated time. Returns the path."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    from .figures import headless as _mpl

    plt = _mpl()
    loaded = list(runs.values())
    n = len(loaded)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.4), squeeze=False)
    axes = axes[0]
    xlim, ylim = _limits(loaded)
    frame_t = frame_times(loaded, fps)
    artists = []
    for ax, (title, run) in zip(axes, runs.items()):
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_title(title)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.add_patch(plt.Circle(run["centre"], run["radius"], fill=False, ls="--",
                                color="0.5"))
        ax.plot(*run["centre"], "+", color="0.4")
        arm, = ax.plot([], [], "-o", color="tab:blue", lw=2.5, ms=5)
        trail, = ax.plot([], [], color="tab:red", lw=1.0, alpha=0.8, label="end-effector")
        goal, = ax.plot([], [], "x", color="tab:green", ms=9, mew=2, label="target X_d")
        clock = ax.text(0.03, 0.95, "", transform=ax.transAxes, va="top", family="monospace")
        ax.legend(loc="lower right", fontsize=7)
        artists.append((run, arm, trail, goal, clock))

    def draw(k):
        out = []
        for run, arm, trail, goal, clock in artists:
            f = frame(run, frame_t[k])
            arm.set_data(f["arm"][:, 0], f["arm"][:, 1])
            trail.set_data(f["trail"][:, 0], f["trail"][:, 1])
            if f["target"] is not None:
                goal.set_data([f["target"][0]], [f["target"][1]])
            clock.set_text(f"t = {f['t']:5.2f} s")
            out += [arm, trail, goal, clock]
        return out

    fig.tight_layout()
    anim = FuncAnimation(fig, draw, frames=len(frame_t), blit=True)
    path = Path(path)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=DPI)
    plt.close(fig)
    return path
