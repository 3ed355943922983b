"""The ``ric`` command: one table of its subcommands (:data:`COMMANDS`) and one way to
reach each: ``main`` looks the first argument up in the table. A command whose arguments
``ric`` parses has its arguments' function (:mod:`ric_bringup.cli.arguments`) and what it
does with them (:mod:`ric_bringup.cli.commands`); one that parses its own (a node,
``ric study``, ``ric scenario``, ``ric bench``: the benchmark lab's, loaded from the source
checkout) is handed every argument after its name."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable
from dataclasses import dataclass

from . import arguments


@dataclass(frozen=True)
class Command:
    """A ``ric`` subcommand.

    Attributes:
        help: its line in ``ric --help``.
        does: ``"module:function"`` of what it does, imported when it runs (``ric sim``
            loads the simulator node, nothing of the rest): ``function(args) -> int``
            with the parsed ``args`` when ``arguments`` is given, else
            ``function(argv) -> int`` with the arguments after the command's name.
        arguments: adds its arguments to its subparser; None: the command parses its own.
        node: the program name a node's ``main`` takes first in its ``argv`` (None: not
            a node).
    """

    help: str
    does: str
    arguments: Callable[[argparse.ArgumentParser], None] | None = None
    node: str | None = None


COMMANDS: dict[str, Command] = {
    "run": Command(
        "run a scenario (default: the paper's crank) headless and write its metrics",
        "ric_bringup.cli.commands:run",
        arguments.run,
    ),
    "metrics": Command(
        "compute a run's metrics from its recording alone",
        "ric_bringup.cli.commands:metrics",
        arguments.metrics,
    ),
    "plot": Command(
        "draw the figures of a run from its recording",
        "ric_bringup.cli.commands:plot",
        arguments.plot,
    ),
    "compare": Command(
        "run conventional, ric and consistent; one figure and a table",
        "ric_bringup.cli.commands:compare",
        arguments.compare,
    ),
    "scenarios": Command(
        "list the scenarios of config/scenarios/, one line each (ric run --scenario NAME)",
        "ric_bringup.cli.commands:scenarios",
        arguments.scenarios,
    ),
    "params": Command(
        "print the table of every node parameter (Markdown)",
        "ric_bringup.cli.commands:params",
        arguments.params,
    ),
    "sweep": Command(
        "one lockstep run per cell of a grid of parameter "
        "values (default: the joint impedance of joints 1 and "
        "4 scaled, both projections): table, figure, verdicts",
        "ric_bringup.cli.commands:sweep",
        arguments.sweep,
    ),
    "margin": Command(
        "the stability margin of the sampled loop at postures along a scenario's "
        "path (or a recorded run's): per posture, the weakest, a figure",
        "ric_bringup.analysis.margin_cli:cli",
        arguments.margin,
    ),
    # commands whose arguments are their own: main hands them over before parsing
    "sim": Command(
        "run the simulator node alone (arguments after 'sim' "
        "go to the node, e.g. --ros-args --params-file F; "
        "--help: its parameters)",
        "ric_sim.node:main",
        node="ric_sim",
    ),
    "controller": Command(
        "run the controller node alone (arguments after "
        "'controller' go to the node; --help: its "
        "parameters)",
        "ric_controller.node:main",
        node="ric_controller",
    ),
    "state-publisher": Command(
        "robot_state_publisher's job for any URDF: /tf, /tf_static and "
        "/robot_description from /joint_states (arguments after "
        "'state-publisher' go to the node; --help: its parameters)",
        "ric_state_publisher.node:main",
        node="ric_state_publisher",
    ),
    "bench": Command(
        "print benchmark figures (the benchmark lab of a source checkout; ric bench --help)",
        "ric_bringup.cli.commands:bench",
    ),
    "study": Command(
        "a table of runs over grids and random samples of node "
        "parameters, on local processes or Ray (ric study --help)",
        "ric_bringup.studies.study:main",
    ),
    "tune": Command(
        "search the gains that minimise an objective under "
        "constraints, in rounds of study runs (ric tune --help)",
        "ric_bringup.studies.tune:main",
    ),
    "scenario": Command(
        "ric scenario new --urdf PATH --ee LINK: write a scenario file for an arm, "
        "its posture and gains derived from the URDF (ric scenario new --help)",
        "ric_bringup.studies.scenario_new:main",
    ),
}


def _function(does: str) -> Callable:
    module, name = does.split(":")
    return getattr(importlib.import_module(module), name)


def build_parser() -> argparse.ArgumentParser:
    """``ric``'s parser: a subparser per command of :data:`COMMANDS` (those that parse
    their own arguments without any, not even ``--help``)."""
    p = argparse.ArgumentParser(prog="ric", description="Redundant Impedance Control on ROS 2")
    sub = p.add_subparsers(dest="command", required=True)
    for name, command in COMMANDS.items():
        sp = sub.add_parser(name, help=command.help, add_help=command.arguments is not None)
        if command.arguments is not None:
            command.arguments(sp)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = COMMANDS.get(argv[0]) if argv else None
    if command is not None and command.arguments is None:  # everything after its name is its
        rest = argv[1:] if command.node is None else [command.node, *argv[1:]]
        return _function(command.does)(rest)
    args = build_parser().parse_args(argv)  # exits on --help or a bad argument
    return _function(COMMANDS[args.command].does)(args)
