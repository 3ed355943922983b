"""`ric bench study` on tiny settings: it runs every part (in-process and ROS runs, the
local engine, Ray with 1 and 2 workers) and prints each figure's line (no speed is
asserted: the figures are the benchmark's, on whatever machine runs it)."""

from __future__ import annotations

import json
import re
import subprocess

import pytest
from procs import RIC, ros_env


def test_bench_study_prints_runs_per_second_of_every_engine_and_the_steps_per_second(tmp_path):
    pytest.importorskip("ray")
    p = subprocess.run(
        [RIC, "bench", "study", "--runs", "2", "--duration", "0.3"],
        cwd=tmp_path,
        env=ros_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    number = r"[0-9]+(\.[0-9]+)?"
    for line in (
        rf"in-process: +{number} control steps/s",
        rf"0\.3 s paper run, in-process, warm worker: +{number} s wall",
        rf"0\.3 s paper run, ric run over ROS: +{number} s wall",
        r"same metrics: yes",
        rf"local engine, [0-9]+ worker\(s\): +{number} runs/s warm, +{number} runs/s on "
        "fresh workers",
        rf"Ray, 1 worker\(s\): +{number} runs/s warm",
        rf"Ray, 2 worker\(s\): +{number} runs/s warm",
        rf"a cluster of N workers like these: about {number} x N runs/s",
    ):
        assert re.search(line, p.stdout), (line, p.stdout)
    r = json.loads((tmp_path / "bench" / "results.json").read_text())["study"]["rows"]
    assert set(r["engines"]) == {"local", "ray_1", "ray_2"}
    assert [r["engines"][k]["workers"] for k in ("ray_1", "ray_2")] == [1, 2]
    assert r["runs_per_batch"] == 2 and r["duration_s"] == 0.3
