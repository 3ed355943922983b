"""The ``ric`` command."""

from __future__ import annotations

import argparse
import sys


def _bench(args) -> int:
    from . import bench

    if args.what == "world":
        rows = bench.bench_world(args.n)
        for r in rows:
            print(f"{r['case']:<28} {r['steps_per_s']:>10.0f} steps/s")
        print(f"wrote {bench.write_results('world', rows)}")
    if args.what == "law":
        print("one control step (model + law), "
              f"{args.n} calls per row; machine: {bench.machine()}", flush=True)
        rows = bench.bench_law(args.n)
        bench.print_table(rows)
        print(f"wrote {bench.write_results('law', rows)}")
    return 0


def _run(args) -> int:
    from .run import Interrupted, RunError, format_summary, run

    tty = sys.stdout.isatty()

    def progress(t, crank, target):
        line = f"  t = {t:6.3f} s   crank {crank:7.2f} deg   target {target:7.2f} deg"
        print("\r" + line if tty else line, end="" if tty else "\n", flush=True)

    sim_mode = "realtime" if args.realtime else "lockstep"
    print(f"ric run: {args.mode or 'mode from ' + str(args.config or 'config/crank_task.yaml')}"
          f", {sim_mode}", flush=True)
    def ready(system):
        print(f"nodes up in ROS domain {system.domain_id} (discovery: this machine only); "
              f"logs in {system.out}", flush=True)

    try:
        m = run(config=args.config, mode=args.mode, lockstep=not args.realtime,
                duration=args.duration, out=args.out, domain_id=args.domain_id,
                progress=progress, on_ready=ready)
    except Interrupted as exc:
        print(f"\nric run: {exc}; nodes stopped", file=sys.stderr)
        return 130
    except RunError as exc:
        print(f"\nric run: {exc}", file=sys.stderr)
        return 1
    if tty:
        print()
    print(format_summary(m))
    print(f"metrics: {m['out']}/metrics.json")
    return 0


def _params(args) -> int:
    from .docs import parameter_table, update_readme

    if args.update:
        changed = update_readme(args.update)
        print(f"{args.update}: {'updated' if changed else 'already current'}")
    else:
        print(parameter_table())
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ric", description="Redundant Impedance Control on ROS 2")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="print benchmark figures")
    b.add_argument("what", choices=["law", "world"],
                   help="law: one control step per mode and arm; world: pybullet steps/s")
    b.add_argument("-n", type=int, default=3000, help="calls per row (default 3000)")
    b.set_defaults(func=_bench)
    r = sub.add_parser("run", help="run the crank experiment headless and write its metrics")
    r.add_argument("--config", help="ROS 2 params file (default config/crank_task.yaml)")
    r.add_argument("--mode", choices=["conventional", "ric", "consistent"],
                   help="controller mode (default: the config's)")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--lockstep", action="store_true", help="deterministic lockstep (default)")
    g.add_argument("--realtime", action="store_true", help="simulate on the wall clock")
    r.add_argument("--duration", type=float, help="simulated seconds (default: turn + 1 s)")
    r.add_argument("--out", help="output folder (default runs/<time>-<mode>)")
    r.add_argument("--domain-id", type=int, help="ROS domain id (default: a free private one)")
    r.set_defaults(func=_run)
    p_ = sub.add_parser("params", help="print the table of every node parameter (Markdown)")
    p_.add_argument("--update", metavar="FILE",
                    help="rewrite the table between the params markers of FILE")
    p_.set_defaults(func=_params)
    s = sub.add_parser("sim", help="run the simulator node alone (arguments after 'sim' "
                                   "go to the node, e.g. --ros-args --params-file F)",
                       add_help=False)
    s.set_defaults(func=None)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "sim":  # everything after 'sim' belongs to the node
        from ric_sim.node import main as sim_main

        return sim_main(["ric_sim", *argv[1:]])
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
