"""An animation of a run (GIF), drawn headless from its recording.

The arm at the recording's own pace: links and joints, the end-effector's path so far, the
target point X_d of the controller, and the simulated time in a corner. A planar arm is
drawn in the plane of its crank (with the crank circle); an arm in space in two views, in
perspective (3-D) and from the front (y-z). A tree (two arms, a hand's fingers) is drawn
branch by branch (a run's ``branches``: polylines of its points), never as one line
through every link. :func:`animate` draws several runs side by side, one panel (or pair of
panels) per mode, on the same axes and the same clock.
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


# the axes drawn: a crank's plane; an arm in space in perspective (all three axes: a
# 7-joint arm's elbow and wrist read only so) and from the front (y-z)
VIEWS = {2: (("", (0, 1)),), 3: (("3-D", (0, 1, 2)), ("front", (1, 2)))}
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


def branches(run: dict) -> list[list[int]]:
    """The polylines of a run's points (indices): its ``branches``, or one chain through
    every point (a serial arm's joints, then its tip)."""
    return run.get("branches") or [list(range(run["points"].shape[1]))]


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
    panel shows the state of the same simulated time. Returns the path.

    The figure is drawn once: its axes, circles and legends are rendered a single time
    into the Agg canvas and kept as a background; each frame restores that background and
    draws only the moving artists (arm, trail, target, clock) over it. The view of every
    axis is fixed (limits, 3-D camera), so the background stays valid for every frame."""
    from .figures import headless as _mpl

    plt = _mpl()
    loaded = list(runs.values())
    dim = loaded[0]["points"].shape[-1]
    views = VIEWS[dim]
    n = len(loaded) * len(views)
    fig = plt.figure(figsize=(4.2 * n, 4.4))
    lo, hi = _limits(loaded)
    frame_t = frame_times(loaded, fps)
    artists = []
    legends = []
    k = 0
    for title, run in runs.items():
        for view, axes_ij in views:
            k += 1
            spatial = len(axes_ij) == 3
            ax = fig.add_subplot(1, n, k, **({"projection": "3d"} if spatial else {}))
            ax.set_xlim(lo[axes_ij[0]], hi[axes_ij[0]])
            ax.set_ylim(lo[axes_ij[1]], hi[axes_ij[1]])
            if spatial:
                ax.set_zlim(lo[2], hi[2])
                ax.set_box_aspect(tuple(hi - lo))  # metres the same along every axis
                ax.view_init(elev=20.0, azim=-60.0)
                ax.set_zlabel("z [m]")
            else:
                ax.set_aspect("equal")
                ax.grid(alpha=0.3)
            ax.set_title(f"{title} ({view})" if view else title)
            ax.set_xlabel(f"{AXIS_NAMES[axes_ij[0]]} [m]")
            ax.set_ylabel(f"{AXIS_NAMES[axes_ij[1]]} [m]")
            if run.get("centre") is not None:
                ax.add_patch(
                    plt.Circle(run["centre"], run["radius"], fill=False, ls="--", color="0.5")
                )
                ax.plot(*run["centre"], "+", color="0.4")
            empty = ([],) * len(axes_ij)
            arm = [ax.plot(*empty, "-o", color="tab:blue", lw=2.5, ms=4)[0] for _ in branches(run)]
            (trail,) = ax.plot(*empty, color="tab:red", lw=1.0, alpha=0.8, label="end-effector")
            (goal,) = ax.plot(*empty, "x", color="tab:green", ms=9, mew=2, label="target X_d")
            clock = (ax.text2D if spatial else ax.text)(
                0.03, 0.95, "", transform=ax.transAxes, va="top", family="monospace"
            )
            legends.append(ax.legend(loc="lower right", fontsize=7))
            moving = [*arm, trail, goal, clock]
            for a in moving:
                a.set_animated(True)  # left out of the background, drawn per frame
            artists.append((ax, run, axes_ij, list(zip(branches(run), arm)), trail, goal, clock))

    def put(line, pts, axes_ij):
        if len(axes_ij) == 3:
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        else:
            line.set_data(pts[:, axes_ij[0]], pts[:, axes_ij[1]])

    fig.tight_layout()
    fig.set_dpi(DPI)  # laid out as for a PNG, drawn at the GIF's resolution
    canvas = fig.canvas
    canvas.draw()  # the background: everything but the moving artists, once
    background = canvas.copy_from_bbox(fig.bbox)
    # the legends stay on top of the arm, as in a full redraw
    keys = [canvas.copy_from_bbox(leg.get_window_extent()) for leg in legends]

    def render(t: float) -> np.ndarray:
        canvas.restore_region(background)
        for ax, run, axes_ij, arm, trail, goal, clock in artists:
            f = frame(run, t)
            for branch, line in arm:
                put(line, f["arm"][branch], axes_ij)
            put(trail, f["trail"], axes_ij)
            if f["target"] is not None:
                put(goal, f["target"][None, :], axes_ij)
            clock.set_text(f"t = {f['t']:5.2f} s")
            for a in (trail, *(line for _, line in arm), goal, clock):
                ax.draw_artist(a)
        for key in keys:
            canvas.restore_region(key)
        return np.asarray(canvas.buffer_rgba())[..., :3]

    # the last frame holds every colour the animation shows (the whole trail among them)
    palette = Palette(render(frame_t[-1]))
    images = [palette.image(render(t)) for t in frame_t]
    plt.close(fig)
    path = Path(path)
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=round(1000 / fps),  # the run's own pace
        loop=0,
    )
    return path


class Palette:
    """The 255 colours of every frame of a GIF, chosen once (median cut of one frame
    (H, W, 3) uint8), so that colours do not flicker between frames and no frame pays for
    choosing its own. Each colour is mapped to its nearest palette entry exactly (a table
    over the 2^24 colours, filled as colours appear): the white background stays white."""

    UNKNOWN = 255  # a table entry not yet filled (the palette uses entries 0..254)

    def __init__(self, rgb: np.ndarray):
        from PIL import Image

        chosen = Image.fromarray(np.ascontiguousarray(rgb)).quantize(
            colors=255, method=Image.Quantize.MEDIANCUT
        )
        flat = chosen.getpalette() or []
        n = min(255, len(flat) // 3)
        self.colours = np.array(flat[: 3 * n], dtype=np.int32).reshape(n, 3)
        self.table = np.full(1 << 24, self.UNKNOWN, dtype=np.uint8)
        self.flat = bytes(np.pad(self.colours, ((0, 256 - n), (0, 0))).astype(np.uint8).ravel())

    def indices(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W) palette index of each pixel of ``rgb`` (H, W, 3) uint8."""
        key = (
            (rgb[..., 0].astype(np.uint32) << 16)
            | (rgb[..., 1].astype(np.uint32) << 8)
            | rgb[..., 2].astype(np.uint32)
        )
        idx = self.table[key]
        new = np.unique(key[idx == self.UNKNOWN])
        if len(new):
            c = np.column_stack([new >> 16, (new >> 8) & 255, new & 255]).astype(np.int32)
            d = ((c[:, None, :] - self.colours[None, :, :]) ** 2).sum(axis=2)
            self.table[new] = d.argmin(axis=1).astype(np.uint8)
            idx = self.table[key]
        return idx

    def image(self, rgb: np.ndarray):
        """``rgb`` (H, W, 3) uint8 as a palette ("P") image of these colours."""
        from PIL import Image

        idx = np.ascontiguousarray(self.indices(rgb))
        im = Image.frombuffer("P", (idx.shape[1], idx.shape[0]), idx.tobytes(), "raw", "P", 0, 1)
        im.putpalette(self.flat)
        return im
