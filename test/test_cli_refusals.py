"""Inputs of `ric run`, `ric compare`, `ric metrics` and `ric plot` that cannot make a run
or a result are refused at once: exit 2 with the reason, nothing started or written."""

import subprocess

import pytest
from procs import RIC

from ric_bringup import run


@pytest.mark.parametrize(
    "args, why",
    [
        (["run", "--scenario", "nosuch"], "no scenario 'nosuch'; scenarios: paper"),
        (["run", "--config", "nosuch.yaml"], "--config nosuch.yaml: [Errno 2]"),
        (["run", "--duration", "-3"], "--duration -3.0: simulated seconds, a finite number"),
        (["run", "--duration", "nan"], "--duration nan: simulated seconds"),
        (["compare", "--scenario", "nosuch"], "no scenario 'nosuch'"),
        (["compare", "--duration", "inf"], "--duration inf: simulated seconds"),
        (["run", "--config", "bad_health.yaml"], "ric_run.health: unknown health limits"),
        (["compare", "--config", "bad_section.yaml"], "ric_run: unknown parameter(s) duration"),
        (["run", "--config", "bad_map.yaml"], "'weight': the map by joint name names joint9"),
        (["compare", "--config", "short_map.yaml"], "'weight': the map by joint name has no"),
        (["metrics", "nosuch"], "No such file or directory: 'nosuch'"),
        (["plot", "nosuch"], "No such file or directory: 'nosuch'"),
    ],
)
def test_inputs_that_cannot_make_a_run_are_refused_before_anything_starts(tmp_path, args, why):
    """Exit 2 with the reason, no traceback, no folder written and no node started (the
    simulator used to start and die on a negative duration; an unknown scenario made
    ric compare start three runs that each failed)."""
    (tmp_path / "bad_health.yaml").write_text(
        "ric_run:\n  ros__parameters:\n    health:\n      max_missed_deadlines: 0.1\n"
    )
    (tmp_path / "bad_section.yaml").write_text("ric_run:\n  ros__parameters:\n    duration: 3.0\n")
    weights = "ric_controller:\n  ros__parameters:\n    weight: {joint1: 50.0, joint2: 1.0, "
    (tmp_path / "bad_map.yaml").write_text(weights + "joint3: 1.0, joint9: 50.0}\n")
    (tmp_path / "short_map.yaml").write_text(weights + "joint4: 50.0}\n")
    out = tmp_path / "out"
    extra = ["--out", str(out)] if args[0] in ("run", "compare") else []
    p = subprocess.run(
        [RIC, *args, *extra], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert f"ric {args[0]}: " in p.stderr and why in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists()


def test_the_python_api_refuses_a_duration_that_is_no_positive_number(tmp_path):
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="a finite number above 0"):
            run(duration=bad, out=tmp_path / "run", transport="inproc")
    assert not (tmp_path / "run").exists()
