"""A run's analysis and transforms go by its environment's kind, not its folder's name: a
second folder of kind ``wall`` (config/environments/wall_high, a box twice as high) gets
what a wall gets with no code — the contact metrics (from the run's values and from its
bag), the normal-force series of the figures and the ``wall`` frame of the run's /tf.

The runs are iiwa_wall's first 0.6 s in one process, before the probe reaches the face:
with no contact the box's size cannot enter the physics, so the two runs are the same run
bit for bit, and everything the wall gets the second folder must get identically.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ric_bringup.analysis.metrics import metrics_from_recording
from ric_bringup.analysis.plots import load_run
from ric_bringup.analysis.run_metrics import run
from ric_bringup.record.bag import typestore
from ric_bringup.record.live_tf import wall_pose
from ric_bringup.record.recording import read_recording
from ric_bringup.running.run_config import read
from ric_sim.environment import environment_kind, load_environment

SECOND_WALL = "wall_high"
DURATION_S = 0.6  # the probe's front is 30 mm from the face, the target sent at 0.5 s


def _run(tmp_path, environment: str) -> tuple[dict, object]:
    out = tmp_path / environment
    m = run(
        scenario="iiwa_wall",
        mode="consistent",
        out=out,
        transport="inproc",
        duration=DURATION_S,
        params={"ric_sim": {"environment": environment}},
    )
    return m, out


def _static_frames(out) -> dict[str, tuple[str, np.ndarray]]:
    """{child frame: (parent frame, x y z qx qy qz qw)} of the run's last /tf_static."""
    topics, _ = read_recording(out)
    store = typestore()
    msg = store.deserialize_cdr(topics["/tf_static"][1][-1][1], "tf2_msgs/msg/TFMessage")
    out_frames = {}
    for t in msg.transforms:
        tr, r = t.transform.translation, t.transform.rotation
        pose = np.array([tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w])
        out_frames[t.child_frame_id] = (t.header.frame_id, pose)
    return out_frames


def _same(a, b) -> bool:
    """Equal values, NaN equal to NaN (the contact's force before any touch)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("kinds")
    return {name: _run(tmp, name) for name in ("wall", SECOND_WALL)}


def test_the_second_wall_is_a_folder_of_kind_wall_of_its_own_size():
    env, wall = load_environment(SECOND_WALL), load_environment("wall")
    assert SECOND_WALL != "wall" and environment_kind(SECOND_WALL) == "wall"
    assert env.parameters["half_extents"] != wall.parameters["half_extents"]


def test_the_second_wall_gets_the_walls_contact_metrics(runs):
    (wall, _), (second, out) = runs["wall"], runs[SECOND_WALL]
    assert read(out).sim["environment"] == SECOND_WALL  # the run was the second folder's
    assert "contact" in wall and "contact" in second
    assert set(second["contact"]) == set(wall["contact"])
    assert all(_same(second["contact"][k], wall["contact"][k]) for k in wall["contact"])
    # the target's force at rest is the wall's rule, K_e along the normal times the depth
    assert math.isfinite(second["contact"]["expected_force_n"])
    assert second["position_error_max_mm"] == wall["position_error_max_mm"]
    # and from the bag, as `ric metrics` computes them
    from_bag = metrics_from_recording(out)["contact"]
    assert all(_same(from_bag[k], wall["contact"][k]) for k in wall["contact"])


def test_the_second_wall_gets_the_walls_normal_force_series(runs):
    (_, wall_out), (_, out) = runs["wall"], runs[SECOND_WALL]
    a, b = load_run(wall_out), load_run(out)
    assert "contact_n" in a and "contact_n" in b
    assert len(b["contact_t"]) > 0
    np.testing.assert_array_equal(b["contact_t"], a["contact_t"])
    np.testing.assert_array_equal(b["contact_n"], a["contact_n"])


def test_the_second_wall_gets_the_walls_frame_on_its_surface(runs):
    (_, wall_out), (_, out) = runs["wall"], runs[SECOND_WALL]
    frames, wall_frames = _static_frames(out), _static_frames(wall_out)
    assert "wall" in frames, sorted(frames)
    parent, pose = frames["wall"]
    assert parent == "world"
    sim = read(out).sim
    np.testing.assert_allclose(pose, wall_pose(sim["wall.point"], sim["wall.normal"]), atol=1e-12)
    np.testing.assert_array_equal(pose, wall_frames["wall"][1])
    assert set(frames) == set(wall_frames)
