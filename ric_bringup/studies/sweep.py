"""`ric sweep`: one lockstep `ric run` per cell of a grid of parameter values, a table and
a figure of the results with each run's stability verdict (judged from its torque signal,
see :func:`ric_bringup.analysis.metrics.torque_stability`).

An axis is a parameter of either node, ``ric_sim.NAME`` or ``ric_controller.NAME``, with
the values to take, or ``factor``: the desired joint impedance of the joints the weighting
W favours (the paper's joints 1 and 4, a scenario's weighted joints:
:func:`~ric_bringup.studies.spec.weighted_joints`) scaled, M_j* and K_j* by the factor and B_j*
by its square root (so the joints' natural frequency stays the same; their damping ratio
B/(2 sqrt(K M)) falls by the factor's square root). The default study is ``factor`` ×
``ric_controller.mode`` (the two projections): what "very large" joint impedance buys.
An axis of one value fixes that parameter for every run.

A sweep is a study (:mod:`ric_bringup.studies.study`) with a grid of its axes and one run per
cell: it runs on the study's engines (``--engine local|ray``, in-process by default, as
bit-identical ROS runs with ``--transport ros``), keeps the study's table (``runs.csv``,
one row per cell) and resumes from it, and writes its own table and figures from it.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import re
from pathlib import Path

from .engines import LocalEngine
from .runners import run_metrics
from .spec import (
    FACTOR,
    StudySpec,
    base_params,
    expand,
    params_of,
    scaled_gains,  # noqa: F401  (the sweep's factor, where it always was)
    settings_of,
    weighted_joints,
)
from .summaries import joint_label, joints_text
from .table import run_rows

PROJECTIONS = ("ric", "consistent")
DEFAULT_FACTORS = (1.0, 3.0, 10.0, 30.0, 50.0, 100.0)
MODE_AXIS = "ric_controller.mode"
NODES = ("ric_sim", "ric_controller")

ERR_AXIS = (
    "axis {text!r}: expected NAME=V1,V2,... with NAME 'factor', 'ric_sim.PARAM' or "
    "'ric_controller.PARAM'"
)
ERR_PARAM = "axis {name!r}: {node} has no parameter {param!r}"
ERR_KIND = (
    "axis {name!r}: {param} is a list parameter; an axis takes a numeric (or choice) parameter"
)
ERR_VALUE = "axis {name!r}: {value!r} is not a valid value ({reason})"
ERR_TWICE = "axis {name!r} given twice"


def _specs(node: str) -> dict:
    if node == "ric_sim":
        from ric_sim.node_params import SIM_PARAMS as specs
    else:
        from ric_controller.node_params import controller_params, shared_params

        specs = shared_params() + controller_params()
    return {s.name: s for s in specs}


def parse_axis(text: str) -> tuple[str, list]:
    """``NAME=V1,V2,...`` → (NAME, values typed as the parameter is); ValueError with the
    reason for an unknown parameter, a list parameter or a value out of its range."""
    name, sep, values = text.partition("=")
    name = name.strip()
    raw = [v.strip() for v in values.split(",") if v.strip()]
    if not sep or not raw:
        raise ValueError(ERR_AXIS.format(text=text))
    if name == FACTOR:
        kind, spec = float, None
    else:
        node, _, param = name.partition(".")
        if node not in NODES or not param:
            raise ValueError(ERR_AXIS.format(text=text))
        spec = _specs(node).get(param)
        if spec is None:
            raise ValueError(ERR_PARAM.format(name=name, node=node, param=param))
        kind = spec.kind
        if kind == "float[]":
            raise ValueError(ERR_KIND.format(name=name, param=param))
    out = []
    for v in raw:
        try:
            value = (
                {"true": True, "false": False}[v.lower()]
                if kind is bool
                else int(v)
                if kind is int
                else float(v)
                if kind is float
                else v
            )
        except (KeyError, ValueError):
            raise ValueError(
                ERR_VALUE.format(name=name, value=v, reason=f"a {kind.__name__}")
            ) from None
        reason = (
            spec.check(value)
            if spec is not None
            else (None if math.isfinite(value) and value > 0 else "a factor > 0")
        )
        if reason:
            raise ValueError(ERR_VALUE.format(name=name, value=v, reason=reason))
        out.append(value)
    return name, out


def default_axes(factors=DEFAULT_FACTORS) -> list[tuple[str, list]]:
    return [(FACTOR, [float(f) for f in factors]), (MODE_AXIS, list(PROJECTIONS))]


UNCLAMPED_NM = 1e6


def unclamped_params(m: int = 4) -> dict:
    """Parameters that lift every clamp on the torque (both nodes' limits far beyond any
    torque the arm takes, no rate limit) and the controller's guard, which would hold the
    arm once the loop diverges, so that the verdict sees what they would hide."""
    return {
        "ric_controller": {
            "torque_limits": [UNCLAMPED_NM] * m,
            "max_torque_step": 0.0,
            "guard.enabled": False,
        },
        "ric_sim": {"effort_limits": [UNCLAMPED_NM] * m},
    }


def cell_params(base: dict, cell: dict, unclamped: bool = False) -> dict:
    """{node: {name: value}} of one cell ({axis name: value}); with ``unclamped``, every
    torque clamp lifted (:func:`unclamped_params`)."""
    params: dict = unclamped_params(len(base["M_j_des"])) if unclamped else {}
    for node, values in params_of(cell, {"ric_controller": base}).items():
        params.setdefault(node, {}).update(values)
    return params


def cell_name(cell: dict) -> str:
    """A directory name for a cell, e.g. ``factor30-rate_hz4000``."""
    parts = []
    for name, value in cell.items():
        short = name.rpartition(".")[2]
        parts.append(f"{short}{value:g}" if isinstance(value, float) else f"{short}{value}")
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", "-".join(parts))


def judge(m: dict) -> dict:
    """One sweep row from a run's metrics; the verdict is the run's own (``stable``,
    from its torque signal). A position / pose run's row has the end-effector's position
    and orientation error in place of the crank's tracking, and the excursion of its
    weighted joints (those of ``posture_error_max_deg``) in place of each one's. A crank
    run's row has a ``<joint>_deg`` column per weighted joint, its excursion (the paper's
    ``joint1_deg``, ``joint4_deg``)."""
    exc = m["joint_excursion_deg"]
    held = list(m.get("posture_error_max_deg") or exc)
    if m.get("task", "polar") == "polar":
        row = {
            **{f"{j}_deg": exc[j] for j in held},
            "weighted_excursion_deg": max(exc[j] for j in held),
            "tracking_max_deg": m["crank_tracking_max_deg"],
            "tracking_rms_deg": m["crank_tracking_rms_deg"],
            "residual_rms_phi": m["ee_impedance_residual_rms"].get("phi", math.nan),
        }
    else:
        row = {
            "weighted_excursion_deg": max(exc[j] for j in held),
            "position_error_max_mm": m["position_error_max_mm"],
            "position_error_rms_mm": m["position_error_rms_mm"],
            "orientation_error_max_deg": m["orientation_error_max_deg"],
        }
    return {
        **row,
        "peak_torque_nm": m["peak_torque_nm"],
        "torque_saturation_fraction": m["torque_saturation_fraction"],
        "torque_rate_limited_fraction": m["torque_rate_limited_fraction"],
        "torque_ripple_rms_nm": m["torque_ripple_rms_nm"],
        "stable": bool(m["stable"]),
        # the verdict's evidence: the torque's signal rule, and the weakest margin along
        # the path (left out when none was computed: a table's empty cell)
        "stable_signals": bool(m.get("stable_signals", m["stable"])),
        **(
            {"margin_weakest_per_s": m["margin_weakest_per_s"]}
            if "margin_weakest_per_s" in m
            else {}
        ),
        # a lockstep run refuses nothing and misses no deadline unless something else
        # (a stray publisher in its domain, say) disturbed it: its numbers are suspect
        "rejected_inputs": m["rejected_inputs"],
        "missed_deadlines": m["missed_deadlines"],
        "healthy": bool(m.get("healthy", True)),
    }


def _disturbed(names: list, rows: dict) -> str:
    """A note naming the runs that refused inputs or missed deadlines (empty if none)."""
    bad = [
        f"{cell_name(dict(zip(names, key)))} ({r['rejected_inputs']} rejected inputs, "
        f"{r['missed_deadlines']} missed deadlines)"
        for key, r in rows.items()
        if r["rejected_inputs"] or r["missed_deadlines"]
    ]
    return (
        "\n**Disturbed runs** (their numbers are suspect): " + "; ".join(bad) + "\n" if bad else ""
    )


def _cell_text(value) -> str:
    return f"{value:g}" if isinstance(value, float) else f"`{value}`"


def _tracking(r: dict) -> float:
    return r["tracking_max_deg"] if "tracking_max_deg" in r else r["position_error_max_mm"]


def _polar(rows: dict) -> bool:
    return all("tracking_max_deg" in r for r in rows.values())


def _track(r: dict) -> str:
    """A cell's tracking in a word: the crank's, or the end-effector's position error."""
    return (
        f"track {r['tracking_max_deg']:.3g}°"
        if "tracking_max_deg" in r
        else f"pos {r['position_error_max_mm']:.3g} mm"
    )


def _joint_columns(r: dict) -> list[str]:
    """The ``<joint>_deg`` columns of a crank run's sweep row (:func:`judge`), in its
    order: those of no other meaning (not one of judge's others, not a parameter's)."""
    return [
        k for k in r if k.endswith("_deg") and k not in _JUDGED and not any(c in k for c in ".[")
    ]


def sweep_table(axes: list, rows: dict) -> str:
    names = [n for n, _ in axes]
    polar = _polar(rows)
    joints = list(dict.fromkeys(k for r in rows.values() for k in _joint_columns(r)))
    head = (
        "".join(f"{joint_label(k[: -len('_deg')])} [deg] | " for k in joints)
        + "tracking max [deg] | tracking rms [deg]"
        if polar
        else "weighted joints, excursion max [deg] | position error max [mm] | "
        "position error rms [mm] | orientation error max [deg]"
    )
    lines = [
        "| " + " | ".join(names) + f" | {head} | peak torque [Nm] | at limit [%] | "
        "rate-limited [%] | ripple rms [Nm] | margin [1/s] | stable |",
        # right-aligned numbers: the axes, the run's (its joints' and tracking's, or the
        # pose errors), the torque's and the margin; the verdict
        "|" + "---:|" * (len(names) + (len(joints) + 2 if polar else 4) + 5) + "---|",
    ]
    for key, r in rows.items():
        cells = (
            "".join(f"{r[k]:.2f} | " if k in r else "- | " for k in joints)
            + f"{r['tracking_max_deg']:.3f} | {r['tracking_rms_deg']:.3f} | "
            if polar
            else f"{r['weighted_excursion_deg']:.2f} | {r['position_error_max_mm']:.3f} "
            f"| {r['position_error_rms_mm']:.3f} | {r['orientation_error_max_deg']:.3f} | "
        )
        lines.append(
            "| "
            + " | ".join(_cell_text(v) for v in key)
            + " | "
            + cells
            + f"{r['peak_torque_nm']:.1f} | "
            f"{100 * r['torque_saturation_fraction']:.1f} | "
            f"{100 * r['torque_rate_limited_fraction']:.1f} | "
            f"{r['torque_ripple_rms_nm']:.3f} | "
            f"{_margin_text(r.get('margin_weakest_per_s'))} | "
            f"{'yes' if r['stable'] else '**no**'} |"
        )
    return "\n".join(lines) + "\n"


def _margin_text(v) -> str:
    """The weakest margin's cell: −σ [1/s], ``-`` when the run computed none."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "-"
    return "-" if math.isnan(v) else f"{v:.3g}"


def plot_grid(axes: list, rows: dict, path: Path, unclamped: bool = False) -> Path:
    """The verdict of every cell: the first axis of several values across, the others of
    several values (their combinations) up; each cell green (stable) or red (not), with
    its tracking error, torque ripple and time at a limit written in. Axes of one value
    are named in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    varied = [i for i, (_, v) in enumerate(axes) if len(v) > 1] or [0]
    fixed = [f"{n} = {_tick(v[0])}" for i, (n, v) in enumerate(axes) if i not in varied]
    xi, up = varied[0], varied[1:]
    xs = axes[xi][1]
    ys = list(itertools.product(*(axes[i][1] for i in up)))  # [()] with no second axis
    fig, ax = plt.subplots(figsize=(max(6.0, 1.45 * len(xs) + 2.5), max(3.2, 1.0 * len(ys) + 2.2)))
    for key, r in rows.items():
        cx = xs.index(key[xi])
        cy = ys.index(tuple(key[i] for i in up))
        color = "#b7e4b0" if r["stable"] else "#f2a7a0"
        ax.add_patch(plt.Rectangle((cx - 0.48, cy - 0.46), 0.96, 0.92, color=color))
        ax.text(
            cx,
            cy,
            f"{'stable' if r['stable'] else 'UNSTABLE'}\n"
            f"{_track(r)}\nripple {r['torque_ripple_rms_nm']:.2g} Nm"
            f"\nat limit {100 * r['torque_saturation_fraction']:.0f} %",
            ha="center",
            va="center",
            fontsize=7.5,
        )
    ax.set_xlim(-0.5, len(xs) - 0.5)
    ax.set_ylim(-0.5, len(ys) - 0.5)
    ax.set_xticks(range(len(xs)), [_tick(v) for v in xs])
    ax.set_xlabel(axes[xi][0])
    if up:
        ax.set_yticks(range(len(ys)), [", ".join(_tick(v) for v in y) for y in ys])
        ax.set_ylabel(", ".join(axes[i][0] for i in up))
    else:
        ax.set_yticks([])
    title = "Stability verdict per run (from the commanded torque)" + (
        ", torque clamps lifted" if unclamped else ""
    )
    if fixed:
        title += "\n" + ", ".join(fixed)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _tick(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def plot_tradeoff(rows: dict, fi: int, pi: int, path: Path) -> Path:
    """The factor × projection study: excursion of joints 1 and 4 against the crank's
    tracking error, one line per projection, unstable runs marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    for proj, color in zip(PROJECTIONS, ("tab:orange", "tab:blue")):
        pts = sorted(((k[fi], r) for k, r in rows.items() if k[pi] == proj), key=lambda x: x[0])
        x = [_tracking(r) for _, r in pts]
        y = [r["weighted_excursion_deg"] for _, r in pts]
        ax.plot(x, y, "-", color=color, alpha=0.6)
        for f, r in pts:
            marker = "o" if r["stable"] else "X"
            ax.plot(
                _tracking(r),
                r["weighted_excursion_deg"],
                marker,
                color=color,
                ms=8 if r["stable"] else 11,
                mec="k" if not r["stable"] else color,
            )
            ax.annotate(
                f"×{f:g}",
                (_tracking(r), r["weighted_excursion_deg"]),
                textcoords="offset points",
                xytext=(6, 4),
                fontsize=8,
                color=color,
            )
        ax.plot([], [], "o-", color=color, label=f"{proj} projection")
    ax.plot([], [], "X", color="0.3", ms=10, label="unstable run (torque verdict)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if _polar(rows):
        ax.set_xlabel("crank tracking error, max [deg]  (end-effector)")
        ax.set_ylabel("excursion of joints 1 and 4, max [deg]")
        ax.set_title(
            "Joint impedance of joints 1 and 4 scaled by the factor: what each projection trades",
            fontsize=10,
        )
    else:
        ax.set_xlabel("end-effector position error, max [mm]")
        ax.set_ylabel("excursion of the weighted joints, max [deg]")
        ax.set_title(
            "Joint impedance of the weighted joints scaled by the factor: what "
            "each projection trades",
            fontsize=10,
        )
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep_runner(row: dict, spec: dict, out_dir: str, transport: str = "inproc") -> dict:
    """One cell's lockstep run (study runner, in ``out_dir/runs/<cell name>``): its sweep
    row (:func:`judge`)."""
    m, _ = run_metrics(row, spec, out_dir, transport)
    return judge(m)


_INTS = ("rejected_inputs", "missed_deadlines")
# judge's columns (besides a crank run's weighted joints', `<joint>_deg`): a crank
# run's, a position / pose run's, both
_JUDGED = (
    "weighted_excursion_deg",
    "tracking_max_deg",
    "tracking_rms_deg",
    "residual_rms_phi",
    "position_error_max_mm",
    "position_error_rms_mm",
    "orientation_error_max_deg",
    "peak_torque_nm",
    "torque_saturation_fraction",
    "torque_rate_limited_fraction",
    "torque_ripple_rms_nm",
    *_INTS,
    "stable",
    "margin_weakest_per_s",
    "stable_signals",
    "healthy",
)
_BOOLS = ("stable", "stable_signals", "healthy")


def _typed(row: dict) -> dict:
    """A sweep row as :func:`judge` gives it, from a study row (its table's text when
    read back: the floats' text is their repr, so the numbers are the same; a column
    the run's task has not is empty there, and left out)."""
    # a crank run's joints first, as judge has them
    out = {k: float(row[k]) for k in _joint_columns(row) if row[k] not in ("", None)}
    for k in _JUDGED:
        v = row.get(k, "")
        if v == "":
            continue
        out[k] = (
            v
            if not isinstance(v, str)
            else v == "True"
            if k in _BOOLS
            else int(v)
            if k in _INTS
            else float(v)
        )
    return out


def sweep(
    out: str | Path,
    factors=DEFAULT_FACTORS,
    duration: float | None = None,
    config: str | Path | None = None,
    jobs: int | None = None,
    progress=print,
    axes: list[tuple[str, list]] | None = None,
    unclamped: bool = False,
    engine=None,
    transport: str = "inproc",
    scenario: str | Path | None = None,
    margin: int = 0,
) -> dict:
    """One lockstep run per cell of ``axes`` ([(name, values), ...]; default: ``factors``
    × the two projections), as a study with a grid of the axes on ``engine`` (default:
    ``jobs`` local worker processes), each run ``transport`` (inproc or ros). Writes
    runs.csv (the study's table: a sweep started again runs only the cells it lacks),
    sweep.md, sweep.json, sweep.png (the verdict per cell) and, for a factor × projection
    study, tradeoff.png into ``out``; each run's folder is ``out/runs/<cell name>``;
    ``unclamped`` lifts every torque clamp in every run; every run starts from
    ``scenario`` (with ``config`` over it) or ``config``; ``margin``: postures of each
    run's stability margin (0: none, the verdict from the torque's signals). Returns
    {(value per axis, ...): row}; RuntimeError naming the cells whose runs failed (the
    others are in runs.csv)."""
    out = Path(out)
    axes = axes or default_axes(factors)
    names = [n for n, _ in axes]
    if len(set(names)) != len(names):
        raise ValueError(ERR_TWICE.format(name=next(n for n in names if names.count(n) > 1)))
    config = str(config) if config is not None else None
    scenario = str(scenario) if scenario is not None else None
    base = base_params(config, scenario)["ric_controller"]  # RunError: no such scenario
    grid = dict(axes)
    if unclamped:
        m = len(base["M_j_des"])
        grid.update(
            {
                f"{node}.{k}": [v]
                for node, values in unclamped_params(m).items()
                for k, v in values.items()
            }
        )
    spec = StudySpec(
        name="sweep", config=config, scenario=scenario, duration=duration, grid=grid, margin=margin
    )
    rows = [{**r, "dir": cell_name({n: r["inputs"][n] for n in names})} for r in expand(spec)]
    engine = engine or LocalEngine(jobs)
    results = run_rows(
        rows,
        out,
        engine,
        functools.partial(sweep_runner, transport=transport),
        settings_of(spec),
        "ric sweep",
        progress,
    )
    failed = [f"{r['dir']}: {res['error']}" for r, res in zip(rows, results) if res["error"]]
    if failed:
        raise RuntimeError(
            f"{len(failed)} of {len(rows)} runs failed (the others are in "
            f"{out / 'runs.csv'}): " + "; ".join(failed)
        )
    rows = {tuple(r["inputs"][n] for n in names): _typed(res) for r, res in zip(rows, results)}
    held = weighted_joints(base)
    joints = joints_text(held)
    from ..analysis.metrics import (
        RATE_LIMITED_LIMIT,
        RIPPLE_GROWTH_LIMIT,
        RIPPLE_LIMIT_NM,
        SATURATION_LIMIT,
    )

    (out / "sweep.md").write_text(
        "# Sweep: "
        + " × ".join(names)
        + (", torque clamps lifted" if unclamped else "")
        + "\n\n"
        + (
            (f"`factor`: M_j*, K_j* of {joints} times the factor, B_j* times its square root. ")
            if FACTOR in names
            else ""
        )
        + (
            "Stable = finite commanded torque, the sampled loop stable at "
            f"{margin} postures of the run's path (its margin, the decay rate of a deviation "
            "parked there with the clamps lifted, above 0: the weakest in `margin`) and no "
            "oscillation the measured force does not explain at the end of the run "
            "(docs/metrics.md).\n\n"
            if margin
            else f"Stable = finite commanded torque, at a torque limit in at most "
            f"{100 * SATURATION_LIMIT:g} % of the steps, at the rate limit in at most "
            f"{100 * RATE_LIMITED_LIMIT:g} %, a ripple (its second difference) that grows less "
            f"than {RIPPLE_GROWTH_LIMIT:g}-fold and, over the run's last quarter, less than "
            f"{RIPPLE_LIMIT_NM:g} Nm of it that the measured force does not explain "
            "(docs/metrics.md, the torque's signals), judged from each recording.\n\n"
        )
        + sweep_table(axes, rows)
        + _disturbed(names, rows)
    )
    (out / "sweep.json").write_text(
        json.dumps([{**dict(zip(names, key)), **r} for key, r in rows.items()], indent=2)
    )
    plot_grid(axes, rows, out / "sweep.png", unclamped)
    if FACTOR in names and MODE_AXIS in names:
        plot_tradeoff(rows, names.index(FACTOR), names.index(MODE_AXIS), out / "tradeoff.png")
    return rows
