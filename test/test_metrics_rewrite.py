"""`ric metrics RUN` writes the run's metrics.json anew from its recording: what the
recording gives is recomputed, and what only the run knew (its wall clock, health,
transport, start-up) is kept, not lost."""

from __future__ import annotations

import json
import math

import pytest

from ric_bringup.analysis.run_metrics import run
from ric_bringup.cli import main


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("rewrite") / "r"
    run(duration=0.3, out=out, transport="inproc", margin_postures=0)
    return out


def test_rewriting_a_runs_metrics_keeps_what_only_the_run_knew(run_folder, capsys):
    before = json.loads((run_folder / "metrics.json").read_text())
    assert math.isfinite(before["wall_time_s"]) and "healthy" in before
    assert main(["metrics", str(run_folder)]) == 0
    after = json.loads((run_folder / "metrics.json").read_text())
    assert set(after) >= set(before)
    for key in ("wall_time_s", "realtime_factor", "complete", "healthy", "health", "transport"):
        assert after[key] == before[key], key
    # what the recording gives is recomputed, and equal to the run's own figures
    for key in ("task_error", "radius_error_max_mm", "joint_excursion_deg"):
        assert after[key] == before[key], key


def test_metrics_written_elsewhere_take_nothing_from_the_run(run_folder, tmp_path):
    out = tmp_path / "m.json"
    assert main(["metrics", str(run_folder), "--out", str(out)]) == 0
    m = json.loads(out.read_text())
    assert math.isnan(m["wall_time_s"]) and "healthy" not in m
