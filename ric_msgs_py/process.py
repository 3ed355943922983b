"""How a node process starts and stops: rclpy without its own signal handlers, and
SIGINT/SIGTERM turned into a flag that the spin loop checks, so a stop never lands in
the middle of a callback or a message conversion."""

from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.signals import SignalHandlerOptions


class StopFlag:
    """Set by SIGINT or SIGTERM."""

    def __init__(self) -> None:
        self.signum = None
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._set)

    def _set(self, signum, frame) -> None:
        self.signum = signum

    def __bool__(self) -> bool:
        return self.signum is not None


def make_executor(context=None):
    """rclpy's EventsExecutor (callbacks dispatched from C++, several times cheaper per
    message than the SingleThreadedExecutor), or the SingleThreadedExecutor where this
    rclpy has none."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def run_node(make_node, spin_once, name: str, argv=None) -> int:
    """Create a node with ``make_node()`` and call ``spin_once(node, executor)`` until a
    stop signal. A :class:`~ric_msgs_py.params.ParameterConfigError` from ``make_node``
    ends the process with status 2 and a message naming the parameter."""
    from .params import ParameterConfigError

    argv = sys.argv if argv is None else argv
    stop = StopFlag()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            node = make_node()
        except ParameterConfigError as exc:
            print(f"{name}: invalid {exc}", file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        try:
            while not stop and rclpy.ok():
                spin_once(node, executor)
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0
