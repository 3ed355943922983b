"""``ric bench``: the benchmark lab's command (figures of this machine, never timed tests),
with its own options as ``ric study`` has (``ric bench --help``). The lab lives in the source
checkout beside the product's packages, not in the installed package: ``ric`` finds it there
(:func:`ric_bringup.cli.main`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "print benchmark figures"


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not at least 1")
    return value


def build_parser() -> argparse.ArgumentParser:
    b = argparse.ArgumentParser(prog="ric bench", description=HELP)
    b.add_argument(
        "what",
        choices=[
            "figures",
            "law",
            "loop",
            "realtime",
            "recording",
            "study",
            "study-driver",
            "world",
        ],
        help="figures: ric plot of a 5 s iiwa_circle run and of the 3 s paper run; "
        "law: one control step per mode and arm; loop: lockstep steps/s "
        "against a ping-pong ceiling, and iiwa_circle's over ROS and "
        "in-process; realtime: 10 s at 1 kHz; recording: "
        "the recorder's cost; study: a 3 s paper run in-process against "
        "ric run over ROS, and runs/s on the local engine and on Ray with "
        "1 and 2 workers; study-driver: the study driver's cost per run for 1,000 "
        "and 10,000 --check runs; world: pybullet steps/s",
    )
    b.add_argument("-n", type=int, default=3000, help="calls per row (default 3000)")
    b.add_argument(
        "--instructions",
        action="store_true",
        help="law: count the instructions of one control step under valgrind's "
        "callgrind (a figure the machine's speed does not move) instead of timing it; "
        "study: count those of the in-process runner's step and of its floor",
    )
    b.add_argument(
        "--rounds",
        type=_positive_int,
        default=3,
        metavar="N",
        help="loop: interleaved rounds of the loop and the ping-pong; figures: "
        "ric plot runs per run; study: interleaved rounds of the runner's step and its "
        "floor, and of the in-process run and ric run; the medians are reported (default 3)",
    )
    b.add_argument(
        "--no-low-latency",
        action="store_true",
        help="law (its 1 kHz columns), loop, realtime: let the CPUs enter deep "
        "idle states while measuring",
    )
    b.add_argument(
        "--rt-priority",
        type=int,
        default=50,
        metavar="N",
        help="loop, realtime: SCHED_FIFO priority of the nodes and the ping-pong "
        "(default 50; 0: the normal scheduler)",
    )
    b.add_argument(
        "--no-pin",
        action="store_true",
        help="loop, realtime: let the nodes and the ping-pong run on any CPU "
        "instead of one each (their cpu parameter)",
    )
    b.add_argument(
        "--runs",
        type=_positive_int,
        default=8,
        metavar="N",
        help="study: runs per batch on each engine (default 8)",
    )
    b.add_argument(
        "--duration",
        type=float,
        default=3.0,
        metavar="S",
        help="study: simulated seconds per run (default 3, the paper's run)",
    )
    return b


def _bench(args) -> int:
    from . import bench

    if args.what == "study-driver":
        from .bench.driver import run as bench_driver

        return bench_driver(args)
    if args.what == "figures":
        print(
            "the figures and arm.gif of a 5 s iiwa_circle run and of the 3 s paper run, "
            f"ric plot timed {args.rounds} time(s) each ...",
            flush=True,
        )
        rows = bench.bench_figures(rounds=args.rounds, progress=lambda t: print(t, flush=True))
        bench.print_figures(rows)
        print(f"wrote {bench.write_results('figures', rows)}")

    if args.what == "loop":
        print(
            "lockstep crank loop (two node processes, no recorder) and the plain rclpy "
            f"ping-pong ceiling, {args.rounds} interleaved rounds, then the iiwa_circle "
            f"loop over ROS and in-process (about {20 * args.rounds} s) ...",
            flush=True,
        )
        r = bench.bench_loop(
            rounds=args.rounds,
            low_latency=not args.no_low_latency,
            rt_priority=args.rt_priority,
            pin=not args.no_pin,
            progress=lambda text: print(text, flush=True),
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
        bench.print_scenario_loop(r["scenario_loop"])
        print(f"wrote {bench.write_results('loop', r)}")
    if args.what == "realtime":
        print("10 s of the crank experiment in realtime at 1 kHz (no recorder) ...", flush=True)
        r = bench.bench_realtime(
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
            print(
                f"{n:<15} CPU {r['cpu_percent'][n]:5.1f} %   peak RSS {r['peak_rss_mb'][n]:6.1f} MB"
            )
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
        print(f"wrote {bench.write_results('realtime', r)}")
        if timing is not None:
            path = bench.plot_realtime(
                timing,
                r["machine_stalls_during_run"],
                1e6 / r["rate_hz"],
                Path("bench/realtime_timeline.png"),
            )
            print(f"figure: {path}")
        else:
            print("no figure: the simulator wrote no timing log")
    if args.what == "recording":
        print("lockstep crank loop with and without the recorder, 4 rounds ...", flush=True)
        r = bench.bench_recording()
        print(
            f"median wall time for {r['duration_s']:g} s simulated: with recording "
            f"{r['median_with_s']:.2f} s, without {r['median_without_s']:.2f} s "
            f"({r['overhead_percent']:+.1f} %); recording {r['recording_mb']:.1f} MB"
        )
        print(f"wrote {bench.write_results('recording', r)}")
    if args.what == "study":
        return _bench_study(args)
    if args.what == "world":
        rows = bench.bench_world(args.n)
        for r in rows:
            print(f"{r['case']:<28} {r['steps_per_s']:>10.0f} steps/s")
        print(f"wrote {bench.write_results('world', rows)}")
    if args.what == "law" and args.instructions:
        from .bench.instructions import NoValgrind, count_law, print_counts

        try:
            counts = count_law(progress=lambda text: print(text, flush=True))
        except NoValgrind as exc:
            print(f"ric bench law --instructions: {exc}", file=sys.stderr)
            return 2
        print_counts(counts)
        print(f"wrote {bench.write_results('law_instructions', counts)}")
        return 0
    if args.what == "law":
        print(
            f"one control step (model + law), {args.n} calls per row; machine: {bench.machine()}",
            flush=True,
        )
        rows = bench.bench_law(
            args.n,
            progress=lambda text: print(text, flush=True),
            low_latency=not args.no_low_latency,
        )
        bench.print_table(rows)
        if not all(r.get("low_latency_idle_1khz") for r in rows):
            print(
                "note: the CPUs were free to enter deep idle states during the 1 kHz "
                "columns (no write access to /dev/cpu_dma_latency, or --no-low-latency)"
            )
        print(f"wrote {bench.write_results('law', rows)}")
        print(f"figure: {bench.plot_law(rows, Path('bench/law_scaling.png'))}")
    return 0


def _bench_study(args) -> int:
    from . import bench
    from .bench.study import print_study

    print(
        f"a {args.duration:g} s paper run in-process and over ROS, then 2 batches of "
        f"{args.runs} in-process runs on the local engine and on Ray with 1 and 2 "
        "workers ...",
        flush=True,
    )
    if args.instructions:  # the step against its floor in instructions, nothing timed
        from .bench.instructions import NoValgrind
        from .bench.steps import count_steps, instruction_lines

        try:
            counts = count_steps(progress=lambda text: print(text, flush=True))
        except NoValgrind as exc:
            print(f"ric bench study --instructions: {exc}", file=sys.stderr)
            return 2
        for line in instruction_lines(counts):
            print(line)
        print(f"wrote {bench.write_results('study_instructions', counts)}")
        return 0
    r = bench.bench_study(
        duration=args.duration,
        runs=args.runs,
        progress=lambda text: print(text, flush=True),
        rounds=args.rounds,
    )
    print_study(r)
    print(f"wrote {bench.write_results('study', r)}")
    return 0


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


def main(argv: list[str]) -> int:
    """``ric bench ARGS``: run the bench ``argv`` names and print its figures."""
    return _bench(build_parser().parse_args(argv))
