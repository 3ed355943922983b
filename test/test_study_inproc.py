"""A study's runs in-process: a row of ``ric study`` (``--transport inproc``, its
default) is what ``ric run --transport inproc`` gives for the row's own params file."""

from __future__ import annotations

import json
import subprocess
import textwrap

from procs import RIC

from ric_bringup.study import (
    KEEP,
    LocalEngine,
    flatten,
    inproc_runner,
    load_spec,
    run_study,
)


def test_an_inproc_study_row_is_the_inproc_run_of_its_params_file(tmp_path):
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(textwrap.dedent("""
        name: one
        duration: 1.0
        seed: 3
        grid:
          ric_controller.mode: [consistent]
        random:
          ric_controller.force_filter_tau_s: {uniform: [0.02, 0.08]}
          ric_sim.crank.friction: {uniform: [0.0, 0.2]}
    """))
    rows = run_study(load_spec(spec_file), tmp_path / "study", LocalEngine(jobs=1),
                     inproc_runner, progress=lambda s: None)
    assert len(rows) == 1 and not rows[0]["error"], rows
    row = rows[0]
    out = tmp_path / "run"
    p = subprocess.run([RIC, "run", "--transport", "inproc", "--config", row["params_file"],
                        "--duration", "1.0", "--out", str(out), "--no-plot"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    # the drawn parameters reached the run
    params = m["parameters"]
    assert params["ric_controller"]["force_filter_tau_s"] == \
        row["ric_controller.force_filter_tau_s"]
    assert params["ric_sim"]["crank.friction"] == row["ric_sim.crank.friction"] > 0.0
    assert params["ric_controller"]["mode"] == "consistent"
    expected = {k: v for k, v in flatten({k: m[k] for k in KEEP if k in m}).items()}
    assert expected and "crank_tracking_max_deg" in expected
    assert {k: row[k] for k in expected} == expected
