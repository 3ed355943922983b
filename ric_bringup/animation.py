"""An animation of a run (GIF), drawn headless from its recording.

The arm at the recording's own pace: links and joints, the end-effector's path so far, the
target point X_d of the controller, and the simulated time in a corner. A planar arm is
drawn in the plane of its crank (with the crank circle); an arm in space in two views,
from the side (x-z) and from the front (y-z). :func:`animate` draws several runs side by side,
one panel (or pair of panels) per mode, on the same axes and the same clock.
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


# the axes drawn: a crank's plane; an arm in space from its side (x-z: the arm's shape,
# for an arm reaching along x) and from the front (y-z)
VIEWS = {2: (("", (0, 1)),), 3: (("side", (0, 2)), ("front", (1, 2)))}
AXIS_NAMES = "xyz"


def frame(run: dict, t: float) -> dict:
    """What one panel shows at simulated time ``t``: ``arm`` (k, D) joint and tip points
    (D = 2 in a crank's plane, 3 in space), ``trail`` (i, D) the tip's path so far,
    ``target`` (D,) X_d as a point or None, and ``t`` the stamp of the state shown [s]."""
    st = run["series"]["state_t"]
    i = at(st, t)
    t_task, p_task = target_points(run)
    target = p_task[at(t_task, t)] if len(t_task) else None
    pts = run["points"]
    return {"arm": pts[i], "trail": pts[: i + 1, -1], "target": target, "t": float(st[i])}


def target_points(run: dict) -> tuple[np.ndarray, np.ndarray]:
    """The controller's target X_d as a world point (K, D) at its stamps (K,): for the
    polar task the point at angle φ_d and distance r_d from the crank centre; for the
    position and pose tasks its first three coordinates."""
    s = run["series"]
    dim = run["points"].shape[-1]
    if "task_t" not in s or not len(s["task_t"]):
        return np.zeros(0), np.zeros((0, dim))
    if run.get("centre") is None:
        return s["task_t"], s["x_d"][:, :dim]
    phi_d, r_d = s["x_d"][:, 0], s["x_d"][:, 1]
    pts = run["centre"] + np.column_stack([np.cos(phi_d), np.sin(phi_d)]) * r_d[:, None]
    return s["task_t"], pts


def _limits(runs: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (D,) of every point drawn, the crank circles included, with a margin."""
    dim = runs[0]["points"].shape[-1]
    pts = np.concatenate([r["points"].reshape(-1, dim) for r in runs])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for r in runs:
        if r.get("centre") is not None:
            c = np.asarray(r["centre"], float)
            lo[:2] = np.minimum(lo[:2], c - r["radius"])
            hi[:2] = np.maximum(hi[:2], c + r["radius"])
    return lo - 0.05, hi + 0.05


def animate(runs: dict[str, dict], path: str | Path, fps: int = FPS) -> Path:
    """Write one GIF with a panel per run ({title: run of :func:`plots.load_run`}); every
    panel shows the state of the same simulated time. Returns the path."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    from .figures import headless as _mpl

    plt = _mpl()
    loaded = list(runs.values())
    dim = loaded[0]["points"].shape[-1]
    views = VIEWS[dim]
    n = len(loaded) * len(views)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.4), squeeze=False)
    axes = iter(axes[0])
    lo, hi = _limits(loaded)
    frame_t = frame_times(loaded, fps)
    artists = []
    for title, run in runs.items():
        for view, (i, j) in views:
            ax = next(axes)
            ax.set_xlim(lo[i], hi[i])
            ax.set_ylim(lo[j], hi[j])
            ax.set_aspect("equal")
            ax.grid(alpha=0.3)
            ax.set_title(f"{title} ({view})" if view else title)
            ax.set_xlabel(f"{AXIS_NAMES[i]} [m]")
            ax.set_ylabel(f"{AXIS_NAMES[j]} [m]")
            if run.get("centre") is not None:
                ax.add_patch(
                    plt.Circle(run["centre"], run["radius"], fill=False, ls="--", color="0.5")
                )
                ax.plot(*run["centre"], "+", color="0.4")
            (arm,) = ax.plot([], [], "-o", color="tab:blue", lw=2.5, ms=5)
            (trail,) = ax.plot([], [], color="tab:red", lw=1.0, alpha=0.8, label="end-effector")
            (goal,) = ax.plot([], [], "x", color="tab:green", ms=9, mew=2, label="target X_d")
            clock = ax.text(0.03, 0.95, "", transform=ax.transAxes, va="top", family="monospace")
            ax.legend(loc="lower right", fontsize=7)
            artists.append((run, (i, j), arm, trail, goal, clock))

    def draw(k):
        out = []
        for run, (i, j), arm, trail, goal, clock in artists:
            f = frame(run, frame_t[k])
            arm.set_data(f["arm"][:, i], f["arm"][:, j])
            trail.set_data(f["trail"][:, i], f["trail"][:, j])
            if f["target"] is not None:
                goal.set_data([f["target"][i]], [f["target"][j]])
            clock.set_text(f"t = {f['t']:5.2f} s")
            out += [arm, trail, goal, clock]
        return out

    fig.tight_layout()
    anim = FuncAnimation(fig, draw, frames=len(frame_t), blit=True)
    path = Path(path)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=DPI)
    plt.close(fig)
    return path
