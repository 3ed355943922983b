"""The orchestrator: start ``ric_sim`` and ``ric_controller`` as OS processes, watch them,
collect what they publish, stop them, and return what the run left (:class:`RunResult`:
its recording and the facts of the run); its metrics are the analysis zone's
(:mod:`ric_bringup.analysis.run_metrics`, which :func:`ric_bringup.run` calls).

Plain Python (no launch). Every process runs in a private ROS domain with discovery
limited to this machine. Use it from Python::

    from ric_bringup import run
    metrics = run(mode="ric", lockstep=True, duration=3.0, out="runs/ric")

or from the shell as ``ric run``.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..config import (  # noqa: F401 (API)
    _set,
    check_namespace,
    in_namespace,
    load_config,
    namespace_args,
    node_params,
)
from ..errors import Interrupted, NodeCrashed, RunError, SetupRefused  # noqa: F401 (API)
from .rosenv import reserve_domain, ros_environment
from .scenarios import prepare_config, run_params, target_send_s  # noqa: F401 (API)
from .shm import owned_by, remove_groups

NODES = ("ric_sim", "ric_controller")
TRANSPORTS = ("ros", "inproc")
STOP_TIMEOUT_S = 5.0
READY_TIMEOUT_S = 60.0


class _Processes:
    """The node processes of one run."""

    def __init__(
        self, out: Path, env: dict, params_file: Path, ros_args: list[str] | None = None
    ) -> None:
        self.out, self.env, self.params_file = out, env, params_file
        self.ros_args = list(ros_args or [])
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        # the Fast DDS groups in /dev/shm the nodes (and this process's monitor) owned
        self.shm_groups: set[str] = set()

    def note_shm(self) -> None:
        """Note the Fast DDS files the living nodes and this process own now: once they are
        gone, nothing else says which files were theirs (the names carry no pid)."""
        pids = [p.pid for p in self.procs.values() if p.poll() is None] + [os.getpid()]
        self.shm_groups |= owned_by(pids)

    def remove_shm(self) -> None:
        """Remove the noted Fast DDS files no process owns any more (those a killed node
        left, and the ports its peers could not remove since it never closed them)."""
        remove_groups(self.shm_groups)

    def start(self, node: str) -> None:
        log = self.out / f"{node}.log"
        self.logs[node] = log
        with open(log, "wb") as f:
            # A session of its own: a Ctrl-C on the terminal reaches the orchestrator,
            # which stops the nodes in order.
            # No log files of ROS's own (~/.ros/log): what a node logs is in this log and,
            # through /rosout, in the recording.
            from ric_msgs_py.process import PARENT_ENV

            self.procs[node] = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    node,
                    "--ros-args",
                    "--params-file",
                    str(self.params_file),
                    *self.ros_args,
                    "--disable-external-lib-logs",
                ],
                env={**self.env, PARENT_ENV: str(os.getpid())},
                stdout=f,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )

    def exited(self) -> list[tuple[str, int]]:
        return [(n, p.returncode) for n, p in self.procs.items() if p.poll() is not None]

    def stop(self) -> dict[str, int]:
        """SIGINT to every node still running, then SIGTERM, then SIGKILL, by PID."""
        codes = {}
        for sig, wait in (
            (signal.SIGINT, STOP_TIMEOUT_S),
            (signal.SIGTERM, 2.0),
            (signal.SIGKILL, 2.0),
        ):
            alive = [p for p in self.procs.values() if p.poll() is None]
            for p in alive:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass
            end = time.monotonic() + wait
            for p in alive:
                try:
                    p.wait(timeout=max(0.0, end - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for n, p in self.procs.items():
            codes[n] = p.wait()
        return codes


def node_cpus() -> dict:
    """A CPU of its own for each node (``cpu`` parameters, {node: {"cpu": n}}): the first
    two CPUs this process may run on; empty with fewer than two."""
    import ric_msgs_py as contract

    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return {}
    return {contract.CONTROLLER_NODE: {"cpu": cpus[0]}, contract.SIM_NODE: {"cpu": cpus[1]}}


class System:
    """Both nodes running as processes, watched by a :class:`Monitor` — a context manager.

    ``with System(cfg, out) as system:`` starts the nodes, waits until they are on the ROS
    graph, and on exit stops them (SIGINT, then SIGTERM, then SIGKILL, by PID), releases
    the domain and removes the Fast DDS files in /dev/shm that its processes owned and
    left (a killed node's, by the pid that held their locks).
    """

    def __init__(
        self,
        cfg: dict,
        out: str | Path,
        domain_id: int | None = None,
        ready_timeout: float = READY_TIMEOUT_S,
        record: dict | None = None,
        keep: bool = True,
        monitor_topics=None,
        low_latency: bool = True,
        foxglove: tuple[str, int] | None = None,
        namespace: str = "",
        config=None,
    ) -> None:
        """``config``: the run's resolved configuration of ``cfg``
        (:class:`~ric_bringup.running.run_config.RunConfig`; None: resolved here), written
        into ``out`` as config.yaml and what the recording's transforms and the live /tf
        are made from; ``record``: write every topic, and the transforms of the arm and
        the crank, into ``out`` as a rosbag2 bag with this metadata (None: no recording);
        ``foxglove``: (host, port) of a live Foxglove server fed with the same (None: none);
        ``namespace``: the nodes' ROS namespace ("" for none); ``keep``: also keep every
        message in memory (``monitor.raw``);
        ``monitor_topics``: what the monitor subscribes to (default: everything recorded);
        ``low_latency``: keep the CPUs out of deep idle states while the system runs
        (:mod:`ric_bringup.running.lowlatency`; ``self.low_latency.active`` says if it took);
        ``namespace``: both nodes in it (``--ros-args -r __ns:=...``), watched there."""
        from .lowlatency import LowLatencyIdle

        self.low_latency = LowLatencyIdle(low_latency)
        self.monitor_topics = monitor_topics
        self.cfg = cfg
        self.record, self.keep = record, keep
        # the run's folder is the bag: metadata.yaml and <folder>_0.mcap beside the rest
        self.recording = Path(out) if record is not None else None
        self.foxglove = foxglove
        self.view = None
        self.out = Path(out)
        if record is not None:
            from ..record.bag import refuse_existing_bag

            refuse_existing_bag(self.out)  # before a file of this run is written there
        self.out.mkdir(parents=True, exist_ok=True)
        self.namespace = check_namespace(namespace)
        from .run_config import write_resolved

        # the values both nodes start with, for whatever reads the run afterwards; None
        # for a file a node would refuse: the node says why as it starts
        if config is None:
            config = write_resolved(cfg, self.out)
        else:
            config.write(self.out)
        self.config = config
        # callable(system): called once the nodes are up and data flows, before t = 0
        self.on_ready = None
        ctl = config.controller if config is not None else None
        self.command_topic = (
            ctl["command_topic"]
            if ctl is not None and ctl["command_interface"] == "forward_effort"
            else None
        )
        from ..record.live_tf import NODE as TF_NODE
        from ..record.live_tf import state_publisher_params, tf_available

        # the live /tf (a state publisher node), where tf2_msgs is installed
        self.nodes = (*NODES, TF_NODE) if tf_available() and config is not None else NODES
        if TF_NODE in self.nodes:
            tf_params = state_publisher_params(config, self.namespace)
            cfg = {**cfg, TF_NODE: {"ros__parameters": tf_params}}
        self.params_file = self.out / "params.yaml"
        self.params_file.write_text(
            yaml.safe_dump(in_namespace(cfg, self.namespace), sort_keys=False)
        )
        self._domain = domain_id
        self.ready_timeout = ready_timeout
        self.exit_codes: dict[str, int] = {}

    def __enter__(self) -> System:
        from ..record.monitor import Monitor

        self.reservation = reserve_domain(self._domain)
        self.domain_id = self.reservation.domain_id
        self.env = ros_environment(self.domain_id)
        self.procs = _Processes(
            self.out, self.env, self.params_file, namespace_args(self.namespace)
        )
        self.signals = _SignalCatcher()
        self.low_latency.__enter__()
        self.low_latency_held = self.low_latency.active
        try:
            recorder = self._recorder()
            self.monitor = Monitor(
                self.domain_id,
                recorder,
                self.keep,
                self.monitor_topics,
                self.namespace,
                self.command_topic,
                live_tf=len(self.nodes) > len(NODES),
            )
            for node in self.nodes:
                self.procs.start(node)
            self._wait_ready()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _recorder(self):
        """The bag (with the arm's transforms) and, if asked for, the live view."""
        if self.recording is None:
            return None
        from ..record.recorders import make_recorder

        recorder, self.view = make_recorder(
            self.cfg,
            self.config,
            self.recording,
            self.record,
            self.foxglove,
            live_tf=len(self.nodes) > len(NODES),  # the live /tf is recorded as it comes
            namespace=self.namespace,
        )
        return recorder

    def _wait_ready(self) -> None:
        """Both nodes on the graph and data flowing on every topic (the simulator holds
        at t = 0 meanwhile); then start the simulation."""
        end = time.monotonic() + self.ready_timeout
        while time.monotonic() < end:
            self.check()
            self.monitor.spin(0.05)
            self.procs.note_shm()  # a node that dies at start-up leaves files too
            if self.monitor.graph_ready() and self.monitor.data_flows():
                try:
                    if len(self.nodes) > len(NODES):  # the live /tf: the simulator's crank
                        from ..record.live_tf import sync_crank

                        sync_crank(self.monitor, self.namespace)
                    if self.on_ready is not None:  # before t = 0: a listener it adds sees it
                        self.on_ready(self)
                    self.monitor.start_simulation()
                except RuntimeError as exc:
                    raise RunError(f"{exc}; logs in {self.out}") from None
                return
        raise RunError(
            f"the nodes did not appear on the ROS graph within "
            f"{self.ready_timeout:.0f} s; logs in {self.out}"
        )

    def pid(self, node: str) -> int:
        return self.procs.procs[node].pid

    def check(self) -> None:
        """Raise if a node has exited or a stop signal arrived."""
        self.signals.check()
        for node, code in self.procs.exited():
            raise NodeCrashed(node, code, self.procs.logs[node], self.monitor.sim_time)

    def __exit__(self, *exc) -> None:
        try:
            if hasattr(self, "procs"):
                self.procs.note_shm()
                self.exit_codes = self.procs.stop()
            if hasattr(self, "monitor"):
                self.monitor.spin(0.05)
                self.series = self.monitor.series() if self.keep else None
                self.monitor.close()
                if self.monitor.recorder is not None:
                    self.monitor.recorder.close()
        finally:
            self.low_latency.close()
            self.signals.restore()
            if hasattr(self, "procs"):
                self.procs.remove_shm()
            # the domain last: a run that takes it next opens ports of the same numbers
            self.reservation.release()
            (self.out / "exit_codes.json").write_text(json.dumps(self.exit_codes))


# What a healthy run stays within, per simulation mode: {limit: {sim mode: value}}.
# Shares are of the run's steps. Lockstep misses no deadline: a missed one applied the
# fallback, and the run is no longer the deterministic one. Realtime at 1 kHz misses 1-2 %
# of its deadlines on this 2-core machine at rest (0.8-2.3 % in docs/performance.md, "The
# loop over ROS 2 and the realtime mode"); a broken run (a controller that answers
# nothing, or hangs) misses most and is braked by the watchdog.
HEALTH_LIMITS = {
    "max_missed_deadline_share": {"lockstep": 0.0, "realtime": 0.30},
    "max_watchdog_share": {"lockstep": 0.0, "realtime": 0.01},
    "max_skipped_state_share": {"lockstep": 0.10, "realtime": 0.30},
    "min_answered_state_share": {"lockstep": 0.90, "realtime": 0.50},
    "max_rejected_input_share": {"lockstep": 0.01, "realtime": 0.01},
    "min_realtime_factor": {"lockstep": 0.0, "realtime": 0.5},
}


def health_limits(sim_mode: str, overrides: dict | None = None) -> dict:
    """The limits a run in ``sim_mode`` is held to: :data:`HEALTH_LIMITS`, with
    ``overrides`` ({limit: value}) in place of the defaults."""
    unknown = set(overrides or {}) - set(HEALTH_LIMITS)
    if unknown:
        raise ValueError(f"unknown health limits {sorted(unknown)}; known: {sorted(HEALTH_LIMITS)}")
    return {
        name: float((overrides or {}).get(name, by_mode[sim_mode]))
        for name, by_mode in HEALTH_LIMITS.items()
    }


@dataclass(frozen=True)
class RunResult:
    """What a run leaves for its analysis (:func:`ric_bringup.analysis.run_metrics.run_metrics`
    computes the metrics from it): where it recorded, and the facts of the run itself that
    no recording holds."""

    cfg: dict  # the params file the run ran, prepared ({node: {"ros__parameters": ...}})
    recording: Path | None  # the bag folder (None: an in-process run that kept no bag)
    duration: float  # simulated seconds the run was to advance
    complete: bool  # everything the nodes published arrived before the end
    wall_s: float  # wall time of the run from t = 0 [s]
    startup_s: float  # wall time before t = 0 (the nodes' start, discovery) [s]
    low_latency: bool  # the CPUs were held out of deep idle states
    domain_id: int | None  # the ROS domain (None: in-process)
    out: Path  # the run's folder
    diagnostics: dict  # the nodes' last /diagnostics, {status name: {key: value}}
    limits: dict  # the health limits it is held to (:func:`health_limits`)
    transport: str  # ``ros`` or ``inproc``
    memory: object = None  # an in-process run's values (:class:`.inproc_memory.MemoryRecording`)
    write: bool = True  # its metrics go to files in ``out`` (``keep`` not ``none``)


def execute(
    config: str | Path | None = None,
    mode: str | None = None,
    lockstep: bool = True,
    duration: float | None = None,
    out: str | Path | None = None,
    params: dict | None = None,
    domain_id: int | None = None,
    progress=None,
    ready_timeout: float = READY_TIMEOUT_S,
    on_ready=None,
    low_latency: bool = True,
    limits: dict | None = None,
    foxglove: tuple[str, int] | None = None,
    namespace: str = "",
    transport: str = "ros",
    scenario: str | Path | None = None,
    on_warning=None,
    keep: str = "bag",
) -> RunResult:
    """Run the crank experiment once and return what it left (:class:`RunResult`); its
    metrics: :func:`ric_bringup.run`, which takes these arguments too.

    Args:
        config: ROS 2 params file (default ``config/crank_task.yaml``); with
            ``scenario``, layered over the scenario's file (its values win).
        scenario: a scenario's name (``config/scenarios/<name>.yaml``) or params file;
            its ``ric_run`` section may set the duration (:mod:`.scenarios`).
        mode: controller mode (``conventional``, ``ric``, ``consistent``); None: the file's.
        lockstep: lockstep (deterministic) or realtime simulation.
        duration: simulated seconds; None: the scenario's ``ric_run.duration_s``, else
            the turn plus 1 s to settle.
        out: output folder (created); None: ``runs/<time>-<mode>``.
        params: extra parameters, {node: {name: value}} (dotted names for groups).
        domain_id: ROS domain id; None: a free private one.
        progress: callable(sim_time, crank_deg, target_deg) called about twice a second.
        on_ready: callable(system) called once the nodes are up, before t = 0.
        low_latency: keep the CPUs out of deep idle states during the run (see
            :mod:`ric_bringup.running.lowlatency`; ``metrics["low_latency_idle"]`` says if it took).
        limits: health limits in place of :data:`HEALTH_LIMITS`' defaults ({limit:
            value}), over the params file's ``ric_run.health.<limit>`` values;
            ``metrics["healthy"]`` is False, and ``metrics["health_problems"]`` names
            each, when the run breaks one.
        foxglove: (host, port) to serve the running system to the Foxglove app on
            (:mod:`ric_bringup.record.foxglove_view`); None: no live view.
        namespace: run both nodes in this ROS namespace ("/left": /left/joint_states,
            /left/ric_controller/...), so that several systems share a domain.
        transport: ``ros`` (the two nodes as processes, over DDS) or ``inproc`` (their
            per-step code stepped in this process, lockstep only: :mod:`.inproc`; the
            same states, commands and metrics; ``domain_id``, ``ready_timeout``,
            ``on_ready`` and ``low_latency`` do not apply).
        on_warning: callable(text) called with each warning of the set-up (both nodes'
            checks, made before either starts: ric_controller.setup_checks, the
            simulator's friction step).
        keep: what the run leaves in ``out``: ``bag`` (its rosbag2 bag, ``params.yaml``,
            ``metrics.json``), ``metrics`` (no bag: the metrics computed from the values the
            run held) or ``none`` (no file: the metrics are only returned); in-process
            only, a ROS run records its bag.
    Raises:
        SetupRefused: a parameter either node would refuse (nothing started).
        NodeCrashed: a node exited during the run (the other one is stopped first).
        Interrupted: SIGINT/SIGTERM arrived (the nodes are stopped first).
        RunError: the nodes did not come up.
    """
    if transport not in TRANSPORTS:
        raise ValueError(f"transport must be one of {TRANSPORTS}, got {transport!r}")
    if transport == "inproc" and not lockstep:
        raise ValueError("an in-process run is lockstep: realtime needs the ROS transport")
    if keep != "bag" and transport != "inproc":
        raise ValueError(f"record {keep!r} is for an in-process run: a ROS run records its bag")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration {duration}: simulated seconds, a finite number above 0")
    cfg = prepare_config(config, mode, lockstep, params, scenario)
    section = run_params(cfg)
    try:  # the params file's ric_run.health.<limit>, then the caller's over them
        limits = health_limits(
            "lockstep" if lockstep else "realtime", {**section["health"], **(limits or {})}
        )
    except ValueError as exc:
        raise RunError(f"ric_run.health: {exc}") from None
    from ric_msgs_py.params import ParameterConfigError

    from .inproc import check_setup
    from .run_config import resolve

    try:  # the configuration both nodes start with, resolved once for the whole run
        resolved = resolve(cfg)
    except ParameterConfigError:  # a value a node refuses: refused in the nodes' words
        check_setup(cfg)  # (raises SetupRefused)
        raise
    ctl = resolved.controller
    mode = ctl["mode"]
    if duration is None:
        duration = section["duration_s"] or (
            ctl["trajectory.start_s"] + ctl["trajectory.t_f"] + 1.0
        )
    _set(cfg, "ric_sim", "stop_at_s", float(duration))
    resolved = resolved.given_to("ric_sim", {"stop_at_s": float(duration)})
    out = Path(out or Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{mode}")
    wall0 = time.monotonic()
    record = {
        "duration_s": float(duration),
        "mode": mode,
        "sim_mode": "lockstep" if lockstep else "realtime",
        "transport": transport,
    }

    if transport == "inproc":
        from .inproc import run_inproc

        r = run_inproc(
            cfg, float(duration), out, record, progress, on_warning, keep, config=resolved
        )
        return RunResult(
            cfg=cfg,
            recording=r["recording"],
            duration=duration,
            complete=True,
            wall_s=r["wall_s"],
            startup_s=r["startup_s"],
            low_latency=False,
            domain_id=None,
            out=out,
            diagnostics=r["diagnostics"],
            limits=limits,
            transport=transport,
            memory=r["memory"],  # the metrics from the values it held, its bag or not
            write=keep != "none",
        )
    from .inproc import check_setup

    # both nodes' checks of the set-up, here before either starts: a refusal raises
    # SetupRefused (ric run exits 2), a warning goes to on_warning
    for warning in check_setup(cfg):
        if on_warning is not None:
            on_warning(warning)
    system = System(
        cfg,
        out,
        domain_id,
        ready_timeout,
        record=record,
        keep=False,
        low_latency=low_latency,
        foxglove=foxglove,
        namespace=namespace,
        config=resolved,
    )
    system.on_ready = on_ready
    with system:
        monitor = system.monitor
        started_wall = time.monotonic()
        last_progress = 0.0
        target = run_params(cfg)
        send_at = target_send_s(target)
        while monitor.update_sim_time() < duration:
            system.check()
            if monitor.sim_time >= send_at:
                # stamped at its time: the controller starts the move at the state of that
                # stamp however late the message comes (before it)
                try:
                    monitor.send_target_pose(
                        round(target["target_pose.at_s"] * 1e9),
                        target["target_pose.position"],
                        target["target_pose.orientation"],
                    )
                except RuntimeError as exc:
                    raise RunError(f"{exc}; logs in {out}") from None
                send_at = math.inf
            monitor.spin(0.02)
            if monitor.stalled_for() > 30.0:
                raise RunError(f"no state for 30 s at t = {monitor.sim_time:.3f} s; logs in {out}")
            now = time.monotonic()
            if progress is not None and now - last_progress > 0.5:
                progress(monitor.sim_time, *monitor.crank_progress())
                last_progress = now
        wall = time.monotonic() - started_wall
        # The simulator holds at the end: wait until everything published has arrived.
        complete = monitor.drain(round(duration * 1e9), timeout=30.0)
        monitor.collect_final_diagnostics(timeout=2.5)
        system.check()
    return RunResult(
        cfg=cfg,
        recording=system.recording,
        duration=duration,
        complete=complete,
        wall_s=wall,
        startup_s=started_wall - wall0,
        low_latency=system.low_latency_held,
        domain_id=system.domain_id,
        out=out,
        diagnostics=system.monitor.diagnostics,
        limits=limits,
        transport=transport,
    )


class _SignalCatcher:
    """SIGINT/SIGTERM become :class:`Interrupted` at the next check (main thread only)."""

    def __init__(self) -> None:
        self.signum = None
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handle)

    def _handle(self, signum, frame) -> None:
        self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise Interrupted(self.signum)

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}
