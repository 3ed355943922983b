"""The orchestrator: start ``ric_sim`` and ``ric_controller`` as OS processes, watch them,
collect what they publish, stop them, and compute the run's metrics.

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
from pathlib import Path

import yaml

from ..analysis.metrics import metrics_from_recording
from ..config import (  # noqa: F401 (API)
    _set,
    check_namespace,
    in_namespace,
    load_config,
    namespace_args,
    node_params,
)
from ..errors import Interrupted, NodeCrashed, RunError, SetupRefused  # noqa: F401 (API)
from ..record.bag import bag_file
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
    ) -> None:
        """``record``: write every topic, and the transforms of the arm and the crank, into
        ``out`` as a rosbag2 bag with this metadata (None: no recording); ``foxglove``:
        (host, port) of a live Foxglove server fed with the same (None: none);
        ``namespace``: the nodes' ROS namespace ("" for none); ``keep``: also keep every
        message in memory (``monitor.raw``);
        ``monitor_topics``: what the monitor subscribes to (default: everything recorded);
        ``low_latency``: keep the CPUs out of deep idle states while the system runs
        (:mod:`ric_bringup.running.lowlatency`; ``self.low_latency.active`` says if it took);
        ``namespace``: both nodes in it (``--ros-args -r __ns:=...``), watched there."""
        import ric_msgs_py as contract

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
        ctl = node_params(cfg, contract.CONTROLLER_NODE)
        self.command_topic = (
            ctl.get("command_topic", contract.FORWARD_COMMANDS)
            if ctl.get("command_interface") == "forward_effort"
            else None
        )
        from ..record.live_tf import NODE as TF_NODE
        from ..record.live_tf import state_publisher_params, tf_available

        # the live /tf (a state publisher node), where tf2_msgs is installed
        self.nodes = (*NODES, TF_NODE) if tf_available() else NODES
        if TF_NODE in self.nodes:
            cfg = {**cfg, TF_NODE: {"ros__parameters": state_publisher_params(cfg, self.namespace)}}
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
# of its deadlines on this 2-core machine at rest (README, Benchmark); a broken run (a
# controller that answers nothing, or hangs) misses most and is braked by the watchdog.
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


def run_health(m: dict, diagnostics: dict, limits: dict) -> tuple[dict, list[str]]:
    """The run's health signals, from its metrics ``m`` and the nodes' last
    ``diagnostics`` ({status name: {key: value}}), and every limit they break (text naming
    the cause, the count and the limit); no problem: a healthy run."""

    def diag(node, key):
        try:
            return int(float(diagnostics.get(f"{node}: loop", {}).get(key, 0)))
        except ValueError:
            return 0

    import ric_msgs_py as contract

    steps = max(m["steps"], 1)
    counts = {
        "missed_deadlines": diag(contract.SIM_NODE, "missed_deadlines"),
        "watchdog_steps": diag(contract.SIM_NODE, "watchdog_steps"),
        "skipped_states": diag(contract.CONTROLLER_NODE, "skipped_late_states"),
        # forward_effort commands carry no stamp: the series counts the torques the
        # controller sent, by the stamp of the state each answers (the simulator's count
        # of states answered, each timed by its first command, where there is neither)
        "answered_states": (
            m["samples"].get("commands", 0) or diag(contract.SIM_NODE, "latency_samples")
        ),
        "rejected_inputs": m["rejected_inputs"],
        "non_finite_torques": diag(contract.CONTROLLER_NODE, "non_finite_torques"),
    }
    states = max(m["samples"].get("states", 0), 1)
    signals = {
        **counts,
        "steps": m["steps"],
        "missed_deadline_share": counts["missed_deadlines"] / steps,
        "watchdog_share": counts["watchdog_steps"] / steps,
        "skipped_state_share": counts["skipped_states"] / steps,
        "answered_state_share": counts["answered_states"] / states,
        "rejected_input_share": counts["rejected_inputs"] / steps,
        "realtime_factor": m["realtime_factor"],
    }
    problems = []

    def share(what, count, of, value, limit, most=True):
        if (value > limit) if most else (value < limit):
            problems.append(
                f"{what}: {count} of {of} ({100 * value:.1f} %), "
                f"{'at most' if most else 'at least'} {100 * limit:g} %"
            )

    share(
        "missed deadlines",
        counts["missed_deadlines"],
        f"{m['steps']} steps",
        signals["missed_deadline_share"],
        limits["max_missed_deadline_share"],
    )
    share(
        "watchdog (zero torque)",
        counts["watchdog_steps"],
        f"{m['steps']} steps",
        signals["watchdog_share"],
        limits["max_watchdog_share"],
    )
    share(
        "states skipped by the controller",
        counts["skipped_states"],
        f"{m['steps']} steps",
        signals["skipped_state_share"],
        limits["max_skipped_state_share"],
    )
    share(
        "states answered",
        counts["answered_states"],
        f"{states} states",
        signals["answered_state_share"],
        limits["min_answered_state_share"],
        most=False,
    )
    share(
        "rejected inputs",
        counts["rejected_inputs"],
        f"{m['steps']} steps",
        signals["rejected_input_share"],
        limits["max_rejected_input_share"],
    )
    if counts["non_finite_torques"] or not m["finite"]:
        problems.append(
            f"non-finite values: {counts['non_finite_torques']} torques not "
            f"sent, {'finite' if m['finite'] else 'NaN or inf in'} the recorded "
            "state and effort"
        )
    if not m["realtime_factor"] >= limits["min_realtime_factor"]:
        problems.append(
            f"realtime factor {m['realtime_factor']:.2f}, at least "
            f"{limits['min_realtime_factor']:g}"
        )
    return signals, problems


def run(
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
    margin_postures: int = 0,
    on_stage=None,
    keep: str = "bag",
) -> dict:
    """Run the crank experiment once and return its metrics (also in ``out/metrics.json``).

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
        margin_postures: compute the stability margin at this many postures along the
            path after the run (:mod:`.margin`; 0: none): ``stable`` then comes from it
            and the run (``margin.json`` in ``out``), else from the torque's signals.
        on_stage: callable(text) told when a long stage after the run starts.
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
    ctl = node_params(cfg, "ric_controller")
    mode = ctl.get("mode", "ric")
    if duration is None:
        duration = section["duration_s"] or (
            ctl.get("trajectory.start_s", 0.0) + ctl.get("trajectory.t_f", 2.0) + 1.0
        )
    _set(cfg, "ric_sim", "stop_at_s", float(duration))
    out = Path(out or Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{mode}")
    wall0 = time.monotonic()
    record = {
        "duration_s": float(duration),
        "mode": mode,
        "sim_mode": "lockstep" if lockstep else "realtime",
        "transport": transport,
    }

    def margin(recording=None):
        """The stability margin along the run's path, computed once the run has ended
        (before, it would delay the nodes' start by seconds: they do not need it); a
        realtime run's with the command lags its ``recording`` shows (.margin.realtime_lags)."""
        if margin_postures <= 0:
            return None
        from ..analysis.margin import run_margin

        if on_stage is not None:
            on_stage(f"the run has ended; its stability margin at {margin_postures} postures")
        return run_margin(cfg, float(duration), margin_postures, recording)

    if transport == "inproc":
        from .inproc import run_inproc

        r = run_inproc(cfg, float(duration), out, record, progress, on_warning, keep)
        return _finish(
            r["recording"],
            duration,
            True,
            r["wall_s"],
            r["startup_s"],
            False,
            None,
            out,
            r["diagnostics"],
            limits,
            transport,
            margin(),
            r["memory"],  # the metrics from the values it held, its bag or not
            keep != "none",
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
    )
    with system:
        if on_ready is not None:
            on_ready(system)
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
    return _finish(
        system.recording,
        duration,
        complete,
        wall,
        started_wall - wall0,
        system.low_latency_held,
        system.domain_id,
        out,
        system.monitor.diagnostics,
        limits,
        transport,
        margin(system.recording),
    )


def simulated_span(metrics: dict, duration: float) -> float:
    """The simulated time a run advanced [s]: ``duration``, or, when the run was cut into
    segments (a reset sends the simulation back to t = 0), the sum of their spans — so the
    realtime factor of a run that kept up reads 1 across resets too."""
    segments = metrics.get("segments") or []
    span = sum(seg["t_end_s"] - seg["t_start_s"] for seg in segments)
    return span if segments and span > 0 else float(duration)


def _finish(
    recording: Path,
    duration: float,
    complete: bool,
    wall: float,
    startup: float,
    low_latency: bool,
    domain_id,
    out: Path,
    diagnostics: dict,
    limits: dict,
    transport: str,
    margin: dict | None = None,
    memory=None,
    write: bool = True,
) -> dict:
    """The metrics of a run from its recording (or from ``memory``, the values an
    in-process run held: :class:`~ric_bringup.running.inproc.MemoryRecording`, by the same code),
    with the facts of the run itself (wall time, start-up, health) added, and the
    stability verdict from ``margin`` (the margin along its path, also written to
    ``out/margin.json``; None: from the torque's signals); written to
    ``out/metrics.json`` unless not ``write``."""
    if memory is None:
        metrics = metrics_from_recording(recording, duration)
    else:
        metrics = memory.metrics(duration, duration, recording)
    metrics["complete"] = (
        complete
        and metrics["samples"].get("states", 0) == metrics["steps"] + 1
        and len(set(metrics["samples"].values())) == 1
    )
    metrics["wall_time_s"] = wall
    metrics["simulated_s"] = simulated_span(metrics, duration)
    metrics["realtime_factor"] = metrics["simulated_s"] / wall if wall > 0 else math.nan
    metrics["startup_s"] = startup
    metrics["low_latency_idle"] = low_latency
    metrics["domain_id"] = domain_id
    metrics["transport"] = transport
    metrics["out"] = str(out)
    metrics["recording_bytes"] = 0 if recording is None else bag_file(recording).stat().st_size
    signals, problems = run_health(metrics, diagnostics, limits)
    metrics["health"] = {"signals": signals, "limits": limits}
    metrics["healthy"] = not problems
    metrics["health_problems"] = problems
    from ..analysis.margin_verdict import verdict

    verdict(metrics, margin)
    if write and margin is not None:
        (out / "margin.json").write_text(json.dumps(margin, indent=2))
    if write:
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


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


def _task_summary(m: dict) -> list[str]:
    """The lines of a position / pose run's result (task, errors, contact, disturbance)."""
    lines = [
        f"mode {m['mode']}, task {m['task']}: position error max "
        f"{m['position_error_max_mm']:.3f} mm, rms {m['position_error_rms_mm']:.3f} mm; "
        f"orientation error max {m['orientation_error_max_deg']:.3f} deg, rms "
        f"{m['orientation_error_rms_deg']:.3f} deg"
        + (" (from the start)" if m["orientation_reference"] == "initial" else "")
    ]
    if m.get("posture_error_max_deg"):
        lines.append(
            "posture error |q - theta_d|, max [deg]: "
            + ", ".join(f"{k} {v:.3f}" for k, v in m["posture_error_max_deg"].items())
        )
    c = m.get("contact")
    if c:
        lines.append(
            f"contact: normal force over the last 1 s {c['force_mean_n']:.3f} N "
            f"(std {c['force_std_n']:.4f} N; asked for {c['expected_force_n']:.3f} N)"
            f", min in contact {c['force_min_n']:.3f} N, {c['losses']} losses of "
            f"contact, first contact at {c['start_s']:.3f} s"
        )
    d = m.get("disturbance")
    if d:
        lines.append(
            f"disturbance: {d['peak_force_n']:.1f} N on {d['link'] or '?'} "
            f"{d['start_s']:.3f}-{d['end_s']:.3f} s; position error from then on "
            f"max {d['position_error_max_mm']:.3f} mm; joints off theta_d by up to "
            f"{d['posture_deviation_max_deg']:.3f} deg, back within "
            f"{d['recovery_s']:.3f} s of the release"
        )
    return lines


def format_summary(m: dict) -> str:
    crank = [
        f"mode {m['mode']}: crank turned {m['crank_angle_final_deg']:.2f} deg; tracking error "
        f"max {m['crank_tracking_max_deg']:.3f} deg, rms {m['crank_tracking_rms_deg']:.3f} deg; "
        f"radius error max {m['radius_error_max_mm']:.3f} mm"
    ]
    lines = [
        *(crank if m.get("task", "polar") == "polar" else _task_summary(m)),
        "joint excursion [deg]: "
        + ", ".join(f"{k} {v:.2f}" for k, v in m["joint_excursion_deg"].items()),
        f"{m['steps']} steps, {m['missed_deadlines']} missed deadlines, "
        f"{m['rejected_inputs']} rejected inputs; wall {m['wall_time_s']:.2f} s "
        f"(x{m['realtime_factor']:.2f} real time); latency p50 "
        f"{m['control_latency_us']['p50']:.0f} us, p99 {m['control_latency_us']['p99']:.0f} us",
    ]
    if m.get("segments"):
        n_resets = sum(e["kind"] == "reset" for e in m["events"])
        lines.append(
            f"{len(m['segments'])} segments, cut at {n_resets} resets and "
            f"{len(m['events']) - n_resets} parameter changes (the figures above: "
            "the run up to its first reset; metrics.json 'segments': each one's)"
        )
        for k, seg in enumerate(m["segments"]):
            what = seg["started_by"] + "".join(
                f" {node} {', '.join(f'{name}={value}' for name, value in ch.items())}"
                for node, ch in seg["changes"].items()
            )
            after = f" after reset {seg['epoch']}" if seg["epoch"] else ""
            lines.append(
                f"  segment {k}: t {seg['t_start_s']:.3f}-{seg['t_end_s']:.3f} s"
                f"{after} ({what}): "
                + (
                    seg["error"]
                    if "error" in seg
                    else f"mode {seg['mode']}, tracking max "
                    f"{seg['crank_tracking_max_deg']:.3f} deg, "
                    f"{'stable' if seg['stable'] else 'NOT stable'}"
                )
            )
    from ..analysis.margin_verdict import summary_line

    if summary_line(m):
        lines.append(summary_line(m))
    if "healthy" in m:
        from ..analysis.control_verdict import control_line

        lines.append(
            (
                "run healthy"
                if m["healthy"]
                else "RUN NOT HEALTHY: " + "; ".join(m["health_problems"])
            )
            + f"; control: {control_line(m)}"
        )
    return "\n".join(lines)
