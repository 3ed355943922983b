"""``ric scenario new``: a scenario file written for an arm from its URDF alone.

Given the URDF, the end-effector link and the task (``pose``, l = 6, or ``position``,
l = 3), it

1. takes as controlled joints the movable joints on the chain from the root to the
   end-effector (every other movable joint, a gripper's, is held) and refuses a chain
   with no null space for the task (m <= l), or a link the URDF does not have;
2. picks the initial posture: random postures in the middle of the joint ranges, each
   with the circle the scenario draws (radius ``radius``, in the vertical plane facing
   the base, hanging below the start) followed by inverse kinematics (orientation held
   for a pose task), kept when every point of the circle is reached; of those, the one
   whose smallest singular value of the task Jacobian along the whole circle is largest,
   with the distance to the nearest joint limit along the circle counted in;
3. picks the weighted joint: the one the null-space motion moves most (the diagonal of
   the null-space projector I - J+ J at the start), unless ``weight`` names one;
4. scales the gains to the arm at that posture: the target inertia M_e from the arm's own
   task-space inertia Lambda = (J M^-1 J^T)^-1, the stiffness from a bandwidth (K_e =
   M_e omega^2), critical damping (B_e = 2 sqrt(K_e M_e)); the joint impedance from the
   joint-space inertia's diagonal M_ii (M_j* a share of it, K_j* from the joint
   bandwidth, critical damping); the viscous friction from the lightest direction of M
   (the smallest eigenvalue along the circle), so that the simulator's explicit friction
   stays at a tenth of its stability margin;
5. writes a commented ROS 2 params file, as the shipped ``config/scenarios/*.yaml``, that
   ``ric run --scenario FILE`` runs.

Each stage is a module of its own: 1 ``scenario_arm``, 2 ``scenario_posture``, 3 and 4
``scenario_gains`` (with the linearised loop that checks them), 5 ``scenario_file``; this one
runs them in order (:func:`design`) and is the command.

No rclpy here: the controller's own model (Pinocchio) does the kinematics and dynamics.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from .scenario_arm import TASK_DIMS, ScenarioError, load_arm
from .scenario_file import render, yaml_list
from .scenario_gains import (
    ERR_WEIGHT,
    STABLE_MARGIN,
    Design,
    derive,
    rest_leak,
    round_sig,
    slowest_eigenvalue,
)
from .scenario_posture import candidate_postures

RADIUS = 0.1  # [m] the circle's radius, shrunk for a short arm (RADIUS_OF_REACH x reach)
RADIUS_OF_REACH = 0.1
SCORE_SHARE = 0.6  # of the best score: postures counted as good
ERR_TASK = "--task {task!r}: one of {tasks}"
ERR_NO_NULL = (
    "no null space: the {task} task has l = {l} coordinates and the chain from {root!r} to "
    "{ee!r} has m = {m} joints ({joints}); the joint impedance needs m > l (redundancy). "
    "Use --task position (l = 3), or an end-effector with more joints before it"
)
ERR_EXISTS = "{path} exists; name another --out, or remove it"


def design(
    urdf: str,
    ee: str,
    task: str = "pose",
    weight: str | None = None,
    radius: float | None = None,
    seed: int = 0,
) -> Design:
    """Everything ``ric scenario new`` decides (module docstring); ScenarioError for what
    it refuses.

    Of the postures the circle can be drawn from (:func:`candidate_postures`), each with
    its gains (:func:`derive`), those whose closed loop, linearised at rest at the start
    and at points of the circle, is stable under ric and consistent (every eigenvalue's
    real part below -STABLE_MARGIN); of those within SCORE_SHARE of the best score, the one with the
    smallest leak of ric at rest (:func:`rest_leak`: metres, plus radians times the
    reach). With no such posture, the same choice among
    all, the file and the command saying that ric's loop is unstable there."""
    if task not in TASK_DIMS:
        raise ScenarioError(ERR_TASK.format(task=task, tasks=", ".join(TASK_DIMS)))
    arm = load_arm(urdf, ee)
    l, m = TASK_DIMS[task], len(arm.joints)
    if m <= l:
        raise ScenarioError(
            ERR_NO_NULL.format(
                task=task, l=l, root=arm.root, ee=ee, m=m, joints=", ".join(arm.joints)
            )
        )
    if weight is not None and weight not in arm.joints:
        raise ScenarioError(ERR_WEIGHT.format(name=weight, joints=", ".join(arm.joints)))
    reach = arm.model.chain_length()
    r = radius if radius is not None else round_sig(min(RADIUS, RADIUS_OF_REACH * reach), 2)
    designs = [derive(arm, task, c, r, weight) for c in candidate_postures(arm, task, r, seed)]
    for d in designs:
        d.slowest = {mode: slowest_eigenvalue(d, mode) for mode in ("ric", "consistent")}
    stable = [d for d in designs if max(d.slowest.values()) < -STABLE_MARGIN]
    pool = stable or designs
    top = max(d.check.score for d in pool)
    good = [d for d in pool if d.check.score >= SCORE_SHARE * top]
    for d in good:
        d.leak = rest_leak(d)
    best = min(good, key=lambda d: d.leak[0] + reach * d.leak[1])
    best.slowest["conventional"] = slowest_eigenvalue(best, "conventional")
    best.stable_postures = len(stable)
    best.postures = len(designs)
    return best


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="ric scenario new")
    p.add_argument(
        "--urdf",
        required=True,
        metavar="PATH",
        help="the arm's URDF (a path, or pybullet_data/<robot>.urdf)",
    )
    p.add_argument("--ee", required=True, metavar="LINK", help="the end-effector link")
    p.add_argument(
        "--task",
        choices=list(TASK_DIMS),
        default="pose",
        help="pose (l = 6, default) or position (l = 3)",
    )
    p.add_argument(
        "--weight",
        metavar="JOINT",
        help="the weighted joint (default: the one the null space moves most)",
    )
    p.add_argument(
        "--radius",
        type=float,
        metavar="M",
        help=f"the circle's radius [m] (default {RADIUS:g}, less on a short arm)",
    )
    p.add_argument("--seed", type=int, default=0, help="the posture search's seed (default 0)")
    p.add_argument(
        "--out",
        metavar="FILE",
        help="the scenario file to write (default: <robot>_<task>_circle.yaml)",
    )
    return p


def run_command(args: argparse.Namespace) -> int:
    """``ric scenario new`` with parsed ``args``: 0 with the file written, 2 refused."""
    try:
        if args.radius is not None and not (math.isfinite(args.radius) and args.radius > 0):
            raise ScenarioError(f"--radius {args.radius}: a length above 0 [m]")
        if args.out and Path(args.out).exists():  # before the search: it takes seconds
            raise ScenarioError(ERR_EXISTS.format(path=args.out))
        d = design(args.urdf, args.ee, args.task, args.weight, args.radius, args.seed)
        out = Path(args.out or f"{d.arm.name}_{args.task}_circle.yaml")
        if out.exists():
            raise ScenarioError(ERR_EXISTS.format(path=out))
    except ScenarioError as exc:
        print(f"ric scenario new: {exc}", file=sys.stderr)
        return 2
    cmd = f"ric scenario new --urdf {args.urdf} --ee {args.ee} --task {args.task}"
    if args.weight:
        cmd += f" --weight {args.weight}"
    if args.radius is not None:
        cmd += f" --radius {args.radius:g}"
    if args.seed:
        cmd += f" --seed {args.seed}"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(d, cmd))
    c = d.check
    print(
        f"{out}: {d.arm.name}, task {args.task}, joints {', '.join(d.arm.joints)}"
        + (f" (held: {', '.join(d.arm.held)})" if d.arm.held else "")
    )
    print(
        f"posture {yaml_list(np.round(np.degrees(c.q0), 1))} deg; along the {d.radius:g} m circle "
        f">= {c.margin_deg:.0f} deg from the limits, smallest singular value {c.sigma_min:.3f}"
    )
    print(f"weighted joint {d.arm.joints[d.weighted]}; friction {d.friction:g} Nms/rad")
    print(
        "linearised along the circle, largest real part: "
        + ", ".join(f"{k} {v:+.2f} /s" for k, v in d.slowest.items())
    )
    if not d.stable_postures:
        print(
            f"ric scenario new: warning: ric's loop is not stable at any of the {d.postures} "
            "postures that draw the circle; the file's mode is consistent",
            file=sys.stderr,
        )
    print(f"run it: ric run --scenario {out} [--mode ric|consistent|conventional]")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``ric scenario ARGS``: ``new`` and its options (exit 0, 2 refused)."""
    top = argparse.ArgumentParser(prog="ric scenario", description="scenario files")
    sub = top.add_subparsers(dest="what", required=True)
    build_parser(
        sub.add_parser(
            "new",
            help="write a scenario file for an arm from its URDF",
            description="Write a scenario file for an arm from its URDF alone: the "
            "controlled joints (the chain to --ee), a posture from which the task's circle is "
            "reached away from joint limits and singularities, the weighted joint (the one "
            "the null space moves most), gains scaled to the arm's inertia, the friction from "
            "its lightest direction. The file says where each value comes from; run it with "
            "ric run --scenario FILE.",
        )
    )
    return run_command(top.parse_args(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
