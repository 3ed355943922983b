"""The ``ric`` command."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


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


def _bad_run_inputs(args) -> str | None:
    """Why ``--duration``, ``--scenario`` or ``--config`` cannot make a run (None: they
    can), found before any node starts or any file is written."""
    import math

    from .errors import RunError
    from .running.orchestrator import health_limits
    from .running.scenarios import load_run_config, run_params

    duration = getattr(args, "duration", None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        return f"--duration {duration}: simulated seconds, a finite number above 0"
    try:
        cfg = load_run_config(args.config, args.scenario)
    except RunError as exc:
        return str(exc)
    except (OSError, ValueError) as exc:  # a missing or unreadable params file
        return f"--config {args.config}: {exc}"
    try:  # the file's ric_run section: known names, good values, known health limits
        health_limits("lockstep", run_params(cfg)["health"])
    except RunError as exc:
        return str(exc)
    except ValueError as exc:
        return f"ric_run.health: {exc}"
    return None


def _run(args) -> int:
    from .running.orchestrator import (
        HEALTH_LIMITS,
        Interrupted,
        RunError,
        SetupRefused,
        format_summary,
        run,
    )

    tty = sys.stdout.isatty()

    def progress(t, crank, target):
        line = f"  t = {t:6.3f} s" + (
            f"   crank {crank:7.2f} deg   target {target:7.2f} deg" if crank == crank else ""
        )  # NaN: no crank
        print("\r" + line if tty else line, end="" if tty else "\n", flush=True)

    sim_mode = "realtime" if args.realtime else "lockstep"
    if args.realtime and args.transport == "inproc":
        return _refused("run", "--realtime needs --transport ros (an in-process run is lockstep)")
    if why := _bad_run_inputs(args):
        return _refused("run", why)
    if args.record != "bag" and args.transport != "inproc":
        return _refused(
            "run", "--record none|metrics needs --transport inproc (a ROS run records its bag)"
        )
    if args.record != "bag" and not args.no_plot:
        return _refused(
            "run", "--record none|metrics draws no figures (they come from the bag): add --no-plot"
        )
    source = (
        " + ".join(str(s) for s in (args.scenario, args.config) if s) or "config/crank_task.yaml"
    )
    print(
        f"ric run: {source}: {args.mode or 'mode from the file'}"
        f", {sim_mode}" + (", in-process" if args.transport == "inproc" else ""),
        flush=True,
    )

    def ready(system):
        print(
            f"nodes up in ROS domain {system.domain_id} (discovery: this machine only); "
            f"logs in {system.out}",
            flush=True,
        )
        if not args.no_low_latency and not system.low_latency_held:
            print(
                f"note: CPUs may enter deep idle states during the run "
                f"({system.low_latency.reason}); the loop runs slower",
                flush=True,
            )
        if system.view is not None:
            print(
                f"Foxglove: open a Foxglove WebSocket connection to {system.view.url} "
                "(layout: config/foxglove/ric.json)",
                flush=True,
            )

    limits = {
        name: getattr(args, name) for name in HEALTH_LIMITS if getattr(args, name) is not None
    }
    try:
        m = run(
            config=args.config,
            scenario=args.scenario,
            mode=args.mode,
            lockstep=not args.realtime,
            duration=args.duration,
            out=args.out,
            domain_id=args.domain_id,
            progress=progress,
            on_ready=ready,
            low_latency=not args.no_low_latency,
            limits=limits,
            namespace=args.namespace,
            transport=args.transport,
            foxglove=(args.foxglove_host, args.foxglove_port) if args.foxglove else None,
            on_warning=lambda w: print(f"warning: {w}", file=sys.stderr, flush=True),
            margin_postures=0 if args.no_margin else args.margin_postures,
            keep=args.record,
            on_stage=lambda text: print(text, flush=True),
        )
    except FileExistsError as exc:  # --out names the folder of an earlier run
        return _refused("run", f"{exc}; name another --out, or remove that folder")
    except SetupRefused as exc:  # nothing started
        return _refused("run", exc)
    except Interrupted as exc:
        print(f"\nric run: {exc}; nodes stopped", file=sys.stderr)
        _partial_metrics(args.out)
        return 130
    except RunError as exc:
        print(f"\nric run: {exc}", file=sys.stderr)
        _partial_metrics(args.out)
        return 1
    if tty:
        print()
    print(format_summary(m))
    from .record.bag import bag_file

    if args.record == "bag":
        print(
            f"recording: {m['out']} (rosbag2 bag: metadata.yaml, {bag_file(m['out']).name}; "
            f"{m['recording_bytes'] / 1e6:.1f} MB)"
        )
    if args.record != "none":
        print(f"metrics: {m['out']}/metrics.json")
    if not args.no_plot:
        from .analysis.plots import plot_run

        for path in plot_run(m["out"]):
            print(f"figure: {path}")
    from .analysis.control_verdict import CONTROL_FAILED_EXIT

    failed = not m.get("control_ok", True)
    if failed:  # a CI that runs ric run fails when the controller fails
        print(
            "ric run: the controller failed: " + "; ".join(m["control_problems"]), file=sys.stderr
        )
    if not m["healthy"]:
        print(
            "ric run: the run was not healthy: " + "; ".join(m["health_problems"]), file=sys.stderr
        )
        return 3
    return CONTROL_FAILED_EXIT if failed else 0


def _partial_metrics(out) -> None:
    """After an early end, the metrics of what was recorded, if anything was."""
    from pathlib import Path

    from .analysis.metrics import metrics_from_recording
    from .record.bag import bag_file

    rec = Path(out) if out else None
    try:
        if rec is None or not bag_file(rec).exists():
            return
        m = metrics_from_recording(rec)
    except (ValueError, FileNotFoundError) as exc:
        print(f"ric run: no metrics from {rec}: {exc}", file=sys.stderr)
        return
    (rec / "metrics.json").write_text(json.dumps(m, indent=2))
    print(
        f"ric run: metrics of the recorded {m['sim_time_s']:.3f} s in {rec / 'metrics.json'}",
        file=sys.stderr,
    )


def _refused(command: str, why: object) -> int:
    """Exit status 2, once ``ric command`` has said on stderr why it did not start."""
    print(f"ric {command}: {why}", file=sys.stderr)
    return 2


def _params_file(args) -> dict | None:
    """The params file ``--scenario`` / ``--config`` name for a recording without its own
    (None: the recording's own)."""
    if not (args.scenario or args.config):
        return None
    from .running.scenarios import load_run_config

    return load_run_config(args.config, args.scenario)


def _metrics(args) -> int:
    from pathlib import Path

    from .analysis.metrics import metrics_from_recording
    from .errors import RunError
    from .running.orchestrator import format_summary

    try:
        m = metrics_from_recording(args.recording, params_file=_params_file(args))
    except (ValueError, RunError, OSError) as exc:  # OSError: no such recording
        return _refused("metrics", exc)
    m.setdefault("wall_time_s", float("nan"))
    m.setdefault("realtime_factor", float("nan"))
    rec = Path(args.recording)
    from .analysis.margin_cli import saved_margin
    from .analysis.margin_verdict import verdict

    verdict(m, saved_margin(rec))  # the margin its run computed, when it did
    out = (
        Path(args.out)
        if args.out
        else (rec / "metrics.json" if rec.is_dir() else rec.with_name("metrics.json"))
    )
    out.write_text(json.dumps(m, indent=2))
    print(format_summary(m))
    print(f"metrics: {out}")
    return 0


def _plot(args) -> int:
    from .analysis.plots import plot_run
    from .errors import RunError

    try:
        paths = plot_run(args.dir, params_file=_params_file(args))
    except (ValueError, RunError, OSError) as exc:  # OSError: no such recording
        return _refused("plot", exc)
    for path in paths:
        print(f"figure: {path}")
    return 0


def _compare(args) -> int:
    from .errors import RunError
    from .studies.compare import CompareFailed, compare, unhealthy

    if why := _bad_run_inputs(args):  # before any of the three runs starts
        return _refused("compare", why)
    try:
        metrics = compare(
            args.out,
            config=args.config,
            jobs=args.jobs,
            scenario=args.scenario,
            duration=args.duration,
            margin=not args.no_margin,
        )
    except FileExistsError as exc:  # --out holds an earlier comparison
        return _refused("compare", f"{exc}; name another --out, or remove that folder")
    except CompareFailed as exc:  # a run that left no metrics: a crash, a refusal
        print(f"ric compare: {exc}", file=sys.stderr)
        return 1
    except RunError as exc:
        return _refused("compare", exc)
    except KeyboardInterrupt:  # the runs are stopped already (run_jobs)
        print("\nric compare: interrupted; runs stopped", file=sys.stderr)
        return 130
    print(f"table: {args.out}/compare.md")
    print(f"figure: {args.out}/compare.png")
    # said, not an exit status: a comparison contrasts laws, and one may fail by design
    for mode, v in metrics.items():
        if not v.get("control_ok", True):
            problems = "; ".join(v["control_problems"])
            print(f"ric compare: the {mode} controller failed: {problems}", file=sys.stderr)
    bad = unhealthy(metrics)
    for mode, problems in bad.items():
        print(
            f"ric compare: the {mode} run was not healthy: " + "; ".join(problems), file=sys.stderr
        )
    return 3 if bad else 0


def _scenarios(args) -> int:
    from .running.scenarios import list_scenarios

    rows = list_scenarios()
    width = max(len(n) for n, _ in rows)
    for name, text in rows:
        print(f"{name:<{width}}  {text}")
    return 0


def _params(args) -> int:
    from .docs import parameter_table, update_readme

    if args.update:
        changed = update_readme(args.update)
        print(f"{args.update}: {'updated' if changed else 'already current'}")
    else:
        print(parameter_table())
    return 0


def _sweep(args) -> int:
    from .errors import RunError
    from .studies.engines import engine_of
    from .studies.sweep import FACTOR, MODE_AXIS, PROJECTIONS, cell_name, parse_axis, sweep

    try:
        axes = [parse_axis(a) for a in args.axis]
        if args.factors is not None:
            axes.insert(0, parse_axis(f"{FACTOR}={args.factors}"))
        if not args.axis:  # the factor study: both projections unless one was fixed
            axes = axes or [parse_axis(f"{FACTOR}=1,3,10,30,50,100")]
            axes.append((MODE_AXIS, list(PROJECTIONS)))
        rows = sweep(
            args.out,
            duration=args.duration,
            config=args.config,
            axes=axes,
            unclamped=args.unclamped,
            engine=engine_of(args),
            transport=args.transport,
            scenario=args.scenario,
            margin=args.margin,
        )
    except (ValueError, RunError) as exc:  # a bad axis or scenario: nothing ran
        return _refused("sweep", exc)
    except RuntimeError as exc:  # runs that failed: the others are in the table
        print(f"ric sweep: {exc}", file=sys.stderr)
        return 1
    print(f"runs: {args.out}/runs.csv")
    print(f"table: {args.out}/sweep.md")
    print(f"figure: {args.out}/sweep.png")
    if (Path(args.out) / "tradeoff.png").exists():
        print(f"figure: {args.out}/tradeoff.png")
    print(f"{sum(r['stable'] for r in rows.values())} of {len(rows)} runs stable")
    names = [name for name, _ in axes]
    sick = [cell_name(dict(zip(names, k))) for k, r in rows.items() if r.get("healthy") is False]
    if sick:  # results still, but said (metrics.md, Health)
        print(
            f"ric sweep: {len(sick)} of {len(rows)} runs not healthy: {', '.join(sick)} "
            "(each run's metrics.json names the cause)",
            file=sys.stderr,
        )
    return 0


SCENARIO_HELP = (
    "a scenario: a name of config/scenarios/ (ric scenarios lists them) or the "
    "path of a params file; default: the paper's crank"
)


def _run_config(parser) -> None:
    """``--config`` and ``--scenario`` of the commands that run a scenario."""
    parser.add_argument(
        "--config",
        help="ROS 2 params file (default config/crank_task.yaml); "
        "with --scenario, layered over it: its values win",
    )
    parser.add_argument("--scenario", metavar="NAME|PATH", help=SCENARIO_HELP)


def _recording_params(parser) -> None:
    what = (
        "for a recording that carries no parameters of its own (a bag recorded with "
        "ros2 bag record); a run's recording by ric run carries its own"
    )
    parser.add_argument("--scenario", metavar="NAME|PATH", help="the run's scenario, " + what)
    parser.add_argument("--config", help="the run's params file (over --scenario), " + what)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not at least 1")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ric", description="Redundant Impedance Control on ROS 2")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="print benchmark figures")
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
    b.set_defaults(func=_bench)
    r = sub.add_parser(
        "run", help="run a scenario (default: the paper's crank) headless and write its metrics"
    )
    _run_config(r)
    r.add_argument(
        "--mode",
        choices=["conventional", "ric", "consistent"],
        help="controller mode (default: the config's)",
    )
    g = r.add_mutually_exclusive_group()
    g.add_argument("--lockstep", action="store_true", help="deterministic lockstep (default)")
    g.add_argument("--realtime", action="store_true", help="simulate on the wall clock")
    r.add_argument(
        "--transport",
        choices=["ros", "inproc"],
        default="ros",
        help="ros: the two nodes as processes over DDS (default); inproc: their "
        "per-step code stepped in this process, lockstep, no DDS: the same "
        "states, commands and metrics, without the transport's cost",
    )
    r.add_argument(
        "--record",
        choices=["none", "metrics", "bag"],
        default="bag",
        help="what the run keeps in --out: bag (default: its rosbag2 bag, params.yaml, "
        "metrics.json), metrics (no bag: the metrics from the values the run held, by "
        "the same code) or none (no file: the summary only); in-process runs only",
    )
    r.add_argument(
        "--duration",
        type=float,
        help="simulated seconds (default: the scenario's ric_run.duration_s, else turn + 1 s)",
    )
    r.add_argument("--out", help="output folder (default runs/<time>-<mode>)")
    r.add_argument("--domain-id", type=int, help="ROS domain id (default: a free private one)")
    r.add_argument(
        "--namespace",
        default="",
        metavar="NAME",
        help="run both nodes in the ROS namespace NAME (/NAME/joint_states, "
        "/NAME/ric_controller/...), so that several arms share a domain",
    )
    r.add_argument(
        "--no-plot",
        "--no-plots",
        dest="no_plot",
        action="store_true",
        help="do not draw the figures nor the animation (ric plot draws them later)",
    )
    from .analysis.margin_cli import add_parser as margin_parser
    from .analysis.margin_cli import add_run_options as margin_options

    margin_options(r)
    r.add_argument(
        "--no-low-latency",
        action="store_true",
        help="let the CPUs enter deep idle states during the run (by default the "
        "run holds /dev/cpu_dma_latency at 0 where it may)",
    )
    h = r.add_argument_group(
        "run health",
        "limits past which the run counts as not healthy and ric run exits "
        "3 naming each; shares are of the run's steps (defaults per simulation mode: "
        "lockstep / realtime)",
    )
    from .running.orchestrator import HEALTH_LIMITS

    what = {
        "max_missed_deadline_share": "steps whose command missed its deadline",
        "max_watchdog_share": "steps braked with zero torque by the watchdog",
        "max_skipped_state_share": "states the controller skipped as late",
        "min_answered_state_share": "states answered by a command (of those recorded)",
        "max_rejected_input_share": "inputs either node refused, per step",
        "min_realtime_factor": "simulated / wall time",
    }
    for name, by_mode in HEALTH_LIMITS.items():
        h.add_argument(
            "--" + name.replace("_", "-"),
            dest=name,
            type=float,
            metavar="X",
            help=f"{what[name]} (default {by_mode['lockstep']:g} / {by_mode['realtime']:g})",
        )
    fx = r.add_argument_group("live view")
    fx.add_argument(
        "--foxglove",
        action="store_true",
        help="serve the running system to the Foxglove app (WebSocket)",
    )
    fx.add_argument(
        "--foxglove-host",
        default="127.0.0.1",
        help="address the Foxglove server listens on (default 127.0.0.1: this machine only)",
    )
    fx.add_argument(
        "--foxglove-port", type=int, default=8765, help="its port (default 8765; 0: any free one)"
    )
    r.set_defaults(func=_run)
    mt = sub.add_parser("metrics", help="compute a run's metrics from its recording alone")
    mt.add_argument("recording", help="a run's folder (a rosbag2 bag) or an MCAP file")
    mt.add_argument("--out", help="where to write the metrics (default: beside it)")
    _recording_params(mt)
    mt.set_defaults(func=_metrics)
    pl = sub.add_parser("plot", help="draw the figures of a run from its recording")
    pl.add_argument("dir", help="the run's folder (its rosbag2 bag, or an older run.mcap)")
    _recording_params(pl)
    pl.set_defaults(func=_plot)
    cp = sub.add_parser(
        "compare", help="run conventional, ric and consistent; one figure and a table"
    )
    cp.add_argument("--out", default="runs/compare", help="output folder (runs/compare)")
    _run_config(cp)
    cp.add_argument("--jobs", type=int, help="runs at a time (default: the number of cores)")
    cp.add_argument(
        "--duration",
        type=float,
        help="simulated seconds per run (default: the scenario's ric_run.duration_s, "
        "else turn + 1 s)",
    )
    cp.add_argument(
        "--no-margin",
        action="store_true",
        help="no stability margin after each run (stable is then the torque's signal rule)",
    )
    cp.set_defaults(func=_compare)
    sc = sub.add_parser(
        "scenarios",
        help="list the scenarios of config/scenarios/, one line each (ric run --scenario NAME)",
    )
    sc.set_defaults(func=_scenarios)
    p_ = sub.add_parser("params", help="print the table of every node parameter (Markdown)")
    p_.add_argument(
        "--update", metavar="FILE", help="rewrite the table between the params markers of FILE"
    )
    p_.set_defaults(func=_params)
    sw = sub.add_parser(
        "sweep",
        help="one lockstep run per cell of a grid of parameter "
        "values (default: the joint impedance of joints 1 and "
        "4 scaled, both projections): table, figure, verdicts",
    )
    sw.add_argument("--out", default="runs/sweep", help="output folder (runs/sweep)")
    sw.add_argument(
        "--axis",
        action="append",
        default=[],
        metavar="NAME=V1,V2,...",
        help="a parameter to sweep: 'factor' (joint impedance of the weighted joints "
        "scaled: those whose weight is above the smallest, joints 1 and 4 of the paper's "
        "arm), ric_sim.PARAM or ric_controller.PARAM; repeat for a grid "
        "(the figure shows the first two with several values; one value "
        "fixes a parameter for every run)",
    )
    sw.add_argument(
        "--factors",
        help="shorthand for --axis factor=... (default without "
        "--axis: 1,3,10,30,50,100 for both projections)",
    )
    sw.add_argument(
        "--unclamped",
        action="store_true",
        help="lift every torque clamp (torque_limits, effort_limits, "
        "max_torque_step) and the controller's guard in every run: a verdict the "
        "clamps cannot hide",
    )
    sw.add_argument("--duration", type=float, help="simulated seconds per run")
    sw.add_argument(
        "--margin",
        type=int,
        default=8,
        metavar="K",
        help="postures of each run's stability margin, which decides its verdict "
        "(default 8; 0: none, the verdict from the torque's signals)",
    )
    _run_config(sw)
    sw.add_argument("--jobs", type=int, help="runs at a time (default: the number of cores)")
    from .studies.engines import add_engine_options

    add_engine_options(sw, out_default=None, jobs=False)  # --engine, --address, --transport
    sw.set_defaults(func=_sweep)
    margin_parser(sub)
    # commands whose arguments are their own: main hands them over before parsing
    for name, text in (
        (
            "sim",
            "run the simulator node alone (arguments after 'sim' "
            "go to the node, e.g. --ros-args --params-file F; "
            "--help: its parameters)",
        ),
        (
            "controller",
            "run the controller node alone (arguments after "
            "'controller' go to the node; --help: its "
            "parameters)",
        ),
        (
            "state-publisher",
            "robot_state_publisher's job for any URDF: /tf, /tf_static and "
            "/robot_description from /joint_states (arguments after "
            "'state-publisher' go to the node; --help: its parameters)",
        ),
        (
            "study",
            "a table of runs over grids and random samples of node "
            "parameters, on local processes or Ray (ric study --help)",
        ),
        (
            "tune",
            "search the gains that minimise an objective under "
            "constraints, in rounds of study runs (ric tune --help)",
        ),
        (
            "scenario",
            "ric scenario new --urdf PATH --ee LINK: write a scenario file for an arm, "
            "its posture and gains derived from the URDF (ric scenario new --help)",
        ),
    ):
        sub.add_parser(name, help=text, add_help=False).set_defaults(func=None)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "sim":  # everything after 'sim' belongs to the node
        from ric_sim.node import main as sim_main

        return sim_main(["ric_sim", *argv[1:]])
    if argv and argv[0] == "controller":
        from ric_controller.node import main as controller_main

        return controller_main(["ric_controller", *argv[1:]])
    if argv and argv[0] == "scenario":  # ric scenario new ...: its own options
        from .studies.scenario_new import main as scenario_main

        return scenario_main(argv[1:])
    if argv and argv[0] == "state-publisher":
        from ric_state_publisher.node import main as state_publisher_main

        return state_publisher_main(["ric_state_publisher", *argv[1:]])
    if argv and argv[0] in ("study", "tune"):  # their own options (ric study --help)
        from .studies.study import main as study_main
        from .studies.tune import main as tune_main

        return {"study": study_main, "tune": tune_main}[argv[0]](argv[1:])
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
