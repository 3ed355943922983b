"""``ric bench``: the benchmark lab's command (figures of this machine, never timed tests),
with its own options as ``ric study`` has (``ric bench --help``). The lab lives in the source
checkout beside the product's packages, not in the installed package: ``ric`` finds it there
(:func:`ric_bringup.cli.main`). What each bench does and prints is
:mod:`ric_lab.bench.report`'s."""

from __future__ import annotations

import argparse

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


def main(argv: list[str]) -> int:
    """``ric bench ARGS``: run the bench ``argv`` names and print its figures."""
    from .bench.report import bench

    return bench(build_parser().parse_args(argv))
