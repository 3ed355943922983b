"""The force filter's frame against a delay-free ideal sensor, side by side.

The paper's crank turn in lockstep, in one process: the controller node's own control step
(``ControllerNode._step``, fed as the lockstep simulation feeds it, each state with the
wrench of its stamp) against the pybullet world of the simulator. Three force sources:
the measured force low-passed in world coordinates, the same low-passed in task
coordinates, and an ideal sensor: the force of the very instant the torque acts,
unfiltered (``oracles.ideal_force`` solves the closed chain and the law together,
with the simulator's crank inertia and friction; pybullet then measures that force in
the step, to 1 % rms). The default ``force_filter_frame`` must be the one closer to the
ideal.
"""

import math

import numpy as np
import pytest
from oracles import ideal_force, wrap_to_pi
from rclpy.parameter import Parameter

from ric_bringup.analysis.metrics import impedance_residual
from ric_controller.law import ControlState, Target
from ric_controller.node import ControllerNode
from ric_controller.node_params import controller_params
from ric_msgs_py.robot import package_urdf
from ric_sim.world import CrankWorld, WorldConfig

STEP_NS = 1_000_000
STEPS = 3000  # the paper's run: a 2 s turn and 1 s after it, at 1 kHz


def crank_turn(context, source: str) -> dict:
    """Run the turn with ``source`` = world | task | ideal; the run's arrays and metrics."""
    params = [Parameter("use_sim_time", value=True)]
    if source == "ideal":
        params.append(Parameter("force_filter_tau_s", value=0.0))
    else:
        params.append(Parameter("force_filter_frame", value=source))
    node = ControllerNode(context=context, parameter_overrides=params)
    world = CrankWorld(WorldConfig(urdf_path=package_urdf()))
    rows, used, measured, limited, errors = [], [], [], [], []
    node._publish_internals = lambda stamp, parts, target, tau, us: rows.append(
        (stamp * 1e-9, parts.dx.copy(), parts.xdot.copy(), target.dx_d.copy(), parts.f_task.copy())
    )
    try:
        s = world.state()
        for k in range(STEPS + 1):
            stamp = k * STEP_NS
            x_d, dx_d, ddx_d = node.trajectory.sample(stamp * 1e-9)
            m = node.model.m
            target = Target(x_d, dx_d, ddx_d, node.q_d, np.zeros(m), np.zeros(m))
            ideal = ideal_force(
                ControlState(s.q, s.dq, None),
                target,
                node.gains,
                node.model,
                node.task,
                world.config.crank_inertia,
                world.config.crank_friction,
            )
            force = ideal if source == "ideal" else s.force
            node.core.add_wrench(stamp, "world", force)
            node._wrench_last_ns = stamp
            n_limited = node.rate_limited_torques + node.clamped_torques
            node._step(stamp, s.q, s.dq)
            # the force the law took against the ideal one, in task coordinates
            p = node.model.ee_position(s.q)
            errors.append(
                node.task.force_to_task(p, node._f_filtered) - node.task.force_to_task(p, ideal)
            )
            used.append(node._f_filtered.copy())
            limited.append(node.rate_limited_torques + node.clamped_torques > n_limited)
            if k < STEPS:
                s = world.step(node._last_tau)
                measured.append(s.force)
    finally:
        world.close()
        node.destroy_node()
    t, dx, xdot, dx_d, f_task = (np.array(c) for c in zip(*rows))
    # the gains in use (M_e, B_e, K_e: the polar task's defaults, computed at start)
    residual = impedance_residual(
        {"task_t": t, "xdot": xdot, "dx_d": dx_d, "dx": dx, "f_task": f_task}, node.params
    )
    dphi = np.degrees(dx[:, 0])
    return {
        "tracking_max_deg": float(np.abs(dphi).max()),
        "tracking_rms_deg": float(np.sqrt(np.mean(dphi**2))),
        "residual_rms": np.sqrt(np.mean(residual**2, axis=0)),
        "used": np.array(used[:STEPS]),
        "measured": np.array(measured),
        "f_task": f_task,
        "fallbacks": node.force_fallback_steps,
        "limited": np.array(limited[:STEPS]),
        "force_error_rms": np.sqrt(np.mean(np.array(errors) ** 2, axis=0)),
    }


@pytest.fixture(scope="module")
def runs():
    import rclpy
    from conftest import _RESERVATION

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=_RESERVATION.domain_id)
    try:
        out = {source: crank_turn(ctx, source) for source in ("world", "task", "ideal")}
    finally:
        ctx.try_shutdown()
    print(
        "\nforce source | tracking max, rms [deg] | impedance residual rms phi [Nm], r [N] "
        "| force - ideal rms phi [Nm], r [N]"
    )
    for source, r in out.items():
        print(
            f"{source:12s} | {r['tracking_max_deg']:.3f}, {r['tracking_rms_deg']:.3f} | "
            f"{r['residual_rms'][0]:.4f}, {r['residual_rms'][1]:.3f} | "
            f"{r['force_error_rms'][0]:.4f}, {r['force_error_rms'][1]:.3f}"
        )
    return out


def test_the_ideal_sensor_reads_the_force_of_the_step_it_is_used_in(runs):
    r = runs["ideal"]

    # what pybullet then measured in that step is the force the law took, but for the
    # difference of a 1 ms step from the instant (1.1 % rms here); the filters are far off
    def off(source):
        run = runs[source]
        err = run["used"][:, :2] - run["measured"][:, :2]
        return np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(run["measured"][:, :2] ** 2))

    assert off("ideal") < 0.02 and off("world") > 0.2 and off("task") > 0.2
    assert r["fallbacks"] == 0 and math.isfinite(r["tracking_max_deg"])


def test_the_default_filter_frame_is_the_one_closer_to_the_ideal_sensor(runs):
    default = {s.name: s.default for s in controller_params(4)}["force_filter_frame"]
    other = "task" if default == "world" else "world"
    ideal = runs["ideal"]

    def distance(source):
        r = runs[source]
        return (
            abs(r["tracking_max_deg"] - ideal["tracking_max_deg"]),
            abs(r["tracking_rms_deg"] - ideal["tracking_rms_deg"]),
            r["force_error_rms"][0],
        )  # the tangential force the law took, vs ideal

    assert all(d < o for d, o in zip(distance(default), distance(other))), {
        s: distance(s) for s in ("world", "task")
    }


def test_a_turning_force_lags_in_the_world_frame_and_not_in_task_coordinates():
    """A radial force of constant size on a crank turning at ω: low-passed in the world
    frame it lags by atan(ω τ_f) and shrinks by 1/√(1 + (ω τ_f)²) (a first-order filter
    on a rotating vector); in task coordinates it stays exactly radial and whole."""
    from ric_controller.force_filter import ForceFilter
    from ric_controller.task import PolarTask

    task, omega, tau_f, dt, radial = PolarTask((0.0, 0.0)), 6.0, 0.05, 1e-4, 10.0
    filters = {frame: ForceFilter(task) for frame in ("world", "task")}
    out = {}
    for k in range(30000):  # 3 s: 60 time constants, the transient is gone
        phi = omega * k * dt
        p = 0.15 * np.array([math.cos(phi), math.sin(phi), 0.0])
        force = radial * p / 0.15
        for frame, f in filters.items():
            out[frame] = f.update(force, None if k == 0 else dt, tau_f, frame, p)
    direction = wrap_to_pi(phi - math.atan2(out["world"][1], out["world"][0]))
    # the discrete filter's own phase, exact for this step: a = 1 - exp(-dt / tau_f)
    z = complex(math.cos(omega * dt), math.sin(omega * dt))
    a = 1.0 - math.exp(-dt / tau_f)
    response = a * z / (z - (1.0 - a))
    assert direction == pytest.approx(-math.atan2(response.imag, response.real), abs=1e-9)
    assert direction == pytest.approx(math.atan(omega * tau_f), abs=2e-3)  # 16.7 deg
    assert np.linalg.norm(out["world"]) == pytest.approx(radial * abs(response), rel=1e-9)
    np.testing.assert_allclose(out["task"], force, atol=1e-9)
