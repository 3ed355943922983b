"""``ric scenario new``, stage 5: the commented ROS 2 params file of a :class:`Design`, as
the shipped ``config/scenarios/*.yaml``, that ``ric run --scenario FILE`` runs
(:func:`render`)."""

from __future__ import annotations

import math

import numpy as np

from .scenario_arm import TASK_DIMS, kinematics
from .scenario_gains import (
    DT,
    FRICTION_MAX,
    M_E_SHARE,
    M_J_SHARE,
    M_J_SHARE_WEIGHTED,
    OMEGA_JOINT,
    OMEGA_ROT,
    OMEGA_TRANS,
    STABLE_MARGIN,
    TORQUE_STEP,
    Design,
)
from .scenario_posture import CANDIDATES, REFINED

T_F = 4.0  # [s] one turn


def _f(x: float) -> str:
    """A float as ROS 2 reads a double: always with a decimal point, never an exponent."""
    return np.format_float_positional(float(x), trim="0")


def yaml_list(values) -> str:
    return "[" + ", ".join(_f(v) for v in values) + "]"


def _vec(values, digits: int = 3) -> str:
    return "(" + ", ".join(f"{v:.{digits}g}" for v in values) + ")"


def render(d: Design, command: str = "") -> str:
    """The scenario file of design ``d``: a ROS 2 params file whose comments say where
    each value comes from."""
    arm, c, task = d.arm, d.check, d.task
    m = len(arm.joints)
    q0_deg = np.round(np.degrees(c.q0), 1)
    p0, R0, _ = kinematics(arm, c.q0)
    wname = arm.joints[d.weighted]
    ranking = sorted(range(m), key=lambda i: -d.shares[i])
    shares = ", ".join(f"{arm.joints[i]} {d.shares[i]:.2f}" for i in ranking)
    l = TASK_DIMS[task]
    lines = [
        f"# {arm.name}: a {d.radius:g} m circle in a vertical plane in {T_F:g} s, task {task} "
        f"(l = {l} on m = {m}); {wname} weighted. Written by ric scenario new.",
        f"# {command}" if command else "# ric scenario new",
        "# Run: ric run --scenario THIS_FILE [--mode conventional|ric|consistent];",
        "# ric compare --scenario THIS_FILE runs the three laws.",
        "#",
        f"# Controlled joints: the chain from {arm.root} to {arm.ee}"
        + (
            f"; held by the simulator (locked in the controller's model): {', '.join(arm.held)}."
            if arm.held
            else "."
        ),
        f"# Posture: from {CANDIDATES} random postures in the middle half of the joint ranges, the",
        f"# {REFINED} farthest from singularity followed around the circle by inverse kinematics"
        + (" (orientation held)" if task == "pose" else "")
        + ":",
        f"# the end-effector starts at {_vec(p0)} m; along the circle every joint keeps",
        f"# >= {c.margin_deg:.0f} deg from its limits ({c.margin_joint} is the closest) and the"
        f" smallest singular",
        f"# value of the {l}x{m} task Jacobian stays {c.sigma_min:.3f} ({c.sigma_start:.3f} at"
        " the start).",
        "#",
        "# Weighted joint: the one the null-space motion moves most (diagonal of I - J+ J at",
        f"# the start: {shares})"
        + (
            f"; {', '.join(d.outside)} outside the task (a zero column of J) not counted"
            if d.outside
            else ""
        )
        + ".",
    ]
    if d.null_dir is not None:
        lines.append(f"# The null-space direction: {_vec(d.null_dir, 2)}.")
    lines += [
        "#",
        "# Stability: the closed loop linearised at rest at the start and at 11 points of the",
        "# circle (the controller's model as the arm), the largest real part of its eigenvalues: "
        + ", ".join(f"{k} {v:+.2f} /s" for k, v in d.slowest.items())
        + ".",
        f"# {d.stable_postures} of the {d.postures} postures that draw the circle had ric and "
        f"consistent below {-STABLE_MARGIN:g} /s;",
        "# of those nearly as far from singularity as the best, the one where ric leaks least",
        "# at rest (dX = K_e^-1 M_e J M^-1 tau_joint, gravity outside the task left to the joint",
        f"# impedance): {1e3 * d.leak[0]:.3g} mm"
        + (f", {math.degrees(d.leak[1]):.3g} deg." if d.task == "pose" else ".")
        if d.stable_postures
        else "# none had: ric's loop is not stable at this posture (consistent's file mode is).",
    ]
    if d.slowest.get("conventional", -1.0) > 0:
        lines.append(
            "# conventional leaves the null space to gravity (eq. (5)): it falls from the start."
        )
    lines += ["#", "# Gains, scaled to this arm at the start posture:"]
    for k, omega in (("translation", OMEGA_TRANS), ("rotation", OMEGA_ROT)):
        if k in d.lam_eigs:
            unit = "kg" if k == "translation" else "kg m^2"
            lines.append(
                f"# - {k}: the arm's task inertia Lambda = (J M^-1 J^T)^-1 has eigenvalues "
                f"{_vec(d.lam_eigs[k])} {unit};"
            )
            lines.append(
                f"#   M_e = {M_E_SHARE:g} x their mean, K_e = M_e ({omega:g} rad/s)^2, "
                f"B_e = 2 sqrt(K_e M_e) (critical)."
            )
    lines += [
        "#   At a fixed bandwidth the task errors of ric's leak and of the sampled loop do not",
        "#   depend on M_e (dX = omega^-2 J M^-1 tau); M_e sets how far a push moves the hand.",
        f"# - joint impedance: M_j* = {M_J_SHARE:g} x the diagonal of M (the weighted joint "
        f"{M_J_SHARE_WEIGHTED:g} x: ten times stiffer, as the paper's held joints),",
        f"#   K_j* = M_j* ({OMEGA_JOINT:g} rad/s)^2, B_j* critical; diagonal of M "
        f"{_vec(d.M_diag)} kg m^2.",
        f"# - friction: the smallest eigenvalue of M along the circle is {d.M_min_path:.3g} kg m^2"
        " (the lightest",
        f"#   direction); {d.friction:g} Nms/rad puts ric_sim's explicit friction at dt "
        f"lambda_max(M^-1 B) = {DT * d.friction / d.M_min_path:.2f}"
        + (f" (capped at {FRICTION_MAX:g})." if d.friction >= FRICTION_MAX else "."),
        "# Floating-point parameters need a decimal point (ROS 2 types 90 as an integer).",
        "",
        "/**:",
        "  ros__parameters:",
        f"    urdf_path: {arm.urdf}",
        f"    ee_link: {arm.ee}",
        "    controlled_joints: [" + ", ".join(arm.joints) + "]",
        f"    initial_joint_angles_deg: {yaml_list(q0_deg)}",
        f"    friction: {_f(d.friction)}                    # [Nms/rad], every controlled joint",
        "",
        "ric_sim:",
        "  ros__parameters:",
        "    mode: lockstep",
        "    rate_hz: 1000.0",
        "    substeps: 1",
        "    deadline_s: 2.0",
        "    environment: free",
        "",
        "ric_controller:",
        "  ros__parameters:",
        "    use_sim_time: true",
        "    # consistent: the task loop is the target impedance, the joint impedance kept out",
        "    # of it (J M^-1 Gamma_c = 0); ric holds the weighted joint tighter and leaks",
        "    # M_e J M^-1 tau_joint into the task.",
        "    mode: consistent",
        f"    task: {task}",
        "    gravity_compensation: true",
        f"    M_e: {yaml_list(d.M_e)}",
        f"    B_e: {yaml_list(d.B_e)}",
        f"    K_e: {yaml_list(d.K_e)}",
        f"    M_j_des: {yaml_list(d.M_j)}   # [kg m^2]",
        f"    B_j_des: {yaml_list(d.B_j)}   # [Nms/rad]",
        f"    K_j_des: {yaml_list(d.K_j)}   # [Nm/rad]",
        f"    weight: {yaml_list(d.weight)}   # {wname} weighted",
        f"    # gravity at the start, g(q0) = {_vec(d.gravity)} Nm: the first command jumps to it,",
        f"    # so the rate limit is 1.25 x its largest entry (at least {TORQUE_STEP:g})",
        f"    max_torque_step: {_f(d.max_torque_step)}",
        "    # q_d_deg unset: theta_d is the initial posture",
        "    trajectory:",
        "      kind: circle",
        f"      t_f: {_f(T_F)}                       # one turn, eq. (19)'s quintic time law",
        "      turns: 1.0",
        "      start_s: 0.0",
        "    circle:",
        f"      centre_offset: {yaml_list(np.round(c.offset, 4))}   # radius {d.radius:g} m, below "
        "the start",
        f"      normal: {yaml_list(np.round(c.normal, 4))}   # the vertical plane facing the base",
        "    publish_internals: true",
        "",
    ]
    return "\n".join(lines)
