"""What a study's table says: ``summary.md`` (per grid cell and scenario: runs, failures,
the verdicts, mean / max of the metrics) and ``study.png``, and the weighted joints'
columns and labels they show."""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np

from .spec import SCENARIO, StudySpec


def _has(row: dict, column: str) -> bool:
    """Whether ``row`` has a value in ``column`` (a row read back from the table has every
    column of the table, empty where its run had no such metric)."""
    return row.get(column) not in (None, "")


def _number(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def summary(rows: list[dict], by: list[str], metrics: list[str]) -> str:
    """A Markdown table: per group of ``by`` columns, runs, failures, the stable runs
    (when the rows have the verdict), and mean / max of each metric column."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(str(r.get(b, "")) for b in by), []).append(r)
    verdict = any(_has(r, "stable") for r in rows)
    head = [*by, "runs", "failed"] + ["stable"] * verdict + [f"{m} mean / max" for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, rs in sorted(groups.items()):
        ok = [r for r in rs if not r.get("error")]
        cells = [*key, str(len(rs)), str(len(rs) - len(ok))]
        if verdict:
            cells.append(str(sum(str(r.get("stable")) == "True" for r in ok)))
        for m in metrics:
            v = np.array([_number(r.get(m)) for r in ok])
            v = v[np.isfinite(v)]
            cells.append(f"{v.mean():.3g} / {v.max():.3g}" if v.size else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def unhealthy_rows(rows: list[dict]) -> list[dict]:
    """The rows of runs that completed but were not healthy (metrics.md, Health)."""
    return [r for r in rows if not r.get("error") and str(r.get("healthy")) == "False"]


def joint_label(name: str) -> str:
    """A joint's name as a table's label: ``joint4`` as "joint 4" (the paper's arm's
    names), any other name as it is."""
    m = re.fullmatch(r"joint(\d+)", name)
    return f"joint {m[1]}" if m else name


def joints_text(held: tuple[int, ...]) -> str:
    """Joint indices (from 0) in words, numbered from 1: "joint 3", "joints 1 and 4",
    "joints 1, 2 and 5"."""
    n = [str(i + 1) for i in held]
    if len(n) < 2:
        return "joint " + "".join(n)
    return "joints " + ", ".join(n[:-1]) + " and " + n[-1]


def weighted_names(row: dict, prefix: str = "joint_excursion_deg.") -> list[str]:
    """The weighted joints' names of a study row (flattened metrics): those with a
    ``posture_error_max_deg.<name>`` column (metrics computes it for the weighted joints
    only), in the order of the row's ``prefix`` columns; every joint of those columns when
    the row has no posture error (a table written before it was kept)."""
    names = [c[len(prefix) :] for c in row if c.startswith(prefix) and _has(row, c)]
    held = [n for n in names if _has(row, f"posture_error_max_deg.{n}")]
    return held or names


WEIGHTED_EXCURSION = "joint_excursion_deg.<weighted>"  # a column per weighted joint
# a crank run's (the paper's: its weighted joints' excursion, a column per joint), then a
# position / pose run's (a scenario's: its weighted joints' posture error, a column per
# joint: `.*`), then any run's
SUMMARY_METRICS = (
    "crank_tracking_max_deg",
    "crank_tracking_rms_deg",
    WEIGHTED_EXCURSION,
    "position_error_max_mm",
    "position_error_rms_mm",
    "orientation_error_max_deg",
    "posture_error_max_deg.*",
    "torque_ripple_rms_nm",
    "check",
)


def _weighted_excursion(rows: list[dict]) -> list[str]:
    """The excursion columns of the weighted joints of ``rows`` (:func:`weighted_names`)."""
    names = dict.fromkeys(n for r in rows for n in weighted_names(r))
    return [f"joint_excursion_deg.{n}" for n in names]


def summary_metrics(rows: list[dict]) -> list[str]:
    """The columns of :data:`SUMMARY_METRICS` that ``rows`` have values in (``x.*``: every
    such ``x.<name>`` column; :data:`WEIGHTED_EXCURSION`: the weighted joints' excursion,
    of crank runs; the posture error columns, of position / pose runs)."""
    columns = list(dict.fromkeys(c for r in rows for c in r if _has(r, c)))
    crank = [r for r in rows if _has(r, "crank_tracking_max_deg")]
    out = []
    for m in SUMMARY_METRICS:
        if m == WEIGHTED_EXCURSION:
            out += [c for c in _weighted_excursion(crank) if c in columns]
        elif m == "posture_error_max_deg.*":  # a pose run's; a crank run's names joints
            if any(_has(r, "position_error_max_mm") for r in rows):
                out += sorted(c for c in columns if c.startswith(m[:-1]))
        elif m.endswith(".*"):
            out += sorted(c for c in columns if c.startswith(m[:-1]))
        elif m in columns:
            out.append(m)
    return out


def by_scenario(spec: StudySpec, rows: list[dict]) -> dict:
    """{scenario: its rows}, in the order of the spec's scenarios (one, None, without a
    ``scenario`` axis)."""
    if SCENARIO not in spec.grid:
        return {spec.scenario: rows}
    return {
        str(s): [r for r in rows if str(r.get(SCENARIO)) == str(s)] for s in spec.grid[SCENARIO]
    }


def _verdict_kind(rows: list[dict]) -> str:
    """Which verdict a table's ``stable`` is: the margin's (docs/metrics.md) or the
    torque's signals' (a study without ``margin``)."""
    if any(str(r.get("stable_by")) == "margin" for r in rows):
        return "the verdict from the stability margin along each path and the run"
    return "the torque's signals; set margin: K for the verdict from the margin"


def write_summary(spec: StudySpec, rows: list[dict], out: Path) -> Path:
    """``summary.md``: per grid cell, the runs, the failures, how many were stable, and
    mean / max of the metrics its runs have (of :data:`SUMMARY_METRICS`: a crank run's
    tracking and its weighted joints' excursion (the paper's joints 1 and 4), a pose run's
    end-effector and posture errors); a table per scenario of a ``scenario`` axis. Axes
    of one value are stated above the tables, not repeated in every row."""
    fixed = {n: v[0] for n, v in spec.grid.items() if len(v) == 1}
    by = [n for n in spec.grid if n not in fixed and n != SCENARIO]
    text = (
        f"# Study {spec.name}: {len(rows)} runs\n\n"
        f"Per cell of the grid ({', '.join(by) or 'no grid'}), over its repetitions and "
        "random draws; every row is in runs.csv.\n"
    )
    if fixed:
        text += "Every run: " + ", ".join(f"{n} = {v}" for n, v in fixed.items()) + ".\n"
    groups = by_scenario(spec, rows)
    for scenario, rs in groups.items():
        if SCENARIO in spec.grid:
            text += f"\n## Scenario {scenario}: {len(rs)} runs\n"
        text += "\n" + summary(rs, by, summary_metrics(rs))
    if any(_has(r, "stable") for r in rows):
        stable = sum(str(r.get("stable")) == "True" for r in rows)
        text += f"\n{stable} of {len(rows)} runs stable ({_verdict_kind(rows)}).\n"
    if any(_has(r, "healthy") for r in rows):
        healthy = sum(str(r.get("healthy")) == "True" for r in rows)
        text += (
            f"\n{healthy} of {len(rows)} runs healthy (deadlines, rejected inputs, finite "
            "values: each run's metrics.json names what broke).\n"
        )
    if any(_has(r, "control_ok") for r in rows):
        failed = [r for r in rows if str(r.get("control_ok")) == "False"]
        tripped = sum(int(r.get("guard.trips") or 0) > 0 for r in rows)
        text += (
            f"\n{len(failed)} of {len(rows)} runs where the controller failed (not stable, "
            f"task error diverged or the guard tripped; column control_ok); the guard "
            f"tripped in {tripped}.\n"
        )
    path = out / "summary.md"
    path.write_text(text)
    return path


# what a panel pair plots of a crank run and of a position / pose run: (error column, its
# axis label, the columns of the weighted joints' excursion, that axis's label)
FIGURE_KINDS = (
    (
        "crank_tracking_max_deg",
        "crank tracking error, max [deg]",
        (WEIGHTED_EXCURSION,),
        "excursion of the weighted joints, max [deg]",
    ),
    (
        "position_error_max_mm",
        "position error, max [mm]",
        ("posture_error_max_deg.",),
        "weighted joints' posture error, max [deg]",
    ),
)


def _weighted(row: dict, columns: tuple) -> float:
    """The largest of the ``columns`` of ``row`` (one ending in '.': every such column;
    :data:`WEIGHTED_EXCURSION`: the weighted joints' excursion columns)."""
    if WEIGHTED_EXCURSION in columns:
        columns = tuple(c for c in columns if c != WEIGHTED_EXCURSION) + tuple(
            _weighted_excursion([row])
        )
    v = [
        _number(row[c])
        for c in row
        if _has(row, c) and any(c == k or (k.endswith(".") and c.startswith(k)) for k in columns)
    ]
    return max(v) if v else math.nan


def write_figure(spec: StudySpec, rows: list[dict], out: Path) -> Path | None:
    """``study.png``: a panel pair per scenario (one without a ``scenario`` axis): per grid
    cell, the distribution of the tracking error (a crank run's) or of the position error
    (a pose run's) (left), and the trade-off of each run, the weighted joints' excursion
    (posture error) against that error (right), a run the verdict finds not stable as a
    cross; None when the table has no such metrics (a ``--check`` study)."""
    from ..analysis.figures import headless, save

    ok = [r for r in rows if not r.get("error")]
    panels = []
    for scenario, rs in by_scenario(spec, ok).items():
        for kind in FIGURE_KINDS:
            mine = [r for r in rs if _has(r, kind[0])]
            if mine:
                panels.append((scenario, kind, mine))
                break
    if not panels:
        return None
    plt = headless()
    by = [n for n in spec.grid if len(spec.grid[n]) > 1 and n != SCENARIO]
    fig, axes = plt.subplots(len(panels), 2, figsize=(14, 6 * len(panels)), squeeze=False)
    for (scenario, (err, err_label, held, held_label), rs), (left, right) in zip(panels, axes):
        cells: dict[str, list[dict]] = {}
        for r in rs:
            label = ", ".join(f"{n.rsplit('.', 1)[-1]}={r[n]}" for n in by) or "all"
            cells.setdefault(label, []).append(r)
        labels = sorted(cells)
        left.boxplot([[_number(r[err]) for r in cells[k]] for k in labels])
        left.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=7)
        left.set_ylabel(err_label)
        left.set_yscale("log")
        name = f"{spec.name}, {scenario}" if scenario else spec.name
        left.set_title(f"{name}: {err_label.split(',')[0]} per cell ({len(rs)} runs)")
        colours = plt.get_cmap("tab20" if len(labels) > 10 else "tab10").colors
        for k, colour in zip(labels, itertools.cycle(colours)):
            label = k  # on the cell's first marker drawn
            for stable, marker in ((True, "o"), (False, "x")):
                rk = [r for r in cells[k] if (str(r.get("stable")) != "False") == stable]
                if rk:
                    right.plot(
                        [_number(r[err]) for r in rk],
                        [_weighted(r, held) for r in rk],
                        marker,
                        color=colour,
                        alpha=0.6,
                        ms=4,
                        ls="none",
                        label=label,
                    )
                    label = None
        right.set_xscale("log")
        right.set_xlabel(err_label)
        right.set_ylabel(held_label)
        right.set_title("what each run traded (x: not stable)")
        right.legend(fontsize=6)
        for ax in (left, right):
            ax.grid(alpha=0.3, which="both")
    return save(fig, out / "study.png")
