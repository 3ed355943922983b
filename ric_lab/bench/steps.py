"""What the in-process runner's control step costs against its floor.

The floor of a step of ``ric run --transport inproc``
(:func:`ric_bringup.running.inproc.run_inproc`) is what no runner can leave out: the
controller core's step (the F/T reading paired, the filter, the trajectory, the law, the
limits, the guard: :meth:`ControllerCore.step`) and the simulator's physics step (the
command clamped, pybullet stepped, the state read: :meth:`SimCore.answer`).
:func:`run_floor` steps only these, on the same cores set up the same way, so it goes
through the same states as the runner, bit for bit; whatever the runner spends above it
(recording, bookkeeping, diagnostics) is its overhead.

The machine is shared, so times are not trusted alone: the runner and the floor are
measured in turns (A B A B ...) in one process, and the ratio of their medians is the figure.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from pathlib import Path

SCENARIOS = ("paper", "iiwa_circle")  # the scenarios the ratio is given for
DURATION_S = 3.0
ROUNDS = 5


def scenario_config(scenario: str | None, duration: float) -> dict:
    """The params file a ``ric run --transport inproc`` of ``scenario`` (None or
    ``paper``: the paper's crank) would run for ``duration`` simulated seconds."""
    from ric_bringup.running.orchestrator import _set, prepare_config

    cfg = prepare_config(None, None, True, None, None if scenario in (None, "paper") else scenario)
    _set(cfg, "ric_sim", "stop_at_s", float(duration))
    return cfg


def run_floor(cfg: dict, clock=time.perf_counter) -> dict:
    """Step the cores of the params file ``cfg`` (with ``stop_at_s``) as
    :func:`~ric_bringup.running.inproc.run_inproc` steps them, and nothing else: the scenario's
    target pose given at its time, the F/T output's reading, the controller's step and the
    simulator's step with its answer (or its fallback). Returns {"steps", "wall_s" (the
    loop, by ``clock``), "cpu_s" (its CPU time), "controller_s", "physics_s" (their
    shares, by ``clock``), "q" (the last state's joint positions (m,) [rad]), "tau" (the
    last command (m,) [Nm])}."""
    import ric_msgs_py as contract
    from ric_bringup.running.inproc import build
    from ric_bringup.running.scenarios import run_params, target_send_s
    from ric_sim.ft_output import ft_output

    target = run_params(cfg)
    sim, sim_p, ctl, _ = build(cfg)
    try:
        ft = ft_output(sim_p)
        frame = sim.world.wrench_frame
        stop_ns = round(sim_p["stop_at_s"] * 1e9)
        fallback = sim_p["fallback"]
        send_s = target_send_s(target)
        send_ns = round(send_s * 1e9) if send_s < math.inf else None
        ctl_s = phys_s = 0.0
        step = None
        started, cpu0 = clock(), time.process_time()
        while True:
            ns, s = sim.stamp_ns, sim.state
            if send_ns is not None and ns >= send_ns:
                ctl.target_pose(
                    contract.WORLD_FRAME,
                    tuple(target["target_pose.position"]),
                    tuple(target["target_pose.orientation"]),
                    stamp_ns=round(target["target_pose.at_s"] * 1e9),
                )
                send_ns = None
            t0 = clock()
            force, torque = ft.wrench(ns, s.force, s.torque)
            ctl.add_wrench(ns, frame, force, torque)
            step = ctl.step(ns, s.q, s.dq)
            t1 = clock()
            ctl_s += t1 - t0
            if stop_ns > 0 and ns >= stop_ns:
                break
            if step is None:
                sim.advance(sim.fallback(fallback))
            else:
                sim.answer(sim.clamp(step.tau))
            phys_s += clock() - t1
        wall, cpu = clock() - started, time.process_time() - cpu0
        return {
            "steps": sim.k,
            "wall_s": wall,
            "cpu_s": cpu,
            "controller_s": ctl_s,
            "physics_s": phys_s,
            "q": sim.state.q.copy(),
            "tau": None if step is None else step.tau.copy(),
        }
    finally:
        sim.world.close()


def run_runner(cfg: dict, keep: str = "metrics") -> dict:
    """One in-process run of ``cfg`` (with ``stop_at_s``) by the runner, recording
    ``keep``, in a scratch folder: {"steps", "wall_s", "cpu_s" (its loop, as the runner
    times it), "memory" (its :class:`~ric_bringup.running.inproc.MemoryRecording`)}."""
    from ric_bringup.running.inproc import run_inproc

    duration = cfg["ric_sim"]["ros__parameters"]["stop_at_s"]
    with tempfile.TemporaryDirectory(prefix="ric-bench-steps-") as tmp:
        r = run_inproc(cfg, float(duration), Path(tmp) / "run", {}, keep=keep)
    steps = int(r["diagnostics"]["ric_sim: loop"]["steps"])
    return {"steps": steps, "wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "memory": r["memory"]}


def interleaved(measure_a, measure_b, rounds: int) -> dict:
    """``measure_a`` and ``measure_b`` (callables returning seconds per step) called in
    turns, A B A B ..., ``rounds`` times each: {"a", "b" (the lists), "a_median",
    "b_median", "ratio" (of the medians), "pair_ratios" (a/b of each round)}."""
    if rounds < 1:
        raise ValueError(f"rounds must be at least 1, got {rounds!r}")
    a, b = [], []
    for _ in range(rounds):
        a.append(measure_a())
        b.append(measure_b())
    am, bm = statistics.median(a), statistics.median(b)
    return {
        "a": a,
        "b": b,
        "a_median": am,
        "b_median": bm,
        "ratio": am / bm if bm > 0 else math.inf,
        "pair_ratios": [x / y if y > 0 else math.inf for x, y in zip(a, b)],
    }


def steps_of(cfg: dict, rounds: int = ROUNDS) -> dict:
    """The runner's step (``record: metrics``, a study's default) and its floor
    (:func:`run_floor`) for the params file ``cfg`` (with ``stop_at_s``), per step [µs] of
    CPU time and of wall time, measured in turns, ``rounds`` of each after one of each not
    counted (imports, caches); the floor's controller and physics shares (wall medians
    [µs]); the ratios of the medians (``ratio``: of CPU time, the figure the machine's
    other work moves least)."""
    run_runner(cfg)  # warm: the first run in a process pays for the imports
    run_floor(cfg)
    walls: dict = {"runner": [], "floor": []}
    shares: dict = {"controller_s": [], "physics_s": []}

    def runner():
        r = run_runner(cfg)
        walls["runner"].append(r["wall_s"] / r["steps"])
        return r["cpu_s"] / r["steps"]

    def floor():
        r = run_floor(cfg)
        walls["floor"].append(r["wall_s"] / r["steps"])
        for k in shares:
            shares[k].append(r[k] / r["steps"])
        return r["cpu_s"] / r["steps"]

    r = interleaved(runner, floor, rounds)
    us = lambda v: [x * 1e6 for x in v]  # noqa: E731
    wall_r, wall_f = statistics.median(walls["runner"]), statistics.median(walls["floor"])
    return {
        "rounds": rounds,
        "runner_cpu_us": us(r["a"]),
        "floor_cpu_us": us(r["b"]),
        "runner_cpu_us_median": r["a_median"] * 1e6,
        "floor_cpu_us_median": r["b_median"] * 1e6,
        "ratio": r["ratio"],
        "pair_ratios": r["pair_ratios"],
        "runner_wall_us": us(walls["runner"]),
        "floor_wall_us": us(walls["floor"]),
        "runner_wall_us_median": wall_r * 1e6,
        "floor_wall_us_median": wall_f * 1e6,
        "wall_ratio": wall_r / wall_f,
        "controller_us_median": statistics.median(shares["controller_s"]) * 1e6,
        "physics_us_median": statistics.median(shares["physics_s"]) * 1e6,
    }


def bench_steps(
    scenarios=SCENARIOS, duration: float = DURATION_S, rounds: int = ROUNDS, progress=print
) -> dict:
    """:func:`steps_of` each scenario's run of ``duration`` simulated seconds:
    {scenario: {...}}."""
    out = {}
    for scenario in scenarios:
        progress(f"  {scenario}: the runner's step against its floor, {rounds} rounds each ...")
        cfg = scenario_config(scenario, duration)
        out[scenario] = {"duration_s": duration, **steps_of(cfg, rounds)}
    return out


STEP_TARGET = 2.0  # the runner's step at most this many times its floor


def step_lines(r: dict) -> list[str]:
    """The lines of :func:`bench_steps`' figures, one per scenario."""
    lines = []
    for scenario, s in r.items():
        met = "met" if s["ratio"] <= STEP_TARGET else "NOT met"
        lines.append(
            f"step, {scenario}: runner/floor x{s['ratio']:.2f} CPU time (target <= "
            f"{STEP_TARGET:g}: {met}), x{s['wall_ratio']:.2f} wall; runner "
            f"{s['runner_cpu_us_median']:.0f} us, floor {s['floor_cpu_us_median']:.0f} us CPU "
            f"per step (the floor's wall: controller core {s['controller_us_median']:.0f} us + "
            f"physics {s['physics_us_median']:.0f} us); medians of {s['rounds']} interleaved "
            "rounds, CPU ratio per round " + " ".join(f"{x:.2f}" for x in s["pair_ratios"])
        )
    return lines


# -- instructions per step: a figure the machine's load does not move -------------------
def _worker(kind: str, scenario: str, duration: float) -> None:
    """The counted process: one run of ``scenario`` for ``duration`` simulated seconds by
    the runner (``runner``, record: metrics) or by :func:`run_floor` (``floor``)."""
    cfg = scenario_config(scenario, duration)
    if kind == "runner":
        run_runner(cfg)
    elif kind == "floor":
        run_floor(cfg)
    else:
        raise SystemExit(f"kind must be runner or floor, not {kind!r}")


def count_steps(
    scenarios=SCENARIOS, short_s: float = 0.2, long_s: float = 1.0, progress=None
) -> dict:
    """Instructions per control step of the runner and of its floor, for each scenario,
    counted under callgrind: a worker process (:func:`_worker`) runs ``short_s`` and
    ``long_s`` simulated seconds, and the difference of the two totals divided by the
    difference of their steps is one step's count (the start-up, the imports, the set-up
    and the end of the run cancel). Both go through the same states, so their ratio is the
    runner's overhead whatever the machine's load. {scenario: {"runner", "floor" (per
    step), "ratio", "steps"}}. Raises :class:`~.instructions.NoValgrind` without valgrind."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    from .instructions import _count_cmd, check_counting

    check_counting(short_s, long_s, ("short_s", "long_s"))
    jobs = [(k, sc, d) for sc in scenarios for k in ("runner", "floor") for d in (short_s, long_s)]
    if progress is not None:
        progress(f"{len(jobs)} processes under callgrind, {os.cpu_count()} at a time")
    with tempfile.TemporaryDirectory(prefix="ric-callgrind-steps-") as tmp:

        def count(job):
            out = Path(tmp) / "_".join(map(str, job))
            return _count_cmd([__name__, *map(str, job)], out, f"{job}")

        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            totals = dict(zip(jobs, pool.map(count, jobs)))
    from ric_bringup.running.inproc import declared_values
    from ric_sim.node_params import SIM_PARAMS

    r = {}
    for sc in scenarios:
        rate = declared_values(scenario_config(sc, long_s), "ric_sim", SIM_PARAMS)["rate_hz"]
        steps = round(long_s * rate) - round(short_s * rate)
        per = {
            k: (totals[k, sc, long_s] - totals[k, sc, short_s]) / steps for k in ("runner", "floor")
        }
        r[sc] = {**per, "ratio": per["runner"] / per["floor"], "steps": steps}
    return r


def instruction_lines(r: dict) -> list[str]:
    """The lines of :func:`count_steps`' figures, one per scenario."""
    return [
        f"step, {sc}: runner/floor x{c['ratio']:.2f} instructions (target <= {STEP_TARGET:g}: "
        f"{'met' if c['ratio'] <= STEP_TARGET else 'NOT met'}); runner {c['runner']:,.0f}, "
        f"floor {c['floor']:,.0f} instructions per step (callgrind, {c['steps']} steps)"
        for sc, c in r.items()
    ]


if __name__ == "__main__":
    import sys

    _worker(sys.argv[1], sys.argv[2], float(sys.argv[3]))
