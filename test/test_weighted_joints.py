"""The weighted joints come from the run's configuration (its weights, the arm's joint
names), not from the paper's arm: the table builders of `ric compare`, `ric sweep` and
`ric study` on an iiwa-like crank run (weighted joint lbr_iiwa_joint_3) and on the
paper's (joints 1 and 4). Pure functions on metrics dicts; no run."""

from __future__ import annotations

import math

import pytest

from ric_bringup.studies import runners, summaries
from ric_bringup.studies.compare import compare_table
from ric_bringup.studies.runners import flatten
from ric_bringup.studies.spec import scaled_gains, weighted_joints
from ric_bringup.studies.summaries import joint_label, joints_text, summary_metrics, weighted_names
from ric_bringup.studies.sweep import _typed, judge, sweep_table

IIWA = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
PAPER = [f"joint{i}" for i in range(1, 5)]


def crank_metrics(names: list[str], held: list[str], scale: float = 1.0) -> dict:
    """A crank run's metrics as metrics.py writes them (the keys the tables read): joint
    i's excursion i * scale degrees, a posture error for the weighted joints ``held``."""
    exc = {n: scale * (i + 1) for i, n in enumerate(names)}
    return {
        "task": "polar",
        "mode": "ric",
        "crank_angle_final_deg": 360.0,
        "crank_tracking_max_deg": 3.25,
        "crank_tracking_rms_deg": 1.125,
        "radius_error_max_mm": 0.5,
        "joint_excursion_deg": exc,
        "held_joint_excursion_deg": {},
        "posture_error_max_deg": {n: exc[n] / 2 for n in held},
        "posture_error_rms_deg": {n: exc[n] / 4 for n in held},
        "peak_torque_nm": 12.5,
        "ee_impedance_residual_rms": {"phi": 0.01, "r": 0.02},
        "steps": 3000,
        "wall_time_s": 1.5,
        "torque_saturation_fraction": 0.0,
        "torque_rate_limited_fraction": 0.0,
        "torque_ripple_rms_nm": 0.05,
        "stable": True,
        "rejected_inputs": 0,
        "missed_deadlines": 0,
        "healthy": True,
    }


def _labels(table: str) -> list[str]:
    return [line.split(" | ")[0].lstrip("| ") for line in table.splitlines()[2:]]


def test_the_weighted_joints_are_those_weighted_above_the_smallest():
    def w(weight, m=None):  # the two parameters it reads, as a run resolves them
        return weighted_joints({"weight": weight, "M_j_des": [1.0] * (m or len(weight))})

    assert w([50.0, 1.0, 1.0, 50.0]) == (0, 3)  # the paper's
    assert w([1.0, 1.0, 50.0, 1.0, 1.0, 1.0, 1.0]) == (2,)
    # no joint favoured: every joint, as metrics' posture error takes them
    assert w([2.0] * 7) == tuple(range(7))
    assert w([], 3) == (0, 1, 2)
    base = {
        "weight": [1.0, 1.0, 50.0, 1.0, 1.0, 1.0, 1.0],
        "M_j_des": [1.0] * 7,
        "B_j_des": [1.0] * 7,
        "K_j_des": [10.0] * 7,
    }
    g = scaled_gains(base, 9.0)
    assert g["K_j_des"] == [10.0, 10.0, 90.0, 10.0, 10.0, 10.0, 10.0]
    assert g["B_j_des"] == [1.0, 1.0, 3.0, 1.0, 1.0, 1.0, 1.0]
    assert joints_text((0, 3)) == "joints 1 and 4"
    assert joints_text((2,)) == "joint 3"
    assert joints_text((0, 1, 4)) == "joints 1, 2 and 5"
    assert joint_label("joint4") == "joint 4"
    assert joint_label("lbr_iiwa_joint_3") == "lbr_iiwa_joint_3"


def test_compare_tables_an_iiwa_crank_run_by_its_joint_names():
    ms = {
        mode: {**crank_metrics(IIWA, ["lbr_iiwa_joint_3"], scale), "mode": mode}
        for mode, scale in (("conventional", 1.0), ("ric", 0.5))
    }
    table = compare_table(ms)
    labels = _labels(table)
    assert [x for x in labels if "excursion" in x] == [f"{n} excursion [deg]" for n in IIWA]
    row = next(line for line in table.splitlines() if line.startswith("| lbr_iiwa_joint_3 "))
    assert row == "| lbr_iiwa_joint_3 excursion [deg] | 3.00 | 1.50 |"
    assert "joint 1 excursion [deg]" not in labels


def test_compare_keeps_the_papers_rows():
    table = compare_table({"ric": crank_metrics(PAPER, ["joint1", "joint4"])})
    labels = _labels(table)
    assert labels[4:8] == [f"joint {i} excursion [deg]" for i in range(1, 5)]
    assert "| joint 4 excursion [deg] | 4.00 |" in table


def test_a_sweep_row_of_an_iiwa_crank_run_has_its_weighted_joints_column():
    m = crank_metrics(IIWA, ["lbr_iiwa_joint_3"])
    row = judge(m)
    assert list(row)[:2] == ["lbr_iiwa_joint_3_deg", "weighted_excursion_deg"]
    assert row["lbr_iiwa_joint_3_deg"] == 3.0 == row["weighted_excursion_deg"]
    assert "joint1_deg" not in row and "joint4_deg" not in row
    rows = {(1.0,): row, (3.0,): judge(crank_metrics(IIWA, ["lbr_iiwa_joint_3"], 3.0))}
    lines = sweep_table([("factor", [1.0, 3.0])], rows).splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    assert head[:4] == [
        "factor",
        "lbr_iiwa_joint_3 [deg]",
        "tracking max [deg]",
        "tracking rms [deg]",
    ]
    assert len(lines[1].strip("|").split("|")) == len(head)  # the separator fits
    assert lines[3].startswith("| 3 | 9.00 | 3.250 | 1.125 | 12.5 |")
    # read back from runs.csv (text), typed as judge gave it, the joint's column first
    text = {"run_id": 0, "factor": "1.0", **{k: str(v) for k, v in row.items()}, "error": ""}
    assert _typed(text) == row and list(_typed(text))[:2] == list(row)[:2]


def test_a_sweep_row_of_the_paper_keeps_its_columns():
    m = crank_metrics(PAPER, ["joint1", "joint4"])
    row = judge(m)
    assert list(row)[:3] == ["joint1_deg", "joint4_deg", "weighted_excursion_deg"]
    assert (row["joint1_deg"], row["joint4_deg"], row["weighted_excursion_deg"]) == (1, 4, 4)
    head = sweep_table([("factor", [1.0])], {(1.0,): row}).splitlines()[0]
    assert head.startswith("| factor | joint 1 [deg] | joint 4 [deg] | tracking max [deg] |")


def _study_rows(names: list[str], held: list[str]) -> list[dict]:
    """Study rows of crank runs as _run_row keeps their metrics, flattened."""
    keep = runners.KEEP + ("posture_error_max_deg",)
    rows = []
    for i, mode in enumerate(("ric", "consistent")):
        m = crank_metrics(names, held, 1.0 + i)
        rows.append(
            {"run_id": i, "ric_controller.mode": mode, **flatten({k: m[k] for k in keep if k in m})}
        )
    return rows


def test_a_study_summary_shows_the_weighted_joints_excursion():
    rows = _study_rows(IIWA, ["lbr_iiwa_joint_3"])
    assert weighted_names(rows[0]) == ["lbr_iiwa_joint_3"]
    cols = summary_metrics(rows)
    assert "joint_excursion_deg.lbr_iiwa_joint_3" in cols
    assert not [c for c in cols if c.startswith("posture_error")]  # a crank run's: names only
    assert [c for c in cols if c.startswith("joint_excursion")] == [
        "joint_excursion_deg.lbr_iiwa_joint_3"
    ]
    held = summaries.FIGURE_KINDS[0][2]
    assert summaries._weighted(rows[1], held) == 6.0  # joint 3's excursion, scale 2
    paper = _study_rows(PAPER, ["joint1", "joint4"])
    assert [c for c in summary_metrics(paper) if c.startswith("joint_")] == [
        "joint_excursion_deg.joint1",
        "joint_excursion_deg.joint4",
    ]
    assert summaries._weighted(paper[0], held) == 4.0


def test_a_row_read_back_from_a_table_has_its_weighted_joints_where_it_has_values():
    row = _study_rows(IIWA, ["lbr_iiwa_joint_3"])[0]
    # a table's row has every column of the table: empty where its run had none
    row["posture_error_max_deg.lbr_iiwa_joint_5"] = ""
    assert weighted_names(row) == ["lbr_iiwa_joint_3"]
    # a row without posture error (a table written before it was kept): every joint
    old = {k: v for k, v in row.items() if not k.startswith("posture_error")}
    assert weighted_names(old) == IIWA
    assert math.isnan(summaries._weighted({}, summaries.FIGURE_KINDS[0][2]))


@pytest.mark.parametrize("names", [IIWA, PAPER])
def test_the_tables_never_read_a_joint_the_arm_has_not(names):
    m = crank_metrics(names, names[2:3])
    compare_table({"ric": m})  # no KeyError on either arm
    sweep_table([("factor", [1.0])], {(1.0,): judge(m)})
