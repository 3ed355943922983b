"""The arguments of each ``ric`` subcommand that ``ric`` parses itself: one function per
command, adding them to its (sub)parser; what each command does with them is
ric_bringup.cli.commands'. The commands that parse their own arguments (``ric sim``,
``ric study``, ``ric bench``, ...) are listed by ric_bringup.cli with their help alone."""

from __future__ import annotations

import argparse

SCENARIO_HELP = (
    "a scenario: a name of config/scenarios/ (ric scenarios lists them) or the "
    "path of a params file; default: the paper's crank"
)


def run_config(parser) -> None:
    """``--config`` and ``--scenario`` of the commands that run a scenario."""
    parser.add_argument(
        "--config",
        help="ROS 2 params file (default config/crank_task.yaml); "
        "with --scenario, layered over it: its values win",
    )
    parser.add_argument("--scenario", metavar="NAME|PATH", help=SCENARIO_HELP)


def recording_params(parser) -> None:
    what = (
        "for a recording that carries no parameters of its own (a bag recorded with "
        "ros2 bag record); a run's recording by ric run carries its own"
    )
    parser.add_argument("--scenario", metavar="NAME|PATH", help="the run's scenario, " + what)
    parser.add_argument("--config", help="the run's params file (over --scenario), " + what)


def run(p: argparse.ArgumentParser) -> None:
    """``ric run``."""
    run_config(p)
    p.add_argument(
        "--mode",
        choices=["conventional", "ric", "consistent"],
        help="controller mode (default: the config's)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--lockstep", action="store_true", help="deterministic lockstep (default)")
    g.add_argument("--realtime", action="store_true", help="simulate on the wall clock")
    p.add_argument(
        "--transport",
        choices=["ros", "inproc"],
        default="ros",
        help="ros: the two nodes as processes over DDS (default); inproc: their "
        "per-step code stepped in this process, lockstep, no DDS: the same "
        "states, commands and metrics, without the transport's cost",
    )
    p.add_argument(
        "--record",
        choices=["none", "metrics", "bag"],
        default="bag",
        help="what the run keeps in --out: bag (default: its rosbag2 bag, params.yaml, "
        "metrics.json), metrics (no bag: the metrics from the values the run held, by "
        "the same code) or none (no file: the summary only); in-process runs only",
    )
    p.add_argument(
        "--duration",
        type=float,
        help="simulated seconds (default: the scenario's ric_run.duration_s, else turn + 1 s)",
    )
    p.add_argument("--out", help="output folder (default runs/<time>-<mode>)")
    p.add_argument("--domain-id", type=int, help="ROS domain id (default: a free private one)")
    p.add_argument(
        "--namespace",
        default="",
        metavar="NAME",
        help="run both nodes in the ROS namespace NAME (/NAME/joint_states, "
        "/NAME/ric_controller/...), so that several arms share a domain",
    )
    p.add_argument(
        "--no-plot",
        "--no-plots",
        dest="no_plot",
        action="store_true",
        help="do not draw the figures nor the animation (ric plot draws them later)",
    )
    margin_run_options(p)
    p.add_argument(
        "--no-low-latency",
        action="store_true",
        help="let the CPUs enter deep idle states during the run (by default the "
        "run holds /dev/cpu_dma_latency at 0 where it may)",
    )
    h = p.add_argument_group(
        "run health",
        "limits past which the run counts as not healthy and ric run exits "
        "3 naming each; shares are of the run's steps (defaults per simulation mode: "
        "lockstep / realtime)",
    )
    from ..running.orchestrator import HEALTH_LIMITS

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
    fx = p.add_argument_group("live view")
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


def metrics(p: argparse.ArgumentParser) -> None:
    """``ric metrics RECORDING``."""
    p.add_argument("recording", help="a run's folder (a rosbag2 bag) or an MCAP file")
    p.add_argument("--out", help="where to write the metrics (default: beside it)")
    recording_params(p)


def plot(p: argparse.ArgumentParser) -> None:
    """``ric plot DIR``."""
    p.add_argument("dir", help="the run's folder (its rosbag2 bag, or an older run.mcap)")
    recording_params(p)


def compare(p: argparse.ArgumentParser) -> None:
    """``ric compare``."""
    p.add_argument("--out", default="runs/compare", help="output folder (runs/compare)")
    run_config(p)
    p.add_argument("--jobs", type=int, help="runs at a time (default: the number of cores)")
    p.add_argument(
        "--duration",
        type=float,
        help="simulated seconds per run (default: the scenario's ric_run.duration_s, "
        "else turn + 1 s)",
    )
    p.add_argument(
        "--no-margin",
        action="store_true",
        help="no stability margin after each run (stable is then the torque's signal rule)",
    )


def scenarios(p: argparse.ArgumentParser) -> None:
    """``ric scenarios``: no arguments."""


def params(p: argparse.ArgumentParser) -> None:
    """``ric params``."""
    p.add_argument(
        "--update", metavar="FILE", help="rewrite the table between the params markers of FILE"
    )


def sweep(p: argparse.ArgumentParser) -> None:
    """``ric sweep``."""
    p.add_argument("--out", default="runs/sweep", help="output folder (runs/sweep)")
    p.add_argument(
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
    p.add_argument(
        "--factors",
        help="shorthand for --axis factor=... (default without "
        "--axis: 1,3,10,30,50,100 for both projections)",
    )
    p.add_argument(
        "--unclamped",
        action="store_true",
        help="lift every torque clamp (torque_limits, effort_limits, "
        "max_torque_step) and the controller's guard in every run: a verdict the "
        "clamps cannot hide",
    )
    p.add_argument("--duration", type=float, help="simulated seconds per run")
    p.add_argument(
        "--margin",
        type=int,
        default=8,
        metavar="K",
        help="postures of each run's stability margin, which decides its verdict "
        "(default 8; 0: none, the verdict from the torque's signals)",
    )
    run_config(p)
    p.add_argument("--jobs", type=int, help="runs at a time (default: the number of cores)")
    from ..studies.engines import add_engine_options

    add_engine_options(p, out_default=None, jobs=False)  # --engine, --address, --transport


def margin(p: argparse.ArgumentParser) -> None:
    """``ric margin [RUN]``."""
    from ..analysis.margin import POSTURES

    p.add_argument("run", nargs="?", help="a run's folder (its params.yaml): its path")
    p.add_argument("--scenario", help="scenario name or params file (default: the paper's crank)")
    p.add_argument("--config", help="ROS 2 params file, over the scenario (or alone)")
    p.add_argument("--mode", choices=["conventional", "ric", "consistent"])
    p.add_argument("--duration", type=float, help="simulated seconds of the path")
    p.add_argument(
        "--postures",
        type=int,
        default=POSTURES,
        help=f"postures along the path (default {POSTURES})",
    )
    p.add_argument(
        "--out",
        help="folder of margin.json and margin.png "
        "(default: the run's folder, or runs/margin-<scenario>-<mode>)",
    )


def margin_run_options(p: argparse.ArgumentParser) -> None:
    """``ric run``'s margin options."""
    from ..analysis.margin_cli import RUN_POSTURES

    p.add_argument(
        "--no-margin",
        action="store_true",
        help="do not compute the stability margin along the path after the run "
        "(the verdict then comes from the torque's signals alone)",
    )
    p.add_argument(
        "--margin-postures",
        type=int,
        default=RUN_POSTURES,
        metavar="K",
        help=f"postures of the margin along the path (default {RUN_POSTURES})",
    )
