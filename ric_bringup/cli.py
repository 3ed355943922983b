"""The ``ric`` command."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _bench(argv: list[str]) -> int:
    """``ric bench ARGS``: the benchmark lab's command (``ric_lab/``), which a source
    checkout holds beside the product's packages and the installed package leaves out;
    where it is missing, say so and exit 2."""
    import importlib
    import os

    from .paths import ROOT

    # Loaded by name: the product does not depend on the lab (the lab imports the
    # product). The checkout the running ric_bringup comes from is where it looks.
    if importlib.util.find_spec("ric_lab") is None and (ROOT / "ric_lab" / "cli.py").is_file():
        sys.path.append(str(ROOT))
        # the lab's own processes (python -m ric_lab.bench.pingpong ...) find it too
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [p for p in (os.environ.get("PYTHONPATH", ""), str(ROOT)) if p]
        )
    if importlib.util.find_spec("ric_lab") is None:
        print(
            "ric bench: the benchmark lab (ric_lab/) is not installed: it comes with a "
            "source checkout of the project, not with the package; run ric bench there "
            "(make bench)",
            file=sys.stderr,
        )
        return 2
    return importlib.import_module("ric_lab.cli").main(argv)


def _bad_run_inputs(args) -> str | None:
    """Why ``--duration``, ``--scenario`` or ``--config`` cannot make a run (None: they
    can), found before any node starts or any file is written."""
    import math

    from .errors import RunError
    from .running.orchestrator import health_limits
    from .running.run_config import joint_maps_to_arrays
    from .running.scenarios import load_run_config, run_params

    duration = getattr(args, "duration", None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        return f"--duration {duration}: simulated seconds, a finite number above 0"
    try:
        cfg = load_run_config(args.config, args.scenario)
        joint_maps_to_arrays(cfg)  # a per-joint map naming a joint the arm lacks, or short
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
    from .analysis.run_metrics import format_summary, run
    from .running.orchestrator import (
        HEALTH_LIMITS,
        Interrupted,
        RunError,
        SetupRefused,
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
    from .analysis.run_metrics import format_summary
    from .errors import RunError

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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ric", description="Redundant Impedance Control on ROS 2")
    sub = p.add_subparsers(dest="command", required=True)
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
            "bench",
            "print benchmark figures (the benchmark lab of a source checkout; ric bench --help)",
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
    if argv and argv[0] == "bench":  # the benchmark lab: its own options (ric bench --help)
        return _bench(argv[1:])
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
