"""What each ``ric`` subcommand that ``ric`` parses itself does with its arguments
(ric_bringup.cli.arguments builds them): one function per command, ``(args) -> exit
status``; 2 when it refused its inputs, having said why on stderr."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def bench(argv: list[str]) -> int:
    """``ric bench ARGS``: the benchmark lab's command (``ric_lab/``), which a source
    checkout holds beside the product's packages and the installed package leaves out;
    where it is missing, say so and exit 2."""
    import importlib
    import importlib.util
    import os

    from ..paths import ROOT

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

    from ..errors import RunError
    from ..running.orchestrator import health_limits
    from ..running.run_config import joint_maps_to_arrays
    from ..running.scenarios import load_run_config, run_params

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


def run(args) -> int:
    from ..analysis.run_metrics import format_summary
    from ..analysis.run_metrics import run as run_system
    from ..running.orchestrator import (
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
        m = run_system(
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
    from ..record.bag import bag_file

    if args.record == "bag":
        print(
            f"recording: {m['out']} (rosbag2 bag: metadata.yaml, {bag_file(m['out']).name}; "
            f"{m['recording_bytes'] / 1e6:.1f} MB)"
        )
    if args.record != "none":
        print(f"metrics: {m['out']}/metrics.json")
    if not args.no_plot:
        from ..analysis.plots import plot_run

        for path in plot_run(m["out"]):
            print(f"figure: {path}")
    from ..analysis.control_verdict import CONTROL_FAILED_EXIT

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
    from ..analysis.metrics import metrics_from_recording
    from ..record.bag import bag_file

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
    from ..running.scenarios import load_run_config

    return load_run_config(args.config, args.scenario)


def metrics(args) -> int:
    from ..analysis.metrics import metrics_from_recording
    from ..analysis.run_metrics import format_summary
    from ..errors import RunError

    try:
        m = metrics_from_recording(args.recording, params_file=_params_file(args))
    except (ValueError, RunError, OSError) as exc:  # OSError: no such recording
        return _refused("metrics", exc)
    rec = Path(args.recording)
    out = (
        Path(args.out)
        if args.out
        else (rec / "metrics.json" if rec.is_dir() else rec.with_name("metrics.json"))
    )
    _keep_what_only_the_run_knew(m, out)
    m.setdefault("wall_time_s", float("nan"))
    m.setdefault("realtime_factor", float("nan"))
    from ..analysis.margin_cli import saved_margin
    from ..analysis.margin_verdict import verdict

    verdict(m, saved_margin(rec))  # the margin its run computed, when it did
    out.write_text(json.dumps(m, indent=2))
    print(format_summary(m))
    print(f"metrics: {out}")
    return 0


def _keep_what_only_the_run_knew(m: dict, out: Path) -> None:
    """Into metrics ``m`` recomputed from a recording, the values of the metrics.json about
    to be written over that a recording cannot give back: its run's wall clock, health,
    transport, domain, start-up (a key the recomputation lacks, or a wall-clock figure it
    has only as NaN). What the recording gives is recomputed and wins."""
    import math

    try:
        before = json.loads(out.read_text())
    except (OSError, ValueError):
        return
    if not isinstance(before, dict):
        return
    for key in ("wall_time_s", "realtime_factor"):
        v = m.get(key)
        if key in before and (v is None or (isinstance(v, float) and math.isnan(v))):
            m[key] = before[key]
    for key, value in before.items():
        m.setdefault(key, value)


def plot(args) -> int:
    from ..analysis.plots import plot_run
    from ..errors import RunError

    try:
        paths = plot_run(args.dir, params_file=_params_file(args))
    except (ValueError, RunError, OSError) as exc:  # OSError: no such recording
        return _refused("plot", exc)
    for path in paths:
        print(f"figure: {path}")
    return 0


def compare(args) -> int:
    from ..errors import RunError
    from ..studies.compare import CompareFailed, unhealthy
    from ..studies.compare import compare as run_compare

    if why := _bad_run_inputs(args):  # before any of the three runs starts
        return _refused("compare", why)
    try:
        metrics = run_compare(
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


def scenarios(args) -> int:
    from ..running.scenarios import list_scenarios

    rows = list_scenarios()
    width = max(len(n) for n, _ in rows)
    for name, text in rows:
        print(f"{name:<{width}}  {text}")
    return 0


def params(args) -> int:
    from ..docs import parameter_table, update_readme

    if args.update:
        changed = update_readme(args.update)
        print(f"{args.update}: {'updated' if changed else 'already current'}")
    else:
        print(parameter_table())
    return 0


def sweep(args) -> int:
    from ..errors import RunError
    from ..studies.engines import engine_of
    from ..studies.sweep import FACTOR, MODE_AXIS, PROJECTIONS, cell_name, parse_axis
    from ..studies.sweep import sweep as run_sweep

    try:
        axes = [parse_axis(a) for a in args.axis]
        if args.factors is not None:
            axes.insert(0, parse_axis(f"{FACTOR}={args.factors}"))
        if not args.axis:  # the factor study: both projections unless one was fixed
            axes = axes or [parse_axis(f"{FACTOR}=1,3,10,30,50,100")]
            axes.append((MODE_AXIS, list(PROJECTIONS)))
        rows = run_sweep(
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
