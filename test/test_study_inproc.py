"""A study's runs in-process: a row of ``ric study`` (``--transport inproc``, its
default) is what ``ric run --transport inproc`` gives for the row's own params file."""

from __future__ import annotations

import json
import subprocess
import textwrap

from procs import RIC

from ric_bringup.studies.engines import LocalEngine
from ric_bringup.studies.runners import KEEP, flatten, inproc_runner
from ric_bringup.studies.spec import load_spec
from ric_bringup.studies.study import run_study


def test_an_inproc_study_row_is_the_inproc_run_of_its_params_file(tmp_path):
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(
        textwrap.dedent("""
        name: one
        duration: 1.0
        seed: 3
        grid:
          ric_controller.mode: [consistent]
        random:
          ric_controller.force_filter_tau_s: {uniform: [0.02, 0.08]}
          ric_sim.crank.friction: {uniform: [0.0, 0.2]}
    """)
    )
    rows = run_study(
        load_spec(spec_file),
        tmp_path / "study",
        LocalEngine(jobs=1),
        inproc_runner,
        progress=lambda s: None,
    )
    assert len(rows) == 1 and not rows[0]["error"], rows
    row = rows[0]
    out = tmp_path / "run"
    p = subprocess.run(
        [
            RIC,
            "run",
            "--transport",
            "inproc",
            "--config",
            row["params_file"],
            "--duration",
            "1.0",
            "--out",
            str(out),
            "--no-plot",
            "--no-margin",  # as the study, whose spec asks for no margin
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    # the drawn parameters reached the run
    params = m["parameters"]
    assert (
        params["ric_controller"]["force_filter_tau_s"] == row["ric_controller.force_filter_tau_s"]
    )
    assert params["ric_sim"]["crank.friction"] == row["ric_sim.crank.friction"] > 0.0
    assert params["ric_controller"]["mode"] == "consistent"
    expected = {k: v for k, v in flatten({k: m[k] for k in KEEP if k in m}).items()}
    assert expected and "crank_tracking_max_deg" in expected
    assert {k: row[k] for k in expected} == expected


TWO_SCENARIOS = """
    name: two
    duration: 0.3
    seed: 4
    grid:
      scenario: [paper, iiwa_circle]
      ric_controller.mode: [consistent]
      factor: [2.0]
"""


def test_a_study_over_two_scenarios_runs_each_row_in_its_own(tmp_path):
    """A ``scenario`` axis: each row runs its scenario (the paper's crank, the iiwa's
    pose task) with its own metrics, its ``factor`` scales that scenario's weighted joints
    (the paper's 1 and 4, the iiwa's 3), the summary has a table of each kind, and the
    study started again runs nothing."""
    from ric_bringup.studies.summaries import write_summary
    from ric_bringup.studies.table import read_table

    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(textwrap.dedent(TWO_SCENARIOS))
    spec, out = load_spec(spec_file), tmp_path / "study"
    rows = run_study(spec, out, LocalEngine(jobs=1), inproc_runner, progress=lambda s: None)
    assert [r["scenario"] for r in rows] == ["paper", "iiwa_circle"]
    assert not any(r["error"] for r in rows), rows
    paper, iiwa = rows
    assert paper["crank_tracking_max_deg"] >= 0.0 and "position_error_max_mm" not in paper
    assert iiwa["task"] == "pose" and "crank_tracking_max_deg" not in iiwa
    assert iiwa["position_error_max_mm"] >= 0.0
    assert iiwa["posture_error_max_deg.lbr_iiwa_joint_3"] >= 0.0
    gains = {
        r["scenario"]: json.loads((out / "runs" / r["run_id"] / "metrics.json").read_text())[
            "parameters"
        ]["ric_controller"]["K_j_des"]
        for r in rows
    }
    assert gains["paper"] == [2000.0, 100.0, 100.0, 2000.0]  # the paper's 1000, 100, 100, 1000
    assert gains["iiwa_circle"] == [50.0, 50.0, 1000.0, 50.0, 50.0, 50.0, 50.0]
    assert json.loads((out / "study.json").read_text())["scenario"] == ["paper", "iiwa_circle"]

    text = write_summary(spec, read_table(out / "runs.csv"), out).read_text()
    paper_part, iiwa_part = text.split("## Scenario paper")[1].split("## Scenario iiwa_circle")
    assert "crank_tracking_max_deg mean / max" in paper_part
    assert "position_error_max_mm" not in paper_part
    assert "position_error_max_mm mean / max" in iiwa_part
    assert "posture_error_max_deg.lbr_iiwa_joint_3 mean / max" in iiwa_part
    assert "crank_tracking" not in iiwa_part
    assert f"{iiwa['position_error_max_mm']:.3g} / " in iiwa_part

    told = []
    again = run_study(spec, out, LocalEngine(jobs=1), inproc_runner, progress=told.append)
    assert "2 already done, 0 to run" in told[0]
    assert [r["run_id"] for r in again] == [r["run_id"] for r in rows]


def test_a_study_says_how_many_of_its_runs_were_not_healthy(tmp_path):
    """Runs that complete but break a health limit are rows like any other (a study may
    explore where runs break), and the study says how many: on stderr, naming a run's
    params file, and in its summary."""
    import yaml

    from ric_bringup.paths import DEFAULT_CONFIG

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    # a limit no lockstep run meets, from the params file as a user sets one
    cfg["ric_run"] = {"ros__parameters": {"health": {"min_realtime_factor": 1000.0}}}
    config = tmp_path / "strict.yaml"
    config.write_text(yaml.safe_dump(cfg))
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(
        textwrap.dedent(f"""
        name: strict
        config: {config}
        duration: 0.05
        grid:
          ric_controller.mode: [ric, consistent]
    """)
    )
    out = tmp_path / "study"
    p = subprocess.run(
        [RIC, "study", str(spec_file), "--out", str(out), "--jobs", "1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, (p.stdout, p.stderr)  # results, not failures
    assert "ric study: 2 of 2 runs not healthy" in p.stderr, p.stderr
    assert "params.yaml" in p.stderr
    assert "0 of 2 runs healthy" in (out / "summary.md").read_text()
    for run in (out / "runs").iterdir():
        m = json.loads((run / "metrics.json").read_text())
        assert not m["healthy"] and "realtime factor" in m["health_problems"][0]
