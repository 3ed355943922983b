"""What a run's figures cost: the PNGs and ``arm.gif`` of a 5 s ``iiwa_circle`` run (7
joints, an arm in space: two views per frame) and of the paper's 3 s crank run, drawn
from their recordings as ``ric plot`` draws them: as a process of its own (what a user
waits for, interpreter and imports included) and in this process, stage by stage."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = (("iiwa_circle", 5.0), ("paper", 3.0))  # (scenario, simulated seconds)


def bench_figures(rounds: int = 1, progress=print) -> list[dict]:
    """For each run of :data:`RUNS` (made in-process first, not timed): the wall time [s]
    and CPU time [s] of ``ric plot`` on its folder (medians of ``rounds``), and in this
    process: the whole :func:`plots.plot_run` (first, cold), then, warm, reading the
    recording (:func:`plots.load_run`) and the animation alone (:func:`animation.animate`);
    the GIF's frames."""
    import numpy as np
    from PIL import Image

    from ric_bringup.analysis.animation import animate
    from ric_bringup.analysis.plots import _animated, _with_chain, load_run, plot_run
    from ric_bringup.analysis.run_metrics import run

    rows = []
    ric = str(Path(sys.executable).parent / "ric")
    with tempfile.TemporaryDirectory(prefix="ric-bench-figures-") as tmp:
        for scenario, duration in RUNS:
            folder = Path(tmp) / scenario
            progress(f"{duration:g} s {scenario} run, in-process (not timed) ...")
            run(scenario=scenario, duration=duration, out=folder, transport="inproc")
            walls, cpus = [], []
            for _ in range(rounds):
                c0 = _children_cpu_s()
                t0 = time.monotonic()
                p = subprocess.run([ric, "plot", str(folder)], capture_output=True, text=True)
                walls.append(time.monotonic() - t0)
                cpus.append(_children_cpu_s() - c0)  # what other work on the machine moves less
                if p.returncode != 0:
                    raise RuntimeError(f"ric plot failed ({p.returncode}): {p.stderr.strip()}")
            # in this process: the whole, cold as in ric plot (its imports, the 3-D
            # toolkit, the fonts), then its two big stages again, warm
            (Path(tmp) / f"{scenario}-figures").mkdir()
            t0 = time.monotonic()
            figures = plot_run(Path(tmp) / f"{scenario}-figures", recording=folder)
            t_all = time.monotonic() - t0
            t0 = time.monotonic()
            loaded = load_run(folder)
            t_load = time.monotonic() - t0
            drawn = _animated(loaded, 2) if loaded["task"] == "polar" else _with_chain(loaded)
            t0 = time.monotonic()
            gif = animate({loaded["mode"]: drawn}, Path(tmp) / f"{scenario}.gif")
            t_gif = time.monotonic() - t0
            rows.append(
                {
                    "scenario": scenario,
                    "duration_s": duration,
                    "mode": loaded["mode"],
                    "joints": len(loaded["joint_names"]),
                    "ric_plot_wall_s": float(np.median(walls)),
                    "ric_plot_rounds_s": walls,
                    "ric_plot_cpu_s": float(np.median(cpus)),
                    "load_run_s": t_load,
                    "animation_s": t_gif,
                    "plot_run_s": t_all,
                    "gif_frames": Image.open(gif).n_frames,
                    "figures": [f.name for f in figures],
                }
            )
            progress(f"  ric plot: {np.median(walls):.2f} s")
    return rows


def _children_cpu_s() -> float:
    """CPU seconds (user + system) of this process's waited-for children so far."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def print_figures(rows: list[dict]) -> None:
    """The figures of :func:`bench_figures`, a line each run."""
    for r in rows:
        print(
            f"{r['duration_s']:g} s {r['scenario']} run ({r['mode']}, {r['joints']} joints): "
            f"ric plot {r['ric_plot_wall_s']:5.2f} s wall, {r['ric_plot_cpu_s']:.2f} s CPU "
            f"({len(r['figures']) - 1} PNGs and "
            f"arm.gif of {r['gif_frames']} frames); in this process plot_run "
            f"{r['plot_run_s']:.2f} s, of which (warm) reading the recording "
            f"{r['load_run_s']:.2f} s, arm.gif {r['animation_s']:.2f} s"
        )
