"""``ric run --transport inproc``: the lockstep run in one process, without ROS or DDS.

The simulator's world (:class:`~ric_sim.core.SimCore`) and the controller's per-step code
(:class:`~ric_controller.core.ControllerCore`) are the very objects the two nodes step;
here they are stepped in the order the lockstep ROS loop steps them:

1. the simulator has state k (stamp k * step_ns) and its wrench (the F/T reading of the
   step that led to it, in the sensor's frame); the wrench, the disturbance (when one is
   configured), the state and /clock (on its schedule) are recorded, in the order its
   node publishes them;
2. a scenario's ``ric_run`` target pose goes to the controller as its ~/target_pose
   callback gives it (recorded on /ric_controller/target_pose), before it takes state 0:
   stamped at ``target_pose.at_s``, it is held and its move starts at the state of that
   stamp (a ROS run sends it right after the start, a few steps in: the same state);
3. the controller takes the wrench (paired with the state of its stamp), then answers the
   state: filter, trajectory, blend, law, torque and rate limits; the command and the
   controller's quantities are recorded;
4. the simulator clamps the command to its effort limits and steps with it; when the
   controller sent nothing (the law refused the state, or its torque was not finite) the
   step applies ``fallback`` and counts a missed deadline, as the node does when no
   command comes.

Parameters are those each node would declare from the same params file (same defaults,
same checks, the same computed defaults), and the outputs those of a ROS run: the params
file, a rosbag2 bag (the same topics, the messages serialized by the same writers) and
``metrics.json``. What differs is what measures the transport or the wall clock:
/diagnostics (one final report per node: no latency, the compute time in-process),
/ric_controller/compute_time (measured here), /rosout (nothing logged to it), and the
recording's log times (the simulation stamps, not the arrival times).
"""

from __future__ import annotations

import logging
import math
import signal
import time
from pathlib import Path

import numpy as np
import yaml

import ric_msgs_py as contract
from ric_msgs_py import cdr
from ric_msgs_py.params import ParameterConfigError

from .run_config import declared_values


class _Log:
    """A ROS-logger-like front (``throttle_duration_sec`` honoured) on :mod:`logging`."""

    def __init__(self, name: str) -> None:
        self._log = logging.getLogger(name)
        self._last: dict = {}

    def _emit(self, level: int, msg: str, throttle_duration_sec: float = 0.0) -> None:
        now = time.monotonic()
        if now - self._last.get(level, -math.inf) >= throttle_duration_sec:
            self._last[level] = now
            self._log.log(level, msg)

    def info(self, msg, **kw):
        self._emit(logging.INFO, msg, **kw)

    def warning(self, msg, **kw):
        self._emit(logging.WARNING, msg, **kw)

    def error(self, msg, **kw):
        self._emit(logging.ERROR, msg, **kw)


def build(cfg: dict, log_name: str = "ric_inproc"):
    """The simulator's and the controller's cores for the params file ``cfg``, set up as
    the nodes set themselves up: (sim core, sim params, controller core, controller
    params). Raises :class:`ParameterConfigError` as the node that would refuse it."""
    from ric_controller.core import ControllerCore, check_params, computed_defaults
    from ric_controller.node_params import arm_params, model_from_params, shared_values
    from ric_sim.core import SimCore
    from ric_sim.node_params import sim_values, world_from_params

    sim_p = sim_values(lambda specs: declared_values(cfg, contract.SIM_NODE, specs))
    world = world_from_params(sim_p)
    try:
        # the computed defaults the node fills in (crank.centre: none outside the crank)
        centre = world.crank_centre
        for name, value in (
            ("crank.centre", [] if centre is None else centre),
            ("controlled_joints", world.joint_names),
            ("effort_limits", world.effort_limits),
            ("command_joints", world.joint_names),
        ):
            sim_p[name] = sim_p[name] or [v if isinstance(v, str) else float(v) for v in value]
        sim = SimCore(world, sim_p["rate_hz"], sim_p["substeps"], sim_p["perturb.delay_steps"])
        shared = shared_values(lambda specs: declared_values(cfg, contract.CONTROLLER_NODE, specs))
        model = model_from_params(shared)
        specs = {s.name: s for s in arm_params(shared, model)}
        ctl_p = declared_values(cfg, contract.CONTROLLER_NODE, specs.values())
        ctl_p.update(shared)
        for name, value in computed_defaults(model, ctl_p).items():
            ctl_p[name] = ctl_p[name] or [float(v) for v in value]
        for name in ("command_joints", "controlled_joints"):
            ctl_p[name] = ctl_p[name] or list(model.joint_names)
        errors = check_params(specs, ctl_p)
        if errors:
            raise ParameterConfigError(*errors[0])
    except BaseException:
        world.close()
        raise
    log = _Log(log_name)
    rejected = contract.Rejections(log, "input")
    ctl = ControllerCore(model, ctl_p, contract.WORLD_FRAME, log, rejected)
    return sim, sim_p, ctl, ctl_p


def setup_warnings_of(sim, sim_p: dict, ctl, ctl_p: dict) -> list[str]:
    """The warnings both nodes log at start for the cores of :func:`build`: the
    controller's of its initial posture (ric_controller.setup_checks) and the
    simulator's of its friction step."""
    from ric_controller.setup_checks import setup_warnings
    from ric_sim.node_params import friction_warning

    out = [f"{contract.CONTROLLER_NODE}: {w}" for w in setup_warnings(ctl.model, ctl_p)]
    friction = friction_warning(sim.world, sim_p)
    if friction is not None:
        out.append(f"{contract.SIM_NODE}: {friction}")
    return out


def check_setup(cfg: dict) -> list[str]:
    """Check the params file ``cfg`` as both nodes will at their start, before any
    starts: their warnings (:func:`setup_warnings_of`); raises
    :class:`~ric_bringup.errors.SetupRefused` naming the parameter either would refuse."""
    from ..errors import SetupRefused

    try:
        sim, sim_p, ctl, ctl_p = build(cfg)
    except ParameterConfigError as exc:
        raise SetupRefused(str(exc)) from None
    try:
        return setup_warnings_of(sim, sim_p, ctl, ctl_p)
    finally:
        sim.world.close()


def _diagnostics(name: str, hardware: str, values: dict, level: int, message: str, stamp_ns: int):
    """The node ``name``'s final /diagnostics message (DiagnosticArray)."""
    from ric_msgs_py.diagnostics import DiagnosticsReport

    return DiagnosticsReport(f"{name}: loop", hardware).fill(
        level, message, values, contract.ns_to_stamp(stamp_ns)
    )


RECORD = ("none", "metrics", "bag")  # what a run keeps: nothing, metrics.json, the bag too


class _NoBag:
    """The recorder of a run that keeps no bag: takes every message, writes none."""

    def add_topic(self, topic: str, type_name: str) -> None:
        pass

    def write(self, topic: str, data: bytes, log_ns: int) -> None:
        pass

    def close(self) -> None:
        pass


def run_inproc(
    cfg: dict,
    duration: float,
    out: Path,
    record: dict,
    progress=None,
    on_warning=None,
    keep: str = "bag",
    config=None,
) -> dict:
    """Run the params file ``cfg`` (prepared as :func:`.orchestrator.execute` prepares it, with
    ``stop_at_s``; ``config``: its resolved configuration,
    :class:`~ric_bringup.running.run_config.RunConfig`, None: resolved here) for
    ``duration`` simulated seconds in this process, recording into
    the bag in ``out`` with metadata ``record`` when ``keep`` is ``bag`` (``metrics``:
    no bag, ``params.yaml`` in ``out``; ``none``: no file at all); each set-up warning goes
    to ``on_warning`` (a refusal raises :class:`~ric_bringup.errors.SetupRefused`).
    Returns {"wall_s" (the step loop's), "cpu_s" (its CPU time), "startup_s",
    "diagnostics": {status name: {key: value}}, "recording": path or None, "memory":
    :class:`MemoryRecording`}."""
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    from ric_controller.node_diagnostics import guard_event_messages, guard_values
    from ric_controller.node_io import InternalsWriter
    from ric_controller.node_targets import give_target_pose
    from ric_msgs_py.diagnostics import ERROR, OK, WARN
    from ric_sim.core import clock_every
    from ric_sim.node_io import StateWriters, state_bytes

    from ..errors import Interrupted, SetupRefused
    from ..record.bag import refuse_existing_bag
    from ..record.monitor import DISTURBANCE, TARGET_POSE, recorded_topics, target_pose_message
    from ..record.recording import type_name_of
    from .inproc_memory import MemoryRecording
    from .scenarios import run_params, target_send_s

    if keep not in RECORD:
        raise ValueError(f"record must be one of {RECORD}, got {keep!r}")
    bag = keep == "bag"
    wall0 = time.monotonic()
    if bag:
        refuse_existing_bag(out)  # before a file of this run is written there
    target = run_params(cfg)  # the scenario's target pose, sent at its time
    try:  # both nodes' checks, before any file of the run is written
        sim, sim_p, ctl, ctl_p = build(cfg)
    except ParameterConfigError as exc:
        raise SetupRefused(f"in-process run: {exc}") from None
    if on_warning is not None:
        for warning in setup_warnings_of(sim, sim_p, ctl, ctl_p):
            on_warning(warning)
    if config is None:
        from .run_config import resolve

        config = resolve(cfg)  # (both nodes' checks passed: so do the rules' here)
    if keep != "none":
        out.mkdir(parents=True, exist_ok=True)
        (out / "params.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
        # what both cores start with, resolved as for a ROS run (the same file either way)
        config.write(out)
    from ..record.recorders import make_recorder

    path = out if bag else None  # the run's folder is its bag, as a ROS run's
    if bag:
        rec, _ = make_recorder(cfg, config, out, record, crank_centre=sim.world.crank_centre)
    else:
        rec = _NoBag()
    for topic, cls, _ in recorded_topics():
        rec.add_topic(topic, type_name_of(cls))
    # the URDF the world loaded (the probe included), as both nodes publish it on
    # /robot_description in a ROS run
    from ric_msgs_py.description import description_cdr

    world = sim.world
    rec.write(
        contract.ROBOT_DESCRIPTION,
        description_cdr(world.config.urdf_text or world.config.urdf_path),
        0,
    )
    arm = list(world.joint_names)
    m = len(arm)
    # the simulator node's writers: the state's joints, the wrench in its sensor's frame
    out_w = StateWriters(world, sim_p)
    state_n = out_w.names
    crank = world.crank is not None
    wrench_frame = world.wrench_frame
    wrench_w, disturbance_w = out_w.wrench, out_w.disturbance
    ft = out_w.ft  # the simulator's F/T output, as its node writes it
    cmd_w = cdr.JointStateWriter(arm, counts=(0, 0, m))
    internals_w = InternalsWriter(arm, ctl.task.labels)
    task_n, torque_n = internals_w.task_names, internals_w.torque_names
    polar = tuple(ctl.task.labels) == ("phi", "r")
    topics = contract.CONTROLLER_TOPICS
    every = clock_every(sim_p["rate_hz"], sim_p["clock_rate_hz"])
    stop_ns = round(sim_p["stop_at_s"] * 1e9)
    # rows for every state of the run (a run without its stop grows them as it goes)
    capacity = stop_ns // sim.step_ns + 2 if stop_ns > 0 else 4096
    mem = MemoryRecording(
        cfg,
        state_n,
        arm,
        task_n,
        torque_n,
        wrench_frame,
        disturbance_w is not None,
        capacity,
    )
    # the state's columns: the controlled joints, the held joints, the crank (the
    # /joint_states order); positions, then velocities, then efforts
    n_state, held = len(state_n), len(world.held_names)
    mh = m + held
    l = len(ctl.task.labels)
    internals = ctl_p["publish_internals"]
    fallback = sim_p["fallback"]
    # The scenario's target pose: given to the controller when a ROS run sends it (at the
    # start, scenarios.target_send_s), stamped at target_pose.at_s: the controller
    # holds it and starts the move at the state of that stamp (ControllerCore.target_pose)
    send_s = target_send_s(target)
    send_ns = round(send_s * 1e9) if send_s < math.inf else None
    missed, answered, compute_us = 0, 0, []
    started = time.monotonic()
    cpu0 = time.process_time()  # the loop's CPU time: what other work on the machine moves least
    last_progress, phi0 = started, None
    try:
        while True:
            ns, s = sim.stamp_ns, sim.state
            # the simulator's publish_state: the wrench, the disturbance, the state, then
            # /clock on its schedule
            force, torque = ft.wrench(ns, s.force, s.torque)
            row = mem.sensor.next(ns)
            row[:3] = force
            row[3:] = torque
            row = mem.states.next(ns)
            row[:m] = s.q
            row[n_state : n_state + m] = s.dq
            row[2 * n_state : 2 * n_state + m] = s.tau
            if held:
                row[m:mh] = s.held_q
                row[n_state + m : n_state + mh] = s.held_dq
                row[2 * n_state + m : 2 * n_state + mh] = s.held_tau
            if crank:
                row[n_state - 1] = s.crank_angle
                row[2 * n_state - 1] = s.crank_velocity
                row[3 * n_state - 1] = 0.0
            if bag:
                rec.write(contract.WRENCH, wrench_w.write(ns, force, torque), ns)
            if disturbance_w is not None:
                row = mem.pushes.next(ns)
                row[:3] = s.disturbance
                row[3:] = 0.0
                if bag:
                    rec.write(DISTURBANCE, disturbance_w.write(ns, s.disturbance), ns)
            if bag:
                rec.write(contract.JOINT_STATES, state_bytes(out_w.state, ns, s, crank), ns)
            if bag and sim.k % every == 0:
                rec.write(
                    contract.CLOCK, serialize_message(Clock(clock=contract.ns_to_stamp(ns))), ns
                )
            if send_ns is not None and ns >= send_ns:
                msg = target_pose_message(
                    round(target["target_pose.at_s"] * 1e9),
                    target["target_pose.position"],
                    target["target_pose.orientation"],
                )
                rec.write(TARGET_POSE, serialize_message(msg), ns)
                give_target_pose(ctl, msg)  # as the node's ~/target_pose callback
                send_ns = None
            # the controller: the wrench, then the state it pairs with
            t0 = time.perf_counter()
            ctl.add_wrench(ns, wrench_frame, force, torque)
            step = ctl.step(ns, s.q, s.dq)
            us = (time.perf_counter() - t0) * 1e6
            if ctl.guard.events:  # what the node publishes on /ric_controller/guard
                for msg in guard_event_messages(ctl.guard):
                    mem.guard.append(msg)
                    rec.write(contract.GUARD_EVENTS, serialize_message(msg), ns)
            if step is not None:
                answered += 1
                compute_us.append(us)
                mem.commands.next(ns)[:] = step.tau
                if bag:
                    rec.write(contract.EFFORT_COMMANDS, cmd_w.write(ns, effort=step.tau), ns)
                if internals:
                    # the values /task_state, /torques and /force carry (InternalsWriter)
                    pt, tg = step.parts, step.target
                    row = mem.task.next(ns)
                    row[:l] = pt.x
                    row[l : 2 * l] = tg.x_d
                    row[2 * l : 3 * l] = pt.dx
                    row[3 * l : 4 * l] = pt.xdot
                    row[4 * l : 5 * l] = tg.dx_d
                    row[5 * l : 6 * l] = pt.f_task
                    row[6 * l :] = tg.ddx_d
                    row = mem.torques.next(ns)
                    row[:m] = step.tau
                    row[m : 2 * m] = pt.tau_effector
                    row[2 * m : 3 * m] = pt.tau_comp
                    row[3 * m :] = pt.tau_joint
                    mem.forces.next(ns)[:] = step.force
                if internals and bag:  # as the node's writers serialize them
                    task = internals_w.task_state(ns, step.parts, step.target)
                    rec.write(topics["task_state"], task, ns)
                    rec.write(topics["force"], internals_w.force(ns, step.force, step.moment), ns)
                    rec.write(topics["torques"], internals_w.torques(ns, step.tau, step.parts), ns)
                    rec.write(topics["compute_time"], serialize_message(Float64(data=us)), ns)
            if stop_ns > 0 and ns >= stop_ns:
                break
            # the simulator: the answer, clamped, or the fallback of a missed deadline
            if step is None:
                missed += 1
                sim.advance(sim.fallback(fallback))
            else:
                sim.answer(sim.clamp(step.tau))
            if phi0 is None and step is not None:
                phi0 = step.target.x_d[0]
            now = time.monotonic()
            if progress is not None and now - last_progress > 0.5 and step is not None:
                if polar:
                    progress(
                        ns * 1e-9,
                        math.degrees(step.parts.x[0] - phi0),
                        math.degrees(step.target.x_d[0] - phi0),
                    )
                else:  # no crank angle to show
                    progress(ns * 1e-9, math.nan, math.nan)
                last_progress = now
        wall = time.monotonic() - started
        cpu = time.process_time() - cpu0
        rejected = dict(ctl.rejected)
        us = np.array(compute_us) if compute_us else np.full(1, np.nan)
        p50, p99 = np.percentile(us, [50, 99])
        diagnostics = {
            f"{contract.SIM_NODE}: loop": {
                "mode": "lockstep",
                "transport": "inproc",
                "steps": sim.k,
                "sim_time_s": f"{sim.stamp_ns * 1e-9:.6f}",
                "run_wall_s": f"{wall:.6f}",
                "run_steps": sim.k,
                "missed_deadlines": missed,
                "missed_ticks": 0,
                "stale_commands": 0,
                "clamped_commands": sim.clamped_commands,
                "watchdog_active": False,
                "watchdog_trips": 0,
                "watchdog_steps": 0,
                "latency_us_p50": "nan",
                "latency_us_p99": "nan",
                "latency_us_max": "nan",
                "latency_samples": 0,
                "rejected_commands": 0,
            },
            f"{contract.CONTROLLER_NODE}: loop": {
                "mode": ctl.gains.mode,
                "transport": "inproc",
                "steps": answered,
                "compute_us_p50": f"{p50:.1f}",
                "compute_us_p99": f"{p99:.1f}",
                "rejected_inputs": sum(rejected.values()),
                **{f"rejected_{k}": v for k, v in sorted(rejected.items())},
                "skipped_late_states": 0,
                "non_finite_torques": ctl.non_finite_torques,
                "clamped_torques": ctl.clamped_torques,
                "rate_limited_torques": ctl.rate_limited_torques,
                "force_fallback_steps": ctl.force_fallback_steps,
                "blending": ctl.blend is not None,
                **guard_values(ctl.guard),
            },
        }
        for name, hardware in ((contract.SIM_NODE, "pybullet"), (contract.CONTROLLER_NODE, "ric")):
            values = diagnostics[f"{name}: loop"]
            bad = values.get("missed_deadlines", 0) or values.get("non_finite_torques", 0)
            level = ERROR if values.get("guard_tripped") else WARN if bad else OK
            trip = ctl.guard.tripped if name == contract.CONTROLLER_NODE else None
            msg = _diagnostics(
                name,
                hardware,
                values,
                level,
                f"finished at t = {sim.stamp_ns * 1e-9:.3f} s (in-process)"
                + ("" if trip is None else f"; {trip.text}, held until ~/recover"),
                sim.stamp_ns,
            )
            mem.diagnostics.append(msg)
            rec.write(contract.DIAGNOSTICS, serialize_message(msg), sim.stamp_ns)
    except KeyboardInterrupt:
        raise Interrupted(signal.SIGINT) from None
    finally:
        rec.close()
        sim.world.close()
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "startup_s": started - wall0,
        "diagnostics": diagnostics,
        "recording": path,
        "memory": mem,
    }
