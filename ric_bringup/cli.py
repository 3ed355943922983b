"""The ``ric`` command."""

from __future__ import annotations

import argparse
import sys


def _bench(args) -> int:
    from . import bench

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
    b.add_argument("what", choices=["law"], help="law: one control step per mode and arm")
    b.add_argument("-n", type=int, default=3000, help="calls per row (default 3000)")
    b.set_defaults(func=_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
