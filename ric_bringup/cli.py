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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ric", description="Redundant Impedance Control on ROS 2")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="print benchmark figures")
    b.add_argument("what", choices=["law", "world"],
                   help="law: one control step per mode and arm; world: pybullet steps/s")
    b.add_argument("-n", type=int, default=3000, help="calls per row (default 3000)")
    b.set_defaults(func=_bench)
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
