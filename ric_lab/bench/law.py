"""`ric bench law`: one full control step (model evaluation + law) per mode and arm, median
and p99 µs, back to back and at 1 kHz; the figure of its cost against the number of joints."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ric_bringup.paths import PLANAR_URDF
from ric_controller.law import MODES, ControlState, Gains, Target, compute_torque
from ric_controller.model import RobotModel
from ric_controller.pose_task import PoseTask
from ric_controller.task import CartesianTask, PolarTask

from .chains import write_planar_chain

Q0_PLANAR = np.deg2rad([90.0, 30.0, -110.0, -40.0])
# l of each task kind of the cases
TASK_DIM = {"polar": 2, "cartesian2": 2, "cartesian3": 3, "pose": 6}


def _gains(m: int, l: int, mode: str) -> Gains:
    """Paper-like gains for any m, l: heavier impedance on the first and last joint."""
    if l == 2 and m == 4:
        return Gains.from_diagonals(
            [2.25e-3, 0.1],
            [0.45, 2.0],
            [22.5, 10.0],
            [0.001, 0.0001, 0.0001, 0.001],
            [2.0, 0.2, 0.2, 2.0],
            [1000.0, 100.0, 100.0, 1000.0],
            [50.0, 1.0, 1.0, 50.0],
            mode=mode,
            damping=1e-6,
        )
    w = np.ones(m)
    w[0] = w[-1] = 50.0
    return Gains(
        np.eye(l) * 0.1,
        np.eye(l) * 2.0,
        np.eye(l) * 10.0,
        np.diag(w * 2e-5),
        np.diag(w * 0.04),
        np.diag(w * 20.0),
        w,
        mode=mode,
        damping=1e-6,
    )


# The iiwa's cases: the posture of the iiwa_circle scenario
Q0_IIWA = np.deg2rad([0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0])


def _cases():
    """(case, model, q0, task kind) of every row: the paper's arm, the iiwa with the
    position task (l = 3) and the pose task (l = 6), and planar chains of m joints."""
    import pybullet_data

    yield "planar arm", RobotModel(PLANAR_URDF), Q0_PLANAR, "polar"
    iiwa = RobotModel(
        pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf", "lbr_iiwa_link_7", friction=0.5
    )
    yield "iiwa", iiwa, Q0_IIWA, "cartesian3"
    yield "iiwa pose", iiwa, Q0_IIWA, "pose"
    for m in (4, 8, 16, 32):
        q0 = np.full(m, 0.6 / m)
        q0[0] = 0.3
        yield f"planar chain m={m}", RobotModel(write_planar_chain(m)), q0, "cartesian2"


def law_inputs(model: RobotModel, q0: np.ndarray, task_kind: str, mode: str, rng=None):
    """(task, gains, target, states) of a case: the crank 0.15 m ahead (polar), the initial
    pose 1 cm and a few degrees away (pose), the initial point (cartesian); 64 states near
    ``q0`` (seeded: the same on every call)."""
    rng = rng or np.random.default_rng(0)
    m = model.m
    p0 = model.evaluate(q0, np.zeros(m)).p
    if task_kind == "polar":
        task = PolarTask(p0[:2] + np.array([0.15, 0.0]))
        x_d = np.array([math.pi, 0.15])
    elif task_kind == "pose":
        task = PoseTask()
        x_d = task.terms(model.evaluate(q0, np.zeros(m)), np.zeros(m)).x + np.array(
            [0.01, 0.0, -0.01, 0.05, -0.03, 0.02]
        )
    else:
        task = CartesianTask(2 if task_kind == "cartesian2" else 3)
        x_d = p0[: task.dim].copy()
    l = task.dim
    states = [
        ControlState(
            q0 + rng.normal(size=m) * 0.05,
            rng.normal(size=m) * 0.5,
            np.array([*rng.normal(size=2), 0.0]),
        )
        for _ in range(64)
    ]
    target = Target(x_d, np.zeros(l), np.zeros(l), q0, np.zeros(m), np.zeros(m))
    return task, _gains(m, l, mode), target, states


def time_law(
    model: RobotModel,
    q0: np.ndarray,
    task_kind: str,
    mode: str,
    n: int = 3000,
    rng=None,
    warm_s: float = 0.3,
    period_s: float = 0.0,
    between: str = "sleep",
) -> np.ndarray:
    """Wall time [µs] of ``n`` calls of :func:`compute_torque` at states near ``q0``, after
    ``warm_s`` of calls that are not timed.

    ``period_s`` > 0: one call per period, as a control loop at 1/period_s makes them,
    the thread ``between`` calls either asleep (``"sleep"``, as a node waits for its next
    state) or busy in a loop of its own (``"spin"``); 0: back to back."""
    if between not in ("sleep", "spin"):
        raise ValueError(f"between must be 'sleep' or 'spin', not {between!r}")
    task, gains, target, states = law_inputs(model, q0, task_kind, mode, rng)
    warm_until = time.perf_counter() + warm_s  # caches and clock frequency settle first
    while time.perf_counter() < warm_until:
        compute_torque(states[0], target, gains, model, task)
    out = np.empty(n)
    clock = time.perf_counter_ns
    period_ns = round(period_s * 1e9)
    due = clock()
    for i in range(n):
        if period_ns:
            due += period_ns
            if between == "sleep":
                time.sleep(max(0, due - clock()) * 1e-9)
            while clock() < due:  # the last microseconds of a sleep, or the whole spin
                pass
        s = states[i % 64]
        t0 = clock()
        compute_torque(s, target, gains, model, task)
        out[i] = (clock() - t0) / 1000.0
    return out


def bench_law(
    n: int = 3000,
    rounds: int = 3,
    warm_s: float = 0.3,
    progress=None,
    paced_n: int = 300,
    low_latency: bool = True,
) -> list[dict]:
    """Every case and mode timed in ``rounds`` interleaved rounds of ``n`` calls; each row
    reports the round with the lowest median (a virtual machine's neighbours slow some
    rounds down; the fastest round is the code's own cost). ``progress(text)``, if given,
    is told when each round starts.

    Then, if ``paced_n`` > 0, ``paced_n`` calls at 1 kHz, one per millisecond as the
    control loop makes them, once with the thread asleep between calls and once with it
    busy in a loop of its own (``median_1khz_sleep_us``, ``median_1khz_spin_us``), the
    CPUs held out of deep idle states as in ``loop`` and ``realtime`` (unless
    ``low_latency`` is False): what a step costs when the law's code and data have not
    just been used."""
    from ric_bringup.running.lowlatency import LowLatencyIdle

    cases = list(_cases())
    results: dict = {}
    for k in range(rounds):
        if progress is not None:
            progress(f"round {k + 1} of {rounds}: {len(cases)} arms x {len(MODES)} modes")
        for name, model, q0, kind in cases:
            for mode in MODES:
                us = time_law(model, q0, kind, mode, n, warm_s=warm_s)
                key = (name, mode)
                if key not in results or np.median(us) < np.median(results[key][2]):
                    results[key] = (model.m, TASK_DIM[kind], us)
    rows = {
        key: {
            "case": key[0],
            "m": m,
            "l": l,
            "mode": key[1],
            "median_us": float(np.median(us)),
            "p99_us": float(np.percentile(us, 99)),
            "rounds": rounds,
        }
        for key, (m, l, us) in results.items()
    }
    if paced_n > 0:
        if progress is not None:
            progress(
                f"at 1 kHz: {paced_n} calls per row, asleep and busy between calls "
                f"(about {2 * paced_n * len(rows) / 1000:.0f} s)"
            )
        with LowLatencyIdle(enabled=low_latency) as hold:
            for name, model, q0, kind in cases:
                for mode in MODES:
                    row = rows[(name, mode)]
                    for between in ("sleep", "spin"):
                        us = time_law(
                            model,
                            q0,
                            kind,
                            mode,
                            paced_n,
                            warm_s=warm_s,
                            period_s=1e-3,
                            between=between,
                        )
                        row[f"median_1khz_{between}_us"] = float(np.median(us))
                    row["low_latency_idle_1khz"] = hold.active
    return list(rows.values())


# issue 16: one control step of the iiwa with the pose task (m = 7, l = 6), median [µs]
POSE_TARGET_US = 45.0
MODE_COLORS = {"conventional": "tab:gray", "ric": "tab:blue", "consistent": "tab:orange"}


def plot_law(rows: list[dict], path: Path) -> Path:
    """Cost of one control step against the number of joints m (rows of
    :func:`bench_law`): median (solid) and p99 (dotted) of the planar chains per mode, and
    the planar arm and the iiwa (position and pose task) as single points."""
    from ric_bringup.analysis.figures import headless as _mpl
    from ric_bringup.analysis.figures import save as _save

    fig, ax = _mpl().subplots(figsize=(8, 5))
    markers = {"planar arm": "s", "iiwa": "^", "iiwa pose": "D"}
    for mode in MODES:
        color = MODE_COLORS.get(mode, "k")
        chain = sorted(
            (r["m"], r["median_us"], r["p99_us"])
            for r in rows
            if r["mode"] == mode and r["case"].startswith("planar chain")
        )
        if chain:
            m, med, p99 = zip(*chain)
            ax.plot(m, med, "o-", color=color, label=f"{mode}, planar chains: median")
            ax.plot(m, p99, ":", color=color, alpha=0.8, label=f"{mode}: p99")
        for r in rows:
            if r["mode"] == mode and r["case"] in markers:
                ax.plot(r["m"], r["median_us"], markers[r["case"]], color=color, ms=9, mec="k")
    for case, marker in markers.items():
        ax.plot([], [], marker, color="w", mec="k", ms=9, label=f"{case}: median")
    ms = sorted({r["m"] for r in rows})
    ax.set_xscale("log", base=2)
    ax.set_xticks(ms, [str(m) for m in ms])
    ax.set_ylim(bottom=0)
    ax.set_xlabel("joints m")
    ax.set_ylabel("one control step, model + law [µs]")
    ax.set_title("Cost of one control step against the number of joints", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)


def print_table(rows: list[dict]) -> None:
    """The law's rows; the 1 kHz columns where :func:`bench_law` measured them."""
    paced = all("median_1khz_sleep_us" in r for r in rows)
    head = f"{'case':<20} {'m':>3} {'l':>2} {'mode':<13} {'median µs':>10} {'p99 µs':>9}"
    print(head + (f" {'1 kHz asleep':>13} {'1 kHz busy':>11}" if paced else ""))
    for r in rows:
        line = (
            f"{r['case']:<20} {r['m']:>3} {r['l']:>2} {r['mode']:<13} "
            f"{r['median_us']:>10.1f} {r['p99_us']:>9.1f}"
        )
        if paced:
            line += f" {r['median_1khz_sleep_us']:>13.1f} {r['median_1khz_spin_us']:>11.1f}"
        print(line)
    if paced:
        print(
            "1 kHz columns: median of one call per millisecond, the thread asleep or busy "
            "in a loop of its own between calls"
        )
    pose = {r["mode"]: r["median_us"] for r in rows if r["case"] == "iiwa pose"}
    if pose:
        worst = max(pose.values())
        print(
            "iiwa, pose task (m = 7, l = 6): median "
            + ", ".join(f"{mode} {us:.1f} µs" for mode, us in pose.items())
            + f"; target {POSE_TARGET_US:g} µs: {'met' if worst <= POSE_TARGET_US else 'missed'}"
            + ("" if worst <= POSE_TARGET_US else " (by the slowest mode)")
        )
