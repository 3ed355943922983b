"""What ``ric bench WHAT`` does: each benchmark run, its figures printed and written to
``bench/`` (:func:`~ric_lab.bench.results.write_results`). The arguments are
ric_lab.cli's; :data:`BENCHES` maps each ``WHAT`` to its function."""

from __future__ import annotations

import sys
from pathlib import Path


def _say(text: str) -> None:
    print(text, flush=True)


def figures(args) -> int:
    from .figures import bench_figures, print_figures
    from .results import write_results

    _say(
        "the figures and arm.gif of a 5 s iiwa_circle run and of the 3 s paper run, "
        f"ric plot timed {args.rounds} time(s) each ..."
    )
    rows = bench_figures(rounds=args.rounds, progress=_say)
    print_figures(rows)
    print(f"wrote {write_results('figures', rows)}")
    return 0


def loop(args) -> int:
    from .loop import bench_loop, print_scenario_loop
    from .results import write_results

    _say(
        "lockstep crank loop (two node processes, no recorder) and the plain rclpy "
        f"ping-pong ceiling, {args.rounds} interleaved rounds, then the iiwa_circle "
        f"loop over ROS and in-process (about {20 * args.rounds} s) ..."
    )
    r = bench_loop(
        rounds=args.rounds,
        low_latency=not args.no_low_latency,
        rt_priority=args.rt_priority,
        pin=not args.no_pin,
        progress=_say,
    )
    rounds = lambda k: ", ".join(f"{v:.0f}" for v in r[k])  # noqa: E731
    print(
        f"crank loop (lockstep, ric): {r['steps_per_s']:8.0f} control steps/s "
        f"(rounds: {rounds('rounds_steps_per_s')})"
    )
    for prio, pp in r["pingpong_by_rt_priority"].items():
        how = f"SCHED_FIFO {prio}" if int(prio) else "normal scheduler"
        print(
            f"ping-pong, {how + ':':<18}{pp['median']:8.0f} round trips/s (rounds: "
            + ", ".join(f"{v:.0f}" for v in pp["rounds"])
            + ")"
        )
    print(f"ping-pong ceiling (faster): {r['pingpong_per_s']:8.0f} round trips/s")
    print(f"ratio:                      {100 * r['ratio']:8.1f} %")
    _low_latency_note(r)
    print(
        f"nodes at SCHED_FIFO {r['rt_priority']}"
        if r["rt_priority"]
        else "nodes on the normal scheduler"
    )
    _cpus_note(r["cpus"])
    print_scenario_loop(r["scenario_loop"])
    print(f"wrote {write_results('loop', r)}")
    return 0


def realtime(args) -> int:
    from .realtime import bench_realtime, plot_realtime
    from .results import write_results

    _say("10 s of the crank experiment in realtime at 1 kHz (no recorder) ...")
    r = bench_realtime(
        low_latency=not args.no_low_latency, rt_priority=args.rt_priority, pin=not args.no_pin
    )
    timing = r.pop("timing")
    lat = r["latency_us"]
    print(
        f"achieved rate: {r['achieved_rate_hz']:.1f} Hz (of {r['rate_hz']:.0f}); "
        f"states {r['states_published']}, answered {r['commands_answered']}, "
        f"missed deadlines {r['missed_deadlines']}, late ticks {r['missed_ticks']}, "
        f"skipped by the controller {r['skipped_late_states']}, watchdog trips "
        f"{r['watchdog_trips']}"
    )
    print(
        f"latency state -> command at the simulator: p50 {lat['p50']:.0f} us, "
        f"p99 {lat['p99']:.0f} us, max {lat['max']:.0f} us"
    )
    for n in r["cpu_percent"]:
        print(f"{n:<15} CPU {r['cpu_percent'][n]:5.1f} %   peak RSS {r['peak_rss_mb'][n]:6.1f} MB")
    w = r["machine_wakeup_us"]
    print(
        f"this machine's own wake-up lateness (sleep {w['period_us']:.0f} us, "
        f"{w['samples']} times{', SCHED_FIFO' if w['sched_fifo'] else ''}): p50 "
        f"{w['p50']:.0f} us, p99 {w['p99']:.0f} us, max {w['max']:.0f} us, "
        f"{w['over_1ms']} over 1 ms"
    )
    for st in r["machine_stalls_during_run"]:
        where = f"CPU {st['cpu']}" if st["cpu"] >= 0 else "any CPU"
        print(
            f"machine stalls during the run, seen by a probe on {where} above the "
            f"nodes' priority: {st['stalls_over_1ms']} wake-ups more than 1 ms late in "
            f"{st['duration_s']:.0f} s, longest {st['longest_ms']:.1f} ms, "
            f"{st['total_ms']:.0f} ms in all"
        )
    if r["machine_stopped_ms"] is not None:
        probed = min(st["duration_s"] for st in r["machine_stalls_during_run"])
        print(
            f"the whole machine stopped (every probe stalled at once): "
            f"{r['machine_stopped_ms']:.0f} ms in the {probed:.0f} s probed"
        )
    away = r["away_from_stalls"]
    if away is not None:
        a = away["latency_us"]
        print(
            f"away from the stalls (states published more than {away['before_ms']:g} ms "
            f"before and {away['after_ms']:g} ms after each): {away['states']} of the "
            f"{away['states'] + away['left_out']} answered states, latency p50 "
            f"{a['p50']:.0f} us, p99 {a['p99']:.0f} us, max {a['max']:.0f} us; "
            f"missed deadlines {away['missed_deadlines']} of {away['missed_in_all']}"
        )
    _low_latency_note(r)
    _cpus_note(r["cpus"])
    print(f"wrote {write_results('realtime', r)}")
    if timing is not None:
        path = plot_realtime(
            timing,
            r["machine_stalls_during_run"],
            1e6 / r["rate_hz"],
            Path("bench/realtime_timeline.png"),
        )
        print(f"figure: {path}")
    else:
        print("no figure: the simulator wrote no timing log")
    return 0


def recording(args) -> int:
    from .loop import bench_recording
    from .results import write_results

    _say("lockstep crank loop with and without the recorder, 4 rounds ...")
    r = bench_recording()
    print(
        f"median wall time for {r['duration_s']:g} s simulated: with recording "
        f"{r['median_with_s']:.2f} s, without {r['median_without_s']:.2f} s "
        f"({r['overhead_percent']:+.1f} %); recording {r['recording_mb']:.1f} MB"
    )
    print(f"wrote {write_results('recording', r)}")
    return 0


def study(args) -> int:
    from .results import write_results
    from .study import bench_study, print_study

    _say(
        f"a {args.duration:g} s paper run in-process and over ROS, then 2 batches of "
        f"{args.runs} in-process runs on the local engine and on Ray with 1 and 2 "
        "workers ..."
    )
    if args.instructions:  # the step against its floor in instructions, nothing timed
        from .instructions import NoValgrind
        from .steps import count_steps, instruction_lines

        try:
            counts = count_steps(progress=_say)
        except NoValgrind as exc:
            print(f"ric bench study --instructions: {exc}", file=sys.stderr)
            return 2
        for line in instruction_lines(counts):
            print(line)
        print(f"wrote {write_results('study_instructions', counts)}")
        return 0
    r = bench_study(duration=args.duration, runs=args.runs, progress=_say, rounds=args.rounds)
    print_study(r)
    print(f"wrote {write_results('study', r)}")
    return 0


def study_driver(args) -> int:
    from .driver import run

    return run(args)


def world(args) -> int:
    from .loop import bench_world
    from .results import write_results

    rows = bench_world(args.n)
    for r in rows:
        print(f"{r['case']:<28} {r['steps_per_s']:>10.0f} steps/s")
    print(f"wrote {write_results('world', rows)}")
    return 0


def law(args) -> int:
    from .law import bench_law, plot_law, print_table
    from .results import machine, write_results

    if args.instructions:
        from .instructions import NoValgrind, count_law, print_counts

        try:
            counts = count_law(progress=_say)
        except NoValgrind as exc:
            print(f"ric bench law --instructions: {exc}", file=sys.stderr)
            return 2
        print_counts(counts)
        print(f"wrote {write_results('law_instructions', counts)}")
        return 0
    _say(f"one control step (model + law), {args.n} calls per row; machine: {machine()}")
    rows = bench_law(args.n, progress=_say, low_latency=not args.no_low_latency)
    print_table(rows)
    if not all(r.get("low_latency_idle_1khz") for r in rows):
        print(
            "note: the CPUs were free to enter deep idle states during the 1 kHz "
            "columns (no write access to /dev/cpu_dma_latency, or --no-low-latency)"
        )
    print(f"wrote {write_results('law', rows)}")
    print(f"figure: {plot_law(rows, Path('bench/law_scaling.png'))}")
    return 0


# ``ric bench WHAT``: WHAT's function (the choices of its argument, in this order)
BENCHES = {
    "figures": figures,
    "law": law,
    "loop": loop,
    "realtime": realtime,
    "recording": recording,
    "study": study,
    "study-driver": study_driver,
    "world": world,
}


def bench(args) -> int:
    """``ric bench``: the benchmark ``args.what`` names."""
    return BENCHES[args.what](args)


def _cpus_note(cpus: dict) -> None:
    pinned = {n: c for n, c in cpus.items() if c >= 0}
    print(
        "each on a CPU of its own: " + ", ".join(f"{n} on CPU {c}" for n, c in pinned.items())
        if pinned
        else "nodes free to run on any CPU"
    )


def _low_latency_note(r: dict) -> None:
    if r.get("low_latency_idle"):
        print("CPUs held out of deep idle states (/dev/cpu_dma_latency = 0) while measuring")
    else:
        print(
            "note: CPUs were free to enter deep idle states while measuring (no write "
            "access to /dev/cpu_dma_latency, or --no-low-latency); figures are lower"
        )
