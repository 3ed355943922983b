"""`ric compare`: the three control laws on one configuration, side by side."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from ..errors import RunError

MODES = ("conventional", "ric", "consistent")

CRANK_ROWS = (  # (label, getter, format)
    ("crank turned [deg]", lambda m: m["crank_angle_final_deg"], "{:.2f}"),
    ("crank tracking error, max [deg]", lambda m: m["crank_tracking_max_deg"], "{:.3f}"),
    ("crank tracking error, rms [deg]", lambda m: m["crank_tracking_rms_deg"], "{:.3f}"),
    ("radius error, max [mm]", lambda m: m["radius_error_max_mm"], "{:.3f}"),
)
# after a joint excursion row per joint of the run's (crank_rows)
CRANK_TAIL_ROWS = (
    ("peak torque [Nm]", lambda m: m["peak_torque_nm"], "{:.1f}"),
    ("impedance residual rms, phi [Nm]", lambda m: m["ee_impedance_residual_rms"]["phi"], "{:.4f}"),
    ("impedance residual rms, r [N]", lambda m: m["ee_impedance_residual_rms"]["r"], "{:.4f}"),
    ("control steps", lambda m: m["steps"], "{:d}"),
    ("wall time [s]", lambda m: m["wall_time_s"], "{:.2f}"),
)
# the verdict and the weakest stability margin along the path (docs/metrics.md)
VERDICT_ROWS = (
    ("stable", lambda m: "yes" if m.get("stable") else "no", "{}"),
    (
        "weakest stability margin [1/s]",
        lambda m: m.get("margin_weakest_per_s", float("nan")),
        "{:.1f}",
    ),
)


def _nested(key: str, sub: str):
    return lambda m: m[key][sub]


def _excursion_rows(m: dict, label=str) -> list:
    """A row per joint of ``m`` (one mode's metrics): its excursion, labelled by
    ``label`` of its name."""
    return [
        (f"{label(j)} excursion [deg]", _nested("joint_excursion_deg", j), "{:.2f}")
        for j in m["joint_excursion_deg"]
    ]


def crank_rows(m: dict) -> tuple:
    """The rows of a polar (crank) run's table, the paper's (``m``: one mode's metrics,
    for the arm's joint names): the crank's, each joint's excursion, the torque's and the
    impedance residual's."""
    from .summaries import joint_label

    return CRANK_ROWS + tuple(_excursion_rows(m, joint_label)) + CRANK_TAIL_ROWS


def task_rows(m: dict) -> tuple:
    """The rows of a position / pose run's table (``m``: one mode's metrics, for the
    joint names and what the run had: a wall, a disturbance)."""
    rows = [
        ("position error, max [mm]", lambda m: m["position_error_max_mm"], "{:.3f}"),
        ("position error, rms [mm]", lambda m: m["position_error_rms_mm"], "{:.3f}"),
        ("orientation error, max [deg]", lambda m: m["orientation_error_max_deg"], "{:.3f}"),
        ("orientation error, rms [deg]", lambda m: m["orientation_error_rms_deg"], "{:.3f}"),
    ]
    rows += _excursion_rows(m)
    rows += [
        (f"{j} posture error, max [deg]", _nested("posture_error_max_deg", j), "{:.3f}")
        for j in m.get("posture_error_max_deg", {})
    ]
    rows += [
        (f"{j} posture error, rms [deg]", _nested("posture_error_rms_deg", j), "{:.3f}")
        for j in m.get("posture_error_rms_deg", {})
    ]
    if "contact" in m:
        rows += [
            ("contact force, last 1 s mean [N]", _nested("contact", "force_mean_n"), "{:.3f}"),
            ("contact force, last 1 s std [N]", _nested("contact", "force_std_n"), "{:.4f}"),
            ("contact force, min in contact [N]", _nested("contact", "force_min_n"), "{:.3f}"),
            (
                "contact force asked for, K_e x depth [N]",
                _nested("contact", "expected_force_n"),
                "{:.3f}",
            ),
            ("losses of contact", _nested("contact", "losses"), "{:d}"),
        ]
    if m.get("disturbance"):
        rows += [
            (
                "position error from the push on, max [mm]",
                _nested("disturbance", "position_error_max_mm"),
                "{:.3f}",
            ),
            (
                "joint deviation from theta_d, max [deg]",
                _nested("disturbance", "posture_deviation_max_deg"),
                "{:.3f}",
            ),
            (
                "back at theta_d after the release [s]",
                _nested("disturbance", "recovery_s"),
                "{:.3f}",
            ),
        ]
    rows += [("peak torque [Nm]", lambda m: m["peak_torque_nm"], "{:.1f}")]
    rows += [
        (f"impedance residual rms, {n}", _nested("ee_impedance_residual_rms", n), "{:.4f}")
        for n in m.get("ee_impedance_residual_rms", {})
    ]
    rows += [
        ("control steps", lambda m: m["steps"], "{:d}"),
        ("wall time [s]", lambda m: m["wall_time_s"], "{:.2f}"),
    ]
    return tuple(rows)


def compare_table(metrics: dict) -> str:
    """Markdown table of the metrics of each mode (columns in ``metrics`` order): the
    paper's rows for a polar (crank) run (:func:`crank_rows`), :func:`task_rows` for a
    position / pose run."""
    modes = list(metrics)
    first = metrics[modes[0]]
    polar = first.get("task", "polar") == "polar"
    rows = (crank_rows(first) if polar else task_rows(first)) + VERDICT_ROWS
    lines = [
        "| metric | " + " | ".join(f"`{m}`" for m in modes) + " |",
        "|---|" + "---:|" * len(modes),
    ]
    for label, get, fmt in rows:
        lines.append(
            f"| {label} | " + " | ".join(fmt.format(get(metrics[m])) for m in modes) + " |"
        )
    return "\n".join(lines) + "\n"


class CompareFailed(RunError):
    """A mode's `ric run` ended without its metrics (it crashed or did not start); the
    message names each such mode, its exit code and what it said last."""


def _last_words(log: str, lines: int = 6) -> str:
    """The end of a run's output, where `ric run` says why it stopped."""
    tail = [line for line in log.strip().splitlines() if line.strip()][-lines:]
    return "\n".join("    " + line for line in tail)


def unhealthy(metrics: dict) -> dict:
    """{mode: its health problems} of the modes whose run was not healthy."""
    return {
        m: v.get("health_problems", []) for m, v in metrics.items() if not v.get("healthy", True)
    }


def compare(
    out: str | Path,
    config: str | None = None,
    jobs: int | None = None,
    progress=print,
    scenario: str | None = None,
    duration: float | None = None,
    margin: bool = True,
) -> dict:
    """Run every mode in lockstep (``jobs`` at a time, each `ric run` its own process and
    domain; ``duration`` [s] of simulated time, default the scenario's; ``margin`` false:
    no stability margin after each run, ``stable`` then the signal rule's), then write
    ``compare.png`` and ``compare.md`` into ``out``; the metrics of every mode.

    Every mode runs to its end, whatever the others do. A run that was not healthy still
    has its column (``compare.md`` names it and its problems under the table; the caller
    tells from :func:`unhealthy`). Raises:
        CompareFailed: a mode's run left no metrics; the others' runs stay in their
            folders, and no table or figure is written.
    """
    from ..analysis.plots import plot_compare
    from ..record.bag import refuse_existing_bag
    from ..running.jobs import run_jobs

    out = Path(out)
    for mode in MODES:  # before any run starts: a bag is never written over
        refuse_existing_bag(out / mode)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs or min(len(MODES), os.cpu_count() or 1)
    job_list = []
    for mode in MODES:
        cmd = [
            sys.executable,
            "-m",
            "ric_bringup.cli",
            "run",
            "--mode",
            mode,
            "--lockstep",
            "--no-plot",
            "--out",
            str(out / mode),
        ]
        if config:
            cmd += ["--config", str(config)]
        if scenario:
            cmd += ["--scenario", str(scenario)]
        if duration is not None:
            cmd += ["--duration", repr(float(duration))]
        if not margin:
            cmd.append("--no-margin")
        job_list.append((mode, cmd))
    progress(f"ric compare: {len(MODES)} runs, {jobs} at a time")
    results = run_jobs(job_list, jobs, progress)
    from ..analysis.control_verdict import CONTROL_FAILED_EXIT

    # exit 0: healthy; 3: not healthy, 4: its controller failed, its metrics written either
    # way; anything else: no result
    failed = {m: r for m, r in results.items() if r[0] not in (0, 3, CONTROL_FAILED_EXIT)}
    if failed:
        raise CompareFailed(
            "no comparison: "
            + "; ".join(
                f"the {m} run failed (exit code {code}), its last words:\n{_last_words(log)}"
                for m, (code, log) in failed.items()
            )
        )
    metrics = {m: json.loads((out / m / "metrics.json").read_text()) for m in MODES}
    if metrics[MODES[0]].get("task", "polar") == "polar" and scenario in (None, "paper"):
        what = "The paper's crank turn (one turn in 2 s, then 1 s at rest)"
    else:
        from ..running.scenarios import description, scenario_path

        what = (
            f"Scenario `{scenario}`: {description(scenario_path(scenario)).rstrip('.')}"
            if scenario
            else f"The configuration {config}"
        )
    (out / "compare.md").write_text(
        "# Conventional impedance control vs. RIC vs. dynamically consistent RIC\n\n"
        f"{what}, lockstep, same configuration for every mode.\n\n"
        + compare_table(metrics)
        + "".join(
            f"\n**The `{m}` run was not healthy**: {'; '.join(problems)}.\n"
            for m, problems in unhealthy(metrics).items()
        )
    )
    (out / "compare.json").write_text(json.dumps(metrics, indent=2))
    plot_compare({m: out / m for m in MODES}, out)
    return metrics
