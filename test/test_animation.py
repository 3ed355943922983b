"""The run animation: one frame per 1/FPS simulated seconds, played at the run's pace,
each panel showing the arm, its path and the target where the recording has them
(synthetic runs, no ROS)."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageChops

from ric_bringup.analysis.animation import FPS, animate, frame, frame_times, target_points


def _run(t_end: float, moving_until: float) -> dict:
    """A two-link 'arm' whose tip turns about the origin until ``moving_until``, then rests."""
    t = np.arange(0.0, t_end + 1e-9, 0.001)
    angle = np.minimum(t, moving_until) * 2.0
    tip = np.column_stack([np.cos(angle), np.sin(angle)]) * 0.3
    points = np.stack([np.zeros_like(tip), tip / 2, tip], axis=1)  # (N, 3, 2)
    x_d = np.column_stack([angle + 0.1, np.full_like(t, 0.3)])
    series = {"state_t": t, "task_t": t, "x_d": x_d}
    return {"series": series, "points": points, "centre": np.zeros(2), "radius": 0.3}


def test_each_frame_shows_the_recorded_state_of_its_time():
    run = _run(2.0, moving_until=1.0)
    times = frame_times([run])
    np.testing.assert_allclose(times, np.arange(round(2.0 * FPS) + 1) / FPS)
    for t in times[[0, 7, 20, -1]]:
        f = frame(run, t)
        i = int(round(t * 1000))
        assert f["t"] == run["series"]["state_t"][i]
        np.testing.assert_array_equal(f["arm"], run["points"][i])
        np.testing.assert_array_equal(f["trail"], run["points"][: i + 1, -1])
        phi = run["series"]["x_d"][i, 0]
        np.testing.assert_allclose(f["target"], 0.3 * np.array([np.cos(phi), np.sin(phi)]))


def test_target_point_is_at_phi_d_and_r_d_about_the_centre():
    run = _run(1.0, moving_until=1.0)
    run["centre"] = np.array([0.5, 0.2])
    t, pts = target_points(run)
    phi, r = run["series"]["x_d"][:, 0], run["series"]["x_d"][:, 1]
    np.testing.assert_allclose(pts[:, 0], 0.5 + r * np.cos(phi), atol=1e-15)
    np.testing.assert_allclose(pts[:, 1], 0.2 + r * np.sin(phi), atol=1e-15)


def test_gif_plays_at_the_runs_pace_and_side_by_side_panels_share_one_clock(tmp_path):
    slow, short = _run(1.0, moving_until=1.0), _run(0.5, moving_until=0.5)
    im = Image.open(animate({"a": slow, "b": short}, tmp_path / "two.gif"))
    assert im.n_frames == round(1.0 * FPS) + 1  # the longer run sets the length
    assert im.info["duration"] == round(1000 / FPS)
    assert im.size[0] > im.size[1] * 1.5  # two panels side by side
    im.seek(2)
    a = im.convert("RGB")
    im.seek(3)
    assert ImageChops.difference(a, im.convert("RGB")).getbbox() is not None  # it moves


def _run_3d(t_end: float) -> dict:
    """A two-link 'arm' in space whose tip draws a circle in the x-z plane."""
    run = _run(t_end, moving_until=t_end)
    flat = run["points"]
    points = np.zeros(flat.shape[:2] + (3,))
    points[..., 0], points[..., 2] = flat[..., 0], flat[..., 1]
    points[..., 1] = 0.1  # a plane off the origin: the front view sees it as a line
    s = run["series"]
    s["x_d"] = np.column_stack([points[:, -1], np.zeros((len(points), 3))])  # a pose target
    return {"series": s, "points": points}


def test_an_arm_in_space_shows_its_points_and_pose_target_in_two_views(tmp_path):
    run = _run_3d(1.0)
    f = frame(run, 0.5)
    np.testing.assert_array_equal(f["arm"], run["points"][500])
    np.testing.assert_array_equal(f["target"], run["points"][500, -1])  # x_d's position
    im = Image.open(animate({"a": run, "b": _run_3d(0.5)}, tmp_path / "space.gif"))
    assert im.n_frames == round(1.0 * FPS) + 1
    assert im.size[0] > im.size[1] * 3  # four panels: 3-D and front view of each run
    im.seek(2)
    a = im.convert("RGB")
    im.seek(3)
    assert ImageChops.difference(a, im.convert("RGB")).getbbox() is not None


def test_a_tree_is_drawn_branch_by_branch(tmp_path):
    """A 'Y': base 0 -> 1, which carries two arms 2 and 3; drawn as two polylines (0-1-2
    and 1-3), never the one line 0-1-2-3 that would join the two tips."""
    from ric_bringup.analysis.animation import branches
    from ric_bringup.analysis.metrics import tree_polylines

    assert tree_polylines({1: 0, 2: 1, 3: 1}) == [[0, 1, 2], [1, 3]]
    assert tree_polylines({1: 0, 2: 1, 3: 2}) == [[0, 1, 2, 3]]  # a chain: one line
    assert tree_polylines({1: 0, 2: 0, 3: 2, 4: 1}) == [[0, 1, 4], [0, 2, 3]]
    run = _run_3d(0.3)
    y = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 2.0], [0.0, 1.0, 2.0]])
    run["points"] = np.repeat(y[None], len(run["series"]["state_t"]), axis=0)
    assert branches(run) == [[0, 1, 2, 3]]  # without branches: a chain
    run["branches"] = [[0, 1, 2], [1, 3]]
    assert branches(run) == run["branches"]
    im = Image.open(animate({"y": run}, tmp_path / "tree.gif"))
    assert im.n_frames == round(0.3 * FPS) + 1


def _elbow_run(elbow_from: float) -> dict:
    """Base and tip fixed, the elbow moving from height ``elbow_from`` to 0 in 0.5 s and
    resting after; two fixed points, never drawn, keep both variants' axes the same."""
    t = np.arange(0.0, 1.0 + 1e-9, 0.001)
    h = elbow_from * np.clip(1.0 - t / 0.5, 0.0, None)
    n = len(t)
    points = np.zeros((n, 5, 2))
    points[:, 1] = np.column_stack([np.full(n, 0.15), h])
    points[:, 2] = [0.3, 0.0]
    points[:, 3], points[:, 4] = [0.15, 0.1], [0.15, -0.1]
    series = {"state_t": t, "task_t": t, "x_d": points[:, 2].copy()}
    return {"series": series, "points": points, "branches": [[0, 1, 2]]}


def test_a_frame_shows_its_time_alone_with_no_trace_of_earlier_frames(tmp_path):
    """Two runs that end in the same pose after their elbows came from opposite sides:
    once both rest, their frames are the same picture (each frame is drawn on a clean
    background, nothing left of the arm where it was before); while they move, they
    differ."""
    up = Image.open(animate({"arm": _elbow_run(+0.1)}, tmp_path / "up.gif"))
    down = Image.open(animate({"arm": _elbow_run(-0.1)}, tmp_path / "down.gif"))
    assert up.size == down.size
    up.seek(2)
    down.seek(2)
    assert ImageChops.difference(up.convert("RGB"), down.convert("RGB")).getbbox() is not None
    for k in (round(0.6 * FPS), round(1.0 * FPS)):
        up.seek(k)
        down.seek(k)
        assert ImageChops.difference(up.convert("RGB"), down.convert("RGB")).getbbox() is None


def test_the_gif_palette_keeps_the_colours_it_was_chosen_from():
    """Colours of the frame the palette comes from come back exactly (the white
    background stays white); a colour it did not see goes to its nearest entry."""
    from ric_bringup.analysis.animation import Palette

    rng = np.random.default_rng(3)
    colours = np.vstack([[255, 255, 255], [31, 119, 180], rng.integers(0, 256, (40, 3))])
    rgb = colours[rng.integers(0, len(colours), (60, 80))].astype(np.uint8)
    palette = Palette(rgb)
    np.testing.assert_array_equal(np.asarray(palette.image(rgb).convert("RGB")), rgb)
    near_white = np.full((2, 2, 3), 250, dtype=np.uint8)
    out = np.asarray(palette.image(near_white).convert("RGB")).astype(int)
    d = ((colours[None, :, :] - 250) ** 2).sum(axis=2).min()
    assert ((out[0, 0] - 250) ** 2).sum() == d
