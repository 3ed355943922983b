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
        [RIC, "bench", "study", "--runs", "2", "--duration", "0.3", "--rounds", "2"],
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
        # the runner's step against its floor, for both scenarios, and the 10x target's line
        rf"step, paper: runner/floor x{number} CPU time \(target <= 2: (NOT )?met\), "
        rf"x{number} wall",
        rf"step, iiwa_circle: runner/floor x{number} CPU time",
        rf"runs/s, 0\.3 s paper run: in-process \(warm, record: metrics\) {number}, ric run "
        rf"{number}: x{number} \(target >= 10: (NOT )?met; medians of 2 interleaved rounds, "
        rf"per round x{number} x{number}; load average",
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
    assert len(r["inproc_metrics_walls_s"]) == len(r["ros_process_walls_s"]) == 2
    assert set(r["steps"]) == {"paper", "iiwa_circle"}
    for s in r["steps"].values():
        assert len(s["runner_cpu_us"]) == len(s["floor_cpu_us"]) == 2
