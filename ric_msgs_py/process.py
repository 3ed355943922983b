"""How a node process runs: rclpy without its own signal handlers and SIGINT/SIGTERM
turned into a flag that the loop checks (a stop never lands in the middle of a callback or
a message conversion); the control path on a wait set of its own (:class:`ControlInputs`)
beside an executor thread (:func:`run_control_node`); optional SCHED_FIFO and CPU."""

from __future__ import annotations

import gc
import os
import signal
import sys

import rclpy
from rclpy.signals import SignalHandlerOptions

from .dds import use_project_profile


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


class ControlInputs:
    """The topics of a node's control path, taken by the node's own thread instead of the
    executor: one wait set over their subscriptions, and ``take`` straight from rcl.

    Why: on this machine an rclpy executor costs a wake-up and a callback dispatch per
    message, a good share of a 1 kHz budget. The subscriptions belong to the node (they
    show on the ROS graph like any other) but are not registered with it, so the executor
    that serves the node's parameters, services and timers never takes their messages.
    This is the rcl wait set that ``rclpy.wait_for_message`` itself uses.
    """

    def __init__(self, node, topics, raw: bool = False) -> None:
        """``topics``: sequence of (message class, topic, QoSProfile); ``raw``: take
        serialized bytes (see :mod:`ric_msgs_py.cdr`) instead of message objects."""
        self._raw = raw
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type

        self._subs = []
        self._types = []
        try:
            for msg_type, topic, qos in topics:
                check_is_valid_msg_type(msg_type)
                with node.handle:
                    self._subs.append(
                        _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
                    )
                self._types.append(msg_type)
            self._wait_set = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, node.context.handle)
            self._pointers = [s.pointer for s in self._subs]
        except Exception:
            self.destroy()
            raise

    def wait(self, timeout_s: float, topics=None) -> list[int]:
        """Block (without the GIL) until a message is there or ``timeout_s`` passed; the
        indices of the topics that have messages waiting. ``topics``: the indices to wait
        on (default: all); a message on another topic does not end the wait, and a take
        still finds it."""
        ws = self._wait_set
        ws.clear_entities()
        for i in range(len(self._subs)) if topics is None else topics:
            ws.add_subscription(self._subs[i])
        ws.wait(max(0, int(timeout_s * 1e9)))
        ready = ws.get_ready_entities("subscription")
        return [i for i, p in enumerate(self._pointers) if p in ready] if ready else []

    def take(self, index: int):
        """The oldest message (or its bytes) waiting on topic ``index``, or None."""
        got = self._subs[index].take_message(self._types[index], self._raw)
        return None if got is None else got[0]

    def destroy(self) -> None:
        """Release the wait set first (it holds the subscriptions), then the
        subscriptions (they hold the node): the node can only go after both."""
        ws, self._wait_set = getattr(self, "_wait_set", None), None
        if ws is not None:
            ws.clear_entities()
            ws.destroy_when_not_in_use()
        subs, self._subs = self._subs, []
        for s in subs:
            s.destroy_when_not_in_use()


def locked(lock, fn):
    """``fn`` wrapped to run holding ``lock`` (for executor callbacks that change what
    the control path uses)."""

    def call(*args):
        with lock:
            return fn(*args)

    return call


def set_realtime_priority(logger, priority: int) -> bool:
    """SCHED_FIFO at ``priority`` for every thread the process has now (the control path
    and the DDS threads that deliver its messages); threads started later inherit it."""
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        logger.warning(
            f"rt_priority {priority}: the kernel refused SCHED_FIFO ({exc}); "
            "running with the normal scheduler"
        )
        return False
    logger.info(f"control path and DDS threads at SCHED_FIFO priority {priority}")
    return True


def pin_to_cpu(logger, cpu: int) -> bool:
    """Run every thread the process has now on CPU ``cpu`` only; threads started later
    inherit it. Why: each node on a CPU of its own keeps its caches and is never woken on
    (or migrated to) the CPU where the other node is working."""
    try:
        for tid in os.listdir("/proc/self/task"):
            try:
                os.sched_setaffinity(int(tid), {cpu})
            except ProcessLookupError:  # a thread that ended meanwhile
                pass
    except OSError as exc:
        logger.warning(
            f"cpu {cpu}: the kernel refused to run the node there ({exc}); running on any CPU"
        )
        return False
    logger.info(f"control path and DDS threads on CPU {cpu}")
    return True


def apply_schedule(logger, rt_priority: int = 0, cpu: int = -1) -> None:
    """The process on CPU ``cpu`` (if >= 0) and at SCHED_FIFO ``rt_priority`` (if > 0),
    as the ``cpu`` and ``rt_priority`` parameters ask; a refusal is a warning."""
    if cpu >= 0:
        pin_to_cpu(logger, cpu)
    if rt_priority > 0:
        set_realtime_priority(logger, rt_priority)


def wants_help(argv) -> bool:
    """Whether ``-h``/``--help`` is among the program's own arguments (``argv[1:]``
    outside ``--ros-args ... [--]``, which are ROS's)."""
    ros = False
    for arg in argv[1:]:
        if arg == "--ros-args":
            ros = True
        elif arg == "--" and ros:
            ros = False
        elif not ros and arg in ("-h", "--help"):
            return True
    return False


# Set by the orchestrator to its own pid for the nodes it starts (see exit_with_parent).
PARENT_ENV = "RIC_PARENT_PID"


def exit_with_parent() -> None:
    """A node started by ``ric run`` ends with it: if RIC_PARENT_PID names this process's
    parent, the kernel sends SIGTERM when the parent dies (PR_SET_PDEATHSIG), so an
    orchestrator killed outright (SIGKILL, a crash) leaves no node running. A node
    started by hand is left alone."""
    import ctypes
    import signal

    parent = os.environ.get(PARENT_ENV)
    if parent is None or not parent.isdigit():
        return
    libc = ctypes.CDLL(None, use_errno=True)
    PR_SET_PDEATHSIG = 1
    libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != int(parent):  # the parent died before the request took
        os.kill(os.getpid(), signal.SIGTERM)


def run_control_node(make_node, name: str, argv=None, specs=None, summary: str = "") -> int:
    """Create a node with ``make_node()`` and run it until SIGINT/SIGTERM: the node's
    ``control_turn()`` in the main thread (its control path), an EventsExecutor in a
    second thread for everything else (parameters, services, timers). Executor callbacks
    that change the node's state take ``node.lock``, so a parameter change lands between
    two control steps, never inside one. A :class:`~ric_msgs_py.params.ParameterConfigError`
    from ``make_node`` ends the process with status 2 and a message naming the parameter.

    With ``-h``/``--help`` (see :func:`wants_help`) it prints the node's usage, ``summary``
    and the table of ``specs()`` (its ParamSpecs) and returns 0, starting nothing: no
    rclpy.init, no node."""
    import threading

    from .params import ParameterConfigError, usage_text

    argv = sys.argv if argv is None else argv
    if wants_help(argv):
        print(usage_text(name, summary, specs() if specs is not None else ()))
        return 0
    stop = StopFlag()
    exit_with_parent()
    use_project_profile(os.environ)  # also for a node started by hand
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            node = make_node()
        except ParameterConfigError as exc:
            print(f"{name}: invalid {exc}", file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        done = threading.Event()

        params = getattr(node, "params", {})
        apply_schedule(
            node.get_logger(), int(params.get("rt_priority", 0)), int(params.get("cpu", -1))
        )

        # The executor thread keeps the priority too: it takes the GIL now and then, and
        # preempted while holding it, it would hold up the control path.
        def serve() -> None:
            while not done.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)

        server = threading.Thread(target=serve, name=f"{name}-executor", daemon=True)
        # Everything built so far (modules, model, world) lives as long as the process:
        # out of the collector's sight, a full collection no longer walks it, which
        # would stall the control path for tens of milliseconds now and then.
        gc.collect()
        gc.freeze()
        # The executor thread takes the GIL now and then (a parameter request, the 1 Hz
        # diagnostics): hand it back within 0.2 ms instead of Python's 5 ms.
        sys.setswitchinterval(2e-4)
        server.start()
        try:
            while not stop and rclpy.ok():
                node.control_turn()
        finally:
            done.set()
            server.join(timeout=2.0)
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0
