"""`ric bench loop | world | recording`: the lockstep loop over ROS 2 against a plain rclpy
ping-pong ceiling (and a 7-DOF scenario's loop, over ROS and in-process), the pybullet
world alone, and the recorder's cost."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from ric_bringup.paths import PLANAR_URDF
from ric_bringup.record.bag import bag_file

from .results import _proc_stats


def bench_world(n: int = 3000) -> list[dict]:
    """pybullet steps per wall-clock second of the crank world alone (no ROS)."""
    from ric_sim.world import CrankWorld, WorldConfig

    rows = []
    for name, cfg in (
        ("arm + crank (closed chain)", WorldConfig(str(PLANAR_URDF))),
        ("arm alone", WorldConfig(str(PLANAR_URDF), with_crank=False)),
    ):
        world = CrankWorld(cfg)
        tau = np.array([1.0, -0.5, 0.2, 0.1])
        for _ in range(200):
            world.step(tau)
        t0 = time.perf_counter()
        for _ in range(n):
            world.step(tau)
        rows.append({"case": name, "steps_per_s": n / (time.perf_counter() - t0)})
        world.close()
    return rows


def bench_pingpong(
    n: int = 3000, clock_every: int = 10, rt_priority: int = 0, cpus: tuple[int, int] = (-1, -1)
) -> float:
    """Round trips per second of the plain rclpy ping-pong (two processes); ``cpus``: the
    CPU of pong (the controller's side) and of ping (the simulator's), -1: any."""
    import subprocess
    import sys

    from ric_bringup.running.rosenv import reserve_domain, ros_environment
    from ric_bringup.running.shm import remove_stale_fastdds_files

    res = reserve_domain()
    env = ros_environment(res.domain_id)
    import tempfile

    log = tempfile.TemporaryFile()
    pong = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ric_lab.bench.pingpong",
            "pong",
            str(rt_priority),
            str(cpus[0]),
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "ric_lab.bench.pingpong",
                "ping",
                str(n),
                str(clock_every),
                str(rt_priority),
                str(cpus[1]),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        if out.returncode != 0:
            log.seek(0)
            raise RuntimeError(
                f"ping-pong failed: {out.stderr}\npong: {log.read().decode(errors='replace')}"
            )
        return float(out.stdout.strip().splitlines()[-1])
    finally:
        pong.send_signal(2)
        pong.wait(timeout=10)
        log.close()
        res.release()
        remove_stale_fastdds_files()


def _light_run(cfg: dict, duration: float, low_latency: bool, timing: bool = False) -> dict:
    """Both nodes for ``duration`` simulated seconds, watched through /diagnostics only
    (no recorder, so the two node processes have the machine to themselves); the
    simulator's last diagnostics and the processes' CPU and memory. ``timing``: also the
    simulator's ``timing_log`` (``timing``: arrays of :meth:`SimNode.timing`, or None if
    the simulator did not write it)."""
    import tempfile

    import ric_msgs_py as contract
    from ric_bringup.running.orchestrator import RunError, System, _set

    _set(cfg, "ric_sim", "stop_at_s", float(duration))
    sim_key = f"{contract.SIM_NODE}: loop"
    with tempfile.TemporaryDirectory(prefix="ric-bench-") as d:
        log = Path(d) / "sim_timing.npz"
        if timing:
            _set(cfg, "ric_sim", "timing_log", str(log))
        with System(
            cfg, d, keep=False, monitor_topics=(contract.DIAGNOSTICS,), low_latency=low_latency
        ) as system:
            mon = system.monitor
            nodes = (contract.SIM_NODE, contract.CONTROLLER_NODE)
            # CPU of the run itself, without the start-up (imports, model loading)
            cpu0 = {n: _proc_stats(system.pid(n))["cpu_s"] for n in nodes}
            wall0 = time.monotonic()
            end = time.monotonic() + 30.0 + 5.0 * duration
            while not mon.diagnostics.get(sim_key, {}).get("run_wall_s"):
                system.check()
                mon.spin(0.05)
                if time.monotonic() > end:
                    raise RunError("the simulator did not report the end of the run")
            stats = {n: _proc_stats(system.pid(n)) for n in nodes}
            watched = time.monotonic() - wall0
            for n in nodes:
                stats[n]["cpu_percent"] = 100.0 * (stats[n]["cpu_s"] - cpu0[n]) / watched
            mon.collect_final_diagnostics(timeout=2.5)
            held = system.low_latency_held
        # written by the simulator as it stopped, when the System stopped it
        timings = dict(np.load(log)) if timing and log.exists() else None
    sim = dict(mon.diagnostics[sim_key])
    ctl = dict(mon.diagnostics.get(f"{contract.CONTROLLER_NODE}: loop", {}))
    return {
        "sim": sim,
        "controller": ctl,
        "stats": stats,
        "low_latency_idle": held,
        "steps": int(sim["run_steps"]),
        "wall_s": float(sim["run_wall_s"]),
        "timing": timings,
    }


def _schedule_params(rt_priority: int, pin: bool) -> dict:
    """The nodes' ``rt_priority`` and, with ``pin``, a CPU of their own (``cpu``)."""
    from ric_bringup.running.orchestrator import node_cpus

    return {"/**": {"rt_priority": rt_priority}, **(node_cpus() if pin else {})}


def _cpu_of(schedule: dict, node: str) -> int:
    """The CPU :func:`_schedule_params` gives ``node`` (-1: any)."""
    return schedule.get(node, {}).get("cpu", -1)


def _ros_round(cfg: dict, duration: float, low_latency: bool, held: list) -> float:
    """Control steps per wall second of one lockstep run of ``cfg`` over ROS
    (:func:`_light_run`); onto ``held``, whether the CPUs were kept out of deep idle."""
    r = _light_run(cfg, duration, low_latency)
    held.append(r["low_latency_idle"])
    return r["steps"] / r["wall_s"]


# The 7-DOF loop of ``ric bench loop``: the scenario, its mode (the one that tracks: the
# steps cost the same, but an arm that diverges into its limits is no loop to time) and
# the simulated seconds per round.
SCENARIO_LOOP = ("iiwa_circle", "consistent", 2.0)
SCENARIO_LOOP_TARGET = 2000.0  # control steps per second (issue 16)


def _inproc_loop(scenario: str, mode: str, duration: float, rt_priority: int, cpu: int) -> float:
    """Control steps per wall second of one in-process run's loop, in this process (a
    worker of its own) at the nodes' schedule: SCHED_FIFO ``rt_priority`` (0: none), on
    CPU ``cpu`` (-1: any)."""
    import logging
    import tempfile

    from ric_bringup.analysis.run_metrics import run
    from ric_msgs_py.process import apply_schedule

    apply_schedule(logging.getLogger("ric_bench"), rt_priority, cpu)
    with tempfile.TemporaryDirectory(prefix="ric-bench-") as d:
        m = run(scenario=scenario, mode=mode, duration=duration, out=d, transport="inproc")
    return m["steps"] / m["wall_time_s"]


def bench_scenario_loop(
    scenario: str = SCENARIO_LOOP[0],
    mode: str = SCENARIO_LOOP[1],
    duration: float = SCENARIO_LOOP[2],
    rounds: int = 3,
    low_latency: bool = True,
    rt_priority: int = 50,
    pin: bool = True,
    progress=None,
) -> dict:
    """A scenario's lockstep loop in control steps per wall second, the median of
    ``rounds`` interleaved rounds of each: over ROS (the two node processes, watched
    through /diagnostics only, as :func:`bench_loop`'s crank: ``rt_priority``, ``pin``)
    and in-process (``ric run --transport inproc``'s loop: both cores and the recording;
    its start-up and the metrics are not timed), in a worker process at the controller
    node's schedule (the same SCHED_FIFO priority and CPU), so that both loops compete
    alike with whatever else runs on the machine."""
    import multiprocessing

    import ric_msgs_py as contract
    from ric_bringup.running.lowlatency import LowLatencyIdle
    from ric_bringup.running.orchestrator import prepare_config

    ros, inproc, held = [], [], []
    schedule = _schedule_params(rt_priority, pin)
    cpu = _cpu_of(schedule, contract.CONTROLLER_NODE)
    spawn = multiprocessing.get_context("spawn")  # a fresh interpreter: no ROS state
    for k in range(rounds):
        cfg = prepare_config(mode=mode, lockstep=True, params=schedule, scenario=scenario)
        ros.append(_ros_round(cfg, duration, low_latency, held))
        with LowLatencyIdle(low_latency) as hold, spawn.Pool(1) as worker:
            inproc.append(worker.apply(_inproc_loop, (scenario, mode, duration, rt_priority, cpu)))
            held.append(hold.active)
        if progress is not None:
            progress(
                f"round {k + 1} of {rounds}: {scenario} loop over ROS {ros[-1]:.0f}, "
                f"in-process {inproc[-1]:.0f} steps/s"
            )
    return {
        "scenario": scenario,
        "mode": mode,
        "duration_s": duration,
        "ros_steps_per_s": float(np.median(ros)),
        "rounds_ros_steps_per_s": ros,
        "inproc_steps_per_s": float(np.median(inproc)),
        "rounds_inproc_steps_per_s": inproc,
        "target_steps_per_s": SCENARIO_LOOP_TARGET,
        "low_latency_idle": all(held),
        "rt_priority": rt_priority,
        "inproc_cpu": cpu,
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }


def print_scenario_loop(r: dict) -> None:
    """The lines of :func:`bench_scenario_loop`'s figures, each against the target."""
    rounds = lambda k: ", ".join(f"{v:.0f}" for v in r[k])  # noqa: E731
    target = r["target_steps_per_s"]
    for how, key in (("over ROS", "ros"), ("in-process", "inproc")):
        v = r[f"{key}_steps_per_s"]
        print(
            f"{r['scenario']} loop (lockstep, {r['mode']}), {how + ':':<11} {v:8.0f} "
            f"control steps/s (rounds: {rounds(f'rounds_{key}_steps_per_s')}); "
            f"target {target:.0f}: {'met' if v >= target else 'missed'}"
        )
    print(
        "load average at the end (1, 5, 15 min): "
        + ", ".join(f"{v:.2f}" for v in r["load_average"])
    )


def bench_loop(
    duration: float = 5.0,
    rounds: int = 3,
    low_latency: bool = True,
    rt_priority: int = 50,
    pin: bool = True,
    progress=None,
) -> dict:
    """Lockstep crank run (control steps per wall second, ric) and, interleaved with it
    in the same invocation, the ping-pong ceiling; the median of ``rounds`` of each.
    ``rt_priority``: SCHED_FIFO priority of the nodes (0: none); ``pin``: each node on a
    CPU of its own. The ping-pong runs on the same CPUs, both at that priority and on the
    normal scheduler, and the ceiling is the faster of the two. ``progress(text)``, if
    given, is told each round's figures. Then the 7-DOF loop (``scenario_loop``:
    :func:`bench_scenario_loop` of :data:`SCENARIO_LOOP`, as many rounds)."""
    import ric_msgs_py as contract
    from ric_bringup.running.lowlatency import LowLatencyIdle
    from ric_bringup.running.orchestrator import prepare_config

    loops, held = [], []
    ceilings: dict[int, list] = {rt_priority: [], 0: []}
    schedule = _schedule_params(rt_priority, pin)
    cpus = (_cpu_of(schedule, contract.CONTROLLER_NODE), _cpu_of(schedule, contract.SIM_NODE))
    for k in range(rounds):
        cfg = prepare_config(mode="ric", lockstep=True, params=schedule)
        loops.append(_ros_round(cfg, duration, low_latency, held))
        with LowLatencyIdle(low_latency) as hold:
            for prio in ceilings:
                ceilings[prio].append(bench_pingpong(rt_priority=prio, cpus=cpus))
            held.append(hold.active)
        if progress is not None:
            progress(
                f"round {k + 1} of {rounds}: loop {loops[-1]:.0f} steps/s, ping-pong "
                + ", ".join(f"{v[-1]:.0f}" for v in ceilings.values())
                + " round trips/s"
            )
    steps_per_s = float(np.median(loops))
    medians = {prio: float(np.median(v)) for prio, v in ceilings.items()}
    ceiling = max(medians.values())
    scenario = bench_scenario_loop(
        rounds=rounds, low_latency=low_latency, rt_priority=rt_priority, pin=pin, progress=progress
    )
    return {
        "scenario_loop": scenario,
        "steps_per_s": steps_per_s,
        "pingpong_per_s": ceiling,
        "ratio": steps_per_s / ceiling,
        "rounds_steps_per_s": loops,
        "pingpong_by_rt_priority": {
            str(k): {"median": medians[k], "rounds": v} for k, v in ceilings.items()
        },
        "duration_s": duration,
        "low_latency_idle": all(held),
        "rt_priority": rt_priority,
        "cpus": {contract.CONTROLLER_NODE: cpus[0], contract.SIM_NODE: cpus[1]},
    }


def bench_recording(rounds: int = 4, duration: float = 3.0) -> dict:
    """Wall time of the lockstep crank loop with and without the MCAP recorder (the
    monitor subscribes in both), interleaved rounds; and the size of a recording."""
    import tempfile

    from ric_bringup.running.orchestrator import System, _set, prepare_config

    walls: dict = {"with": [], "without": []}
    size = 0
    for _ in range(rounds):
        for key in ("with", "without"):
            cfg = prepare_config(mode="ric")
            _set(cfg, "ric_sim", "stop_at_s", duration)
            with tempfile.TemporaryDirectory(prefix="ric-bench-") as d:
                record = {"duration_s": duration} if key == "with" else None
                with System(cfg, d, record=record, keep=False) as system:
                    t0 = time.monotonic()
                    while system.monitor.update_sim_time() < duration:
                        system.monitor.spin(0.02)
                    walls[key].append(time.monotonic() - t0)
                if key == "with":
                    size = bag_file(Path(d)).stat().st_size
    med = {k: float(np.median(v)) for k, v in walls.items()}
    return {
        "wall_s": walls,
        "median_with_s": med["with"],
        "median_without_s": med["without"],
        "overhead_percent": 100.0 * (med["with"] / med["without"] - 1.0),
        "recording_mb": size / 1e6,
        "duration_s": duration,
    }
