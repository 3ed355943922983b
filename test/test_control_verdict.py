"""The task-error part of the control verdict (ric_bringup/analysis/control_verdict.py): which
coordinates a task's error is judged on, against the guard's bounds."""

from __future__ import annotations

import math

from ric_bringup.analysis.control_verdict import control_line, task_error

BOUNDS = {"guard.max_position_error_m": 0.5, "guard.max_rotation_error_deg": 90.0}


def _metrics(task: str, pos_mm: float, rot_deg: float) -> dict:
    return {
        "task": task,
        "finite": True,
        "position_error_max_mm": pos_mm,
        "orientation_error_max_deg": rot_deg,
    }


def test_a_pose_task_diverges_on_its_orientation_beyond_the_bound():
    err = task_error(_metrics("pose", 48.0, 110.9), BOUNDS)
    assert err["diverged"]
    assert err["beyond"] == ["orientation error 110.9 deg, bound 90 deg"]


def test_a_position_task_leaves_the_orientation_free_and_judges_the_position_alone():
    # the orientation drifts as it may (180 deg) while the position stays within its bound
    err = task_error(_metrics("position", 463.0, 179.5), BOUNDS)
    assert not err["diverged"], err["beyond"]
    assert err["rotation_max_deg"] is None
    line = control_line({"task_error": err, "control_ok": True})
    assert line == "stable, task error max 463.000 mm (position), guard not tripped"
    # the position beyond its bound still diverges
    err = task_error(_metrics("position", 501.0, 0.0), BOUNDS)
    assert err["diverged"] and err["beyond"] == ["position error 501 mm, bound 500 mm"]


def test_a_non_finite_run_diverged_whatever_its_errors():
    m = _metrics("pose", math.nan, math.nan) | {"finite": False}
    err = task_error(m, BOUNDS)
    assert err["diverged"] and err["beyond"] == ["not finite"]
