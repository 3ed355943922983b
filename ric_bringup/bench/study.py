"""What a study's run costs: the paper's run in-process (``ric run --transport inproc``)
against the same run over ROS, as ``ric sweep`` pays for it today (a ``ric run``
process: interpreter start-up, two node processes, DDS discovery, the run)."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

DURATION_S = 3.0  # the paper's run: a 2 s turn and 1 s to settle


def bench_study(progress=print) -> dict:
    """Wall time [s] of a 3 s paper run: in-process in a fresh worker (``cold``: the
    first run in this process pays for the imports, the model and the world) and in a
    warm one (the next run), and as a ``ric run`` process over ROS; the in-process steps
    per second (its loop: both cores and the recording); runs per second of each."""
    from ..orchestrator import run

    r: dict = {"duration_s": DURATION_S}
    with tempfile.TemporaryDirectory(prefix="ric-bench-study-") as tmp:
        tmp = Path(tmp)
        for name in ("cold", "warm"):
            progress(f"in-process run ({name}) ...")
            t0 = time.monotonic()
            m = run(out=tmp / f"inproc-{name}", duration=DURATION_S, transport="inproc")
            r[f"inproc_{name}_wall_s"] = time.monotonic() - t0
            r[f"inproc_{name}_loop_s"] = m["wall_time_s"]
        r["inproc_steps"] = m["steps"]
        r["inproc_steps_per_s"] = m["steps"] / m["wall_time_s"]
        r["inproc_realtime_factor"] = m["realtime_factor"]
        progress("ric run over ROS (a process, as ric sweep starts one per run) ...")
        ric = str(Path(sys.executable).parent / "ric")
        t0 = time.monotonic()
        p = subprocess.run([ric, "run", "--no-plot", "--duration", str(DURATION_S), "--out",
                            str(tmp / "ros")], capture_output=True, text=True)
        r["ros_process_wall_s"] = time.monotonic() - t0
        if p.returncode != 0:
            raise RuntimeError(f"ric run failed ({p.returncode}): {p.stderr.strip()}")
        import json

        ros = json.loads((tmp / "ros" / "metrics.json").read_text())
        r["ros_loop_wall_s"] = ros["wall_time_s"]
        r["ros_startup_s"] = ros["startup_s"]
        r["ros_steps_per_s"] = ros["steps"] / ros["wall_time_s"]
        r["same_metrics"] = all(ros[k] == m[k] for k in ("crank_tracking_max_deg",
                                                          "joint_excursion_deg", "steps"))
    r["inproc_warm_runs_per_s"] = 1.0 / r["inproc_warm_wall_s"]
    r["ros_runs_per_s"] = 1.0 / r["ros_process_wall_s"]
    r["speedup"] = r["ros_process_wall_s"] / r["inproc_warm_wall_s"]
    return r
