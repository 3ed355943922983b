"""What a study's run costs: the paper's run in-process (``ric run --transport inproc``)
against the same run over ROS (a ``ric run`` process: interpreter start-up, two node
processes, DDS discovery, the run), and batches of in-process runs on the study's
engines — this machine's worker processes, and a local Ray of 1 and of 2 workers — as
runs per second, from which a cluster's figure follows on paper."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .steps import bench_steps, interleaved, step_lines

DURATION_S = 3.0  # the paper's run: a 2 s turn and 1 s to settle
RUNS = 8  # runs per batch on each engine
ROUNDS = 3  # interleaved rounds of the step's measurement and of the run against ric run
SPEEDUP_TARGET = 10.0  # a warm in-process run against ric run, in runs per second


def _engine_rates(engine, runs: int, duration: float, out: Path, progress) -> dict:
    """Runs per second of ``engine`` on batches of ``runs`` in-process paper runs: the
    first batch on fresh workers (``cold``: each pays its imports, model and world), the
    second on the same workers (``warm``); and the engine's start-up [s]."""
    from ric_bringup.studies.runners import inproc_runner

    spec = {"config": None, "duration": duration}
    r: dict = {"workers": engine.jobs}
    t0 = time.monotonic()
    with engine:
        r["start_s"] = time.monotonic() - t0
        for batch in ("cold", "warm"):
            rows = [
                {"run_id": f"{engine.name}{engine.jobs}-{batch}-{k}", "seed": 0, "inputs": {}}
                for k in range(runs)
            ]
            t0 = time.monotonic()
            results = list(engine.map(inproc_runner, rows, spec, str(out)))
            wall = time.monotonic() - t0
            failed = [x["error"] for x in results if x["error"]]
            if failed:
                raise RuntimeError(f"{engine.name}: {len(failed)} runs failed: {failed[0]}")
            r[f"{batch}_wall_s"] = wall
            r[f"{batch}_runs_per_s"] = runs / wall
            progress(
                f"  {engine.name}, {engine.jobs} worker(s), {batch}: {runs} runs in {wall:.1f} s"
            )
    return r


def bench_study(
    duration: float = DURATION_S, runs: int = RUNS, progress=print, rounds: int = ROUNDS
) -> dict:
    """Wall time [s] of a paper run of ``duration`` simulated seconds: in-process in a
    fresh worker (``cold``: the first run in this process pays for the imports, the model
    and the world) and in a warm one (the next run), and as a ``ric run`` process over
    ROS; the in-process runner's step against its floor (:func:`.steps.bench_steps`,
    the paper and iiwa_circle); the in-process steps per second (its loop: both cores and
    the recording); runs per second of a warm ``record: metrics`` run and of ``ric run``,
    ``rounds`` of each in turns, and their ratio (``speedup``, of the medians); and runs
    per second of batches of ``runs`` such runs on the local
    engine (one worker per core) and on a local Ray of 1 and of 2 workers."""
    from ric_bringup.analysis.run_metrics import run
    from ric_bringup.studies.engines import LocalEngine, RayEngine

    r: dict = {"duration_s": duration, "runs_per_batch": runs, "rounds": rounds}
    with tempfile.TemporaryDirectory(prefix="ric-bench-study-") as tmp:
        tmp = Path(tmp)
        for name in ("cold", "warm"):
            progress(f"in-process run ({name}) ...")
            t0 = time.monotonic()
            m = run(out=tmp / f"inproc-{name}", duration=duration, transport="inproc")
            r[f"inproc_{name}_wall_s"] = time.monotonic() - t0
            r[f"inproc_{name}_loop_s"] = m["wall_time_s"]
        progress("the in-process runner's control step against its floor ...")
        r["steps"] = bench_steps(duration=duration, rounds=rounds, progress=progress)
        # a study's run (record: metrics, its default), no bag, the metrics from the values
        # the run held, against a ric run process over ROS: in turns, ``rounds`` of each
        # (the machine is shared: their ratio, side by side, is the figure)
        ric = str(Path(sys.executable).parent / "ric")
        ros_runs: list = []
        inproc_runs: list = []

        def inproc_run():
            k = len(inproc_runs)
            t0 = time.monotonic()
            mm = run(
                out=tmp / f"inproc-metrics-{k}",
                duration=duration,
                transport="inproc",
                keep="metrics",
            )
            inproc_runs.append(mm)
            return time.monotonic() - t0

        def ros_run():
            k = len(ros_runs)
            t0 = time.monotonic()
            p = subprocess.run(
                [
                    ric,
                    "run",
                    "--no-plot",
                    # like for like: the in-process run beside it computes no margin either
                    "--no-margin",
                    "--duration",
                    str(duration),
                    "--out",
                    str(tmp / f"ros-{k}"),
                ],
                capture_output=True,
                text=True,
            )
            wall = time.monotonic() - t0
            if p.returncode != 0:
                raise RuntimeError(f"ric run failed ({p.returncode}): {p.stderr.strip()}")
            ros_runs.append(json.loads((tmp / f"ros-{k}" / "metrics.json").read_text()))
            return wall

        progress(
            f"in-process runs (warm, record: metrics) and ric run over ROS (a process per run, "
            f"as ric sweep started them), in turns, {rounds} of each ..."
        )
        turns = interleaved(inproc_run, ros_run, rounds)
        r["load_average"] = [round(v, 2) for v in os.getloadavg()]
        r["inproc_metrics_walls_s"] = turns["a"]
        r["ros_process_walls_s"] = turns["b"]
        r["inproc_metrics_wall_s"] = turns["a_median"]
        r["ros_process_wall_s"] = turns["b_median"]
        r["speedup_per_round"] = [1.0 / x for x in turns["pair_ratios"]]
        mm, ros = inproc_runs[0], ros_runs[0]
        r["inproc_metrics_loop_s"] = statistics.median(x["wall_time_s"] for x in inproc_runs)
        r["inproc_steps"] = m["steps"]
        r["inproc_steps_per_s"] = m["steps"] / m["wall_time_s"]
        r["inproc_realtime_factor"] = m["realtime_factor"]
        r["ros_loop_wall_s"] = statistics.median(x["wall_time_s"] for x in ros_runs)
        r["ros_startup_s"] = statistics.median(x["startup_s"] for x in ros_runs)
        r["ros_steps_per_s"] = ros["steps"] / r["ros_loop_wall_s"]
        r["same_metrics"] = all(
            ros[k] == m[k] == mm[k]
            for k in ("crank_tracking_max_deg", "joint_excursion_deg", "steps")
        )
        r["engines"] = {}
        for key, engine in (
            ("local", LocalEngine()),
            ("ray_1", RayEngine(jobs=1)),
            ("ray_2", RayEngine(jobs=2)),
        ):
            progress(
                f"engine {engine.name}, {engine.jobs} worker(s): 2 batches of {runs} "
                "in-process runs ..."
            )
            r["engines"][key] = _engine_rates(engine, runs, duration, tmp / key, progress)
    r["inproc_warm_runs_per_s"] = 1.0 / r["inproc_warm_wall_s"]
    r["ros_runs_per_s"] = 1.0 / r["ros_process_wall_s"]
    r["inproc_metrics_runs_per_s"] = 1.0 / r["inproc_metrics_wall_s"]
    r["speedup_bag"] = r["ros_process_wall_s"] / r["inproc_warm_wall_s"]
    r["speedup"] = r["ros_process_wall_s"] / r["inproc_metrics_wall_s"]
    one = r["engines"]["ray_1"]["warm_runs_per_s"]
    r["ray_per_worker_runs_per_s"] = one
    r["ray_2_scaling"] = r["engines"]["ray_2"]["warm_runs_per_s"] / one
    return r


def print_study(r: dict) -> None:
    """The figures of :func:`bench_study`, a line each."""
    d = r["duration_s"]
    for line in step_lines(r["steps"]):
        print(line)
    print(
        f"in-process: {r['inproc_steps_per_s']:8.0f} control steps/s (both cores and "
        f"the recording; x{r['inproc_realtime_factor']:.1f} real time)"
    )
    print(f"{d:g} s paper run, in-process, fresh worker: {r['inproc_cold_wall_s']:6.2f} s wall")
    print(
        f"{d:g} s paper run, in-process, warm worker:  {r['inproc_warm_wall_s']:6.2f} s wall "
        f"({r['inproc_warm_runs_per_s']:.2f} runs/s; the loop {r['inproc_warm_loop_s']:.2f}"
        " s, the rest set-up and the metrics from the recording)"
    )
    print(
        f"{d:g} s paper run, in-process, warm, record: metrics: "
        f"{r['inproc_metrics_wall_s']:6.2f} s wall ({r['inproc_metrics_runs_per_s']:.2f} "
        f"runs/s; the loop {r['inproc_metrics_loop_s']:.2f} s; no bag, the metrics from memory)"
    )
    print(
        f"{d:g} s paper run, ric run over ROS:         {r['ros_process_wall_s']:6.2f} s wall "
        f"({r['ros_runs_per_s']:.2f} runs/s; start-up {r['ros_startup_s']:.2f} s, loop "
        f"{r['ros_loop_wall_s']:.2f} s at {r['ros_steps_per_s']:.0f} steps/s)"
    )
    met = "met" if r["speedup"] >= SPEEDUP_TARGET else "NOT met"
    print(
        f"runs/s, {d:g} s paper run: in-process (warm, record: metrics) "
        f"{r['inproc_metrics_runs_per_s']:.2f}, ric run {r['ros_runs_per_s']:.2f}: "
        f"x{r['speedup']:.1f} (target >= {SPEEDUP_TARGET:g}: {met}; medians of "
        f"{r['rounds']} interleaved rounds, per round "
        + " ".join(f"x{x:.1f}" for x in r["speedup_per_round"])
        + f"; load average {' '.join(f'{v:g}' for v in r['load_average'])})"
    )
    print(
        f"in-process (warm) with its bag against ric run: x{r['speedup_bag']:.1f} the runs "
        f"per second; same metrics: {'yes' if r['same_metrics'] else 'NO'}"
    )
    for key, label in (("local", "local engine"), ("ray_1", "Ray"), ("ray_2", "Ray")):
        e = r["engines"][key]
        print(
            f"{label}, {e['workers']} worker(s): {e['warm_runs_per_s']:6.2f} runs/s warm, "
            f"{e['cold_runs_per_s']:6.2f} runs/s on fresh workers (batches of "
            f"{r['runs_per_batch']} {d:g} s runs; start-up {e['start_s']:.1f} s)"
        )
    print(
        f"on paper, a cluster of N workers like these: about "
        f"{r['ray_per_worker_runs_per_s']:.2f} x N runs/s (Ray 1 worker, warm); 2 workers "
        f"here gave x{r['ray_2_scaling']:.2f} of 1"
    )
