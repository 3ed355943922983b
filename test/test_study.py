"""Studies: the runs a spec expands to, a table that survives an interruption, the same
table on this machine's processes and on Ray, and a local Ray that stays on 127.0.0.1."""

from __future__ import annotations

import csv
import textwrap
from pathlib import Path

import pytest
from study_rows import results

from ric_bringup.studies.engines import LocalEngine
from ric_bringup.studies.runners import check_runner
from ric_bringup.studies.spec import expand, load_spec
from ric_bringup.studies.study import run_study
from ric_bringup.studies.summaries import summary
from ric_bringup.studies.table import read_table


def _spec(tmp_path: Path, body: str):
    path = tmp_path / "spec.yaml"
    path.write_text(textwrap.dedent(body))
    return load_spec(path)


SPEC = """
    name: demo
    repetitions: 3
    seed: 5
    grid:
      ric_controller.mode: [ric, consistent]
      ric_sim.crank.friction: [0.0, 0.1]
    random:
      ric_controller.force_filter_tau_s: {uniform: [0.02, 0.08]}
      ric_sim.perturb.seed: {integers: [1, 3]}
"""


def test_a_spec_expands_to_every_cell_times_its_repetitions(tmp_path):
    spec = _spec(tmp_path, SPEC)
    rows = expand(spec)
    assert len(rows) == 2 * 2 * 3
    assert len({r["run_id"] for r in rows}) == len(rows)
    assert rows == expand(spec)  # fixed order, fixed draws
    taus = [r["inputs"]["ric_controller.force_filter_tau_s"] for r in rows]
    assert all(0.02 <= t <= 0.08 for t in taus) and len(set(taus)) == 3  # one per seed
    ints = [r["inputs"]["ric_sim.perturb.seed"] for r in rows]
    assert all(isinstance(i, int) and 1 <= i <= 3 for i in ints)
    cells = {
        (r["inputs"]["ric_controller.mode"], r["inputs"]["ric_sim.crank.friction"]) for r in rows
    }
    assert cells == {("ric", 0.0), ("ric", 0.1), ("consistent", 0.0), ("consistent", 0.1)}


@pytest.mark.parametrize(
    "body, words",
    [
        ("grid: {mode: [ric]}", "<node>.<parameter>"),
        ("random: {ric_controller.x: {gauss: [0, 1]}}", "uniform"),
        ("repetitions: 0", "repetitions"),
        ("colour: red", "unknown keys"),
    ],
)
def test_a_bad_spec_is_refused_naming_what_is_wrong(tmp_path, body, words):
    with pytest.raises(ValueError, match=words):
        _spec(tmp_path, body)


def test_an_interrupted_study_started_again_runs_only_what_is_missing(tmp_path):
    spec = _spec(tmp_path, SPEC)
    whole = run_study(
        spec, tmp_path / "a", LocalEngine(jobs=2), check_runner, progress=lambda s: None
    )
    # interrupted after 5 runs: the table on disk holds those
    table = tmp_path / "b" / "runs.csv"
    run_study(spec, tmp_path / "b", LocalEngine(jobs=2), check_runner, progress=lambda s: None)
    kept = read_table(table)[:5]
    with open(table, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(kept[0]))
        w.writeheader()
        w.writerows(kept)
    told = []
    resumed = run_study(
        spec, tmp_path / "b", LocalEngine(jobs=2), check_runner, progress=told.append
    )
    assert "5 already done, 7 to run" in told[0]
    assert results(read_table(table)) == results(read_table(tmp_path / "a" / "runs.csv"))
    assert [r["run_id"] for r in resumed] == [r["run_id"] for r in whole]


def failing_runner(row, spec, out_dir):
    if row["inputs"]["ric_controller.mode"] == "consistent":
        raise RuntimeError("the node crashed")
    return check_runner(row, spec, out_dir)


def test_a_failed_run_is_a_marked_row_and_the_study_goes_on(tmp_path):
    spec = _spec(tmp_path, SPEC)
    rows = run_study(spec, tmp_path, LocalEngine(jobs=2), failing_runner, progress=lambda s: None)
    failed = [r for r in rows if r["error"]]
    assert len(failed) == 6 and all("the node crashed" in r["error"] for r in failed)
    table = summary(rows, ["ric_controller.mode"], ["check"])
    assert "| consistent | 6 | 6 |" in table and "| ric | 6 | 0 |" in table


def test_ray_gives_the_same_table_as_local_processes_and_stays_on_loopback(tmp_path):
    """As a user runs it: ``ric study SPEC --engine ray`` in a process of its own, with a
    local Ray of 2 workers; its table equals the local engine's, every row ran on
    127.0.0.1, and no Ray process is left when it ends."""
    import subprocess
    import sys

    pytest.importorskip("ray")
    spec = _spec(tmp_path, SPEC)
    local = run_study(
        spec, tmp_path / "local", LocalEngine(jobs=2), check_runner, progress=lambda s: None
    )
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ric_bringup.studies.study",
            str(tmp_path / "spec.yaml"),
            "--engine",
            "ray",
            "--jobs",
            "2",
            "--check",
            "--out",
            str(tmp_path / "ray"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 0, out
    on_ray = read_table(tmp_path / "ray" / "runs.csv")
    assert results(on_ray) == results(read_table(tmp_path / "local" / "runs.csv"))
    assert len(on_ray) == len(local)
    assert {row["host"] for row in on_ray} == {"127.0.0.1"}
    # its Ray's processes: those of the session Ray named after the driver's pid (other
    # Rays may run on the machine meanwhile: theirs are not this study's)
    left = subprocess.run(
        ["pgrep", "-f", f"ray/session_[0-9_-]+_{p.pid}/"], capture_output=True, text=True
    ).stdout.split()
    assert left == [], f"Ray processes left: {left}"


def test_the_summary_has_a_row_per_cell_with_the_tables_means(tmp_path):
    from ric_bringup.studies.summaries import write_summary

    spec = _spec(tmp_path, SPEC)
    rows = run_study(
        spec, tmp_path / "s", LocalEngine(jobs=2), check_runner, progress=lambda s: None
    )
    text = write_summary(spec, rows, tmp_path / "s").read_text()
    cells = [line for line in text.splitlines() if line.startswith("| ")][1:]
    assert len(cells) == 4  # 2 modes x 2 frictions
    for line in cells:
        mode, friction = line.strip("| ").split(" | ")[:2]
        mine = [
            float(r["check"])
            for r in read_table(tmp_path / "s" / "runs.csv")
            if r["ric_controller.mode"] == mode and r["ric_sim.crank.friction"] == friction
        ]
        assert f"{sum(mine) / len(mine):.3g} / {max(mine):.3g}" in line


def test_the_figure_draws_a_study_with_metrics_and_skips_a_check_study(tmp_path):
    from PIL import Image

    from ric_bringup.studies.summaries import write_figure

    spec = _spec(tmp_path, SPEC)
    rows = expand(spec)
    table = [
        {
            **r["inputs"],
            "run_id": r["run_id"],
            "error": "",
            "crank_tracking_max_deg": 0.02
            if r["inputs"]["ric_controller.mode"] == "consistent"
            else 3.2,
            "joint_excursion_deg.joint1": 12.9,
            "joint_excursion_deg.joint4": 5.0,
        }
        for r in rows
    ]
    path = write_figure(spec, table, tmp_path)
    import numpy as np

    with Image.open(path) as img:
        assert img.size[0] > 1000 and np.unique(np.asarray(img.convert("L"))).size > 20
    check_rows = [{"run_id": t["run_id"], "error": "", "check": 1.0} for t in table]
    assert write_figure(spec, check_rows, tmp_path) is None


def test_a_table_of_other_settings_is_refused_not_taken_as_done(tmp_path):
    """The run ids are made of the inputs; the config and duration every run shares are
    kept beside the table, and a study of other ones into it is refused, not resumed."""
    spec = _spec(tmp_path, SPEC)
    run_study(spec, tmp_path / "s", LocalEngine(jobs=2), check_runner, progress=lambda s: None)
    longer = _spec(tmp_path, SPEC + "    duration: 5.0\n")
    with pytest.raises(ValueError, match="holds runs of other settings"):
        run_study(
            longer, tmp_path / "s", LocalEngine(jobs=2), check_runner, progress=lambda s: None
        )
    told = []
    run_study(spec, tmp_path / "s", LocalEngine(jobs=2), check_runner, progress=told.append)
    assert "12 already done, 0 to run" in told[0]


def test_a_table_of_another_scenario_is_refused_not_taken_as_done(tmp_path):
    """The same inputs from another scenario are other runs: the scenario is one of the
    settings kept beside the table."""
    spec = _spec(tmp_path, SPEC)
    run_study(spec, tmp_path / "s", LocalEngine(jobs=2), check_runner, progress=lambda s: None)
    iiwa = _spec(tmp_path, SPEC + "    scenario: iiwa_circle\n")
    with pytest.raises(ValueError, match="holds runs of other settings"):
        run_study(iiwa, tmp_path / "s", LocalEngine(jobs=2), check_runner, progress=lambda s: None)


TWO = SPEC.replace("grid:\n", "grid:\n      scenario: [paper, iiwa_circle]\n")


def test_a_scenario_axis_gives_each_row_its_scenario_and_the_settings_the_list(tmp_path):
    import json

    spec = _spec(tmp_path, TWO)
    rows = expand(spec)
    assert len(rows) == 2 * 2 * 2 * 3 and len({r["run_id"] for r in rows}) == len(rows)
    assert {r["inputs"]["scenario"] for r in rows} == {"paper", "iiwa_circle"}
    run_study(spec, tmp_path / "s", LocalEngine(jobs=2), check_runner, progress=lambda s: None)
    settings = json.loads((tmp_path / "s" / "study.json").read_text())
    assert settings["scenario"] == ["paper", "iiwa_circle"]
    with pytest.raises(ValueError, match="other settings"):  # a list of other scenarios
        run_study(
            _spec(tmp_path, SPEC.replace("grid:\n", "grid:\n      scenario: [paper]\n")),
            tmp_path / "s",
            LocalEngine(jobs=2),
            check_runner,
            progress=lambda s: None,
        )


@pytest.mark.parametrize(
    "body",
    [
        TWO + "    scenario: paper\n",
        SPEC + "      scenario: {choice: [paper, iiwa_circle]}\n",
    ],
)
def test_a_scenario_both_axis_and_setting_or_drawn_is_refused(tmp_path, body):
    with pytest.raises(ValueError, match="not both"):
        _spec(tmp_path, body)


def test_a_scenario_that_does_not_exist_is_refused_before_any_run(tmp_path):
    from ric_bringup.studies.runners import inproc_runner

    spec = _spec(tmp_path, SPEC.replace("grid:\n", "grid:\n      scenario: [paper, nosuch]\n"))
    with pytest.raises(ValueError, match="nosuch"):
        run_study(spec, tmp_path / "s", LocalEngine(jobs=1), inproc_runner, progress=lambda s: None)
    assert not (tmp_path / "s" / "runs.csv").exists()


def _two_kinds(spec):
    """A table as a two-scenario study's: the paper's rows with the crank's metrics, the
    iiwa's with a pose run's (and the other kind's columns empty, as read back)."""
    out = []
    for r in expand(spec):
        ric = r["inputs"]["ric_controller.mode"] == "ric"
        row = {
            **r["inputs"],
            "run_id": r["run_id"],
            "error": "",
            "stable": "True",
            "crank_tracking_max_deg": "",
            "joint_excursion_deg.joint1": "",
            "position_error_max_mm": "",
            "posture_error_max_deg.lbr_iiwa_joint_3": "",
        }
        if r["inputs"]["scenario"] == "paper":
            row |= {
                "crank_tracking_max_deg": 3.2 if ric else 0.02,
                "joint_excursion_deg.joint1": 0.6 if ric else 12.9,
                "joint_excursion_deg.joint4": 0.5 if ric else 5.0,
            }
        else:
            row |= {
                "position_error_max_mm": 1.7 if ric else 0.04,
                "posture_error_max_deg.lbr_iiwa_joint_3": 0.02 if ric else 1.5,
                "stable": str(ric),
            }
        out.append(row)
    return out


def test_a_two_scenario_summary_has_each_scenarios_own_columns_and_stable_count(tmp_path):
    from ric_bringup.studies.summaries import write_summary

    spec = _spec(tmp_path, TWO)
    text = write_summary(spec, _two_kinds(spec), tmp_path).read_text()
    paper, iiwa = text.split("## Scenario paper")[1].split("## Scenario iiwa_circle")
    assert "crank_tracking_max_deg mean / max" in paper and "position_error" not in paper
    assert "position_error_max_mm mean / max" in iiwa and "crank_tracking" not in iiwa
    assert "posture_error_max_deg.lbr_iiwa_joint_3 mean / max" in iiwa
    # per cell (mode, friction) its runs, failures, stable runs, then the metrics
    assert "| consistent | 0.0 | 3 | 0 | 0 | 0.04 / 0.04 | 1.5 / 1.5 |" in iiwa
    assert "| ric | 0.1 | 3 | 0 | 3 | 3.2 / 3.2 | 0.6 / 0.6 | 0.5 / 0.5 |" in paper


def test_a_two_scenario_figure_has_a_panel_pair_per_scenario(tmp_path):
    from PIL import Image

    from ric_bringup.studies.summaries import write_figure

    one = _spec(tmp_path, SPEC)
    table = [r for r in _two_kinds(_spec(tmp_path, TWO)) if r["scenario"] == "paper"]
    with Image.open(write_figure(one, table, tmp_path)) as img:
        w1, h1 = img.size
    with Image.open(
        write_figure(_spec(tmp_path, TWO), _two_kinds(_spec(tmp_path, TWO)), tmp_path)
    ) as img:
        w2, h2 = img.size
    assert w2 == w1 and h2 > 1.8 * h1  # two rows of panels, the crank's and the pose's
