"""`ric tune`: the search finds the known optimum of a cheap objective under a constraint
that excludes the unconstrained one, never reports an infeasible run as its best, and an
interrupted tune started again computes only the runs it lacks."""

from __future__ import annotations

import csv
import math
import textwrap
from pathlib import Path

import pytest

from ric_bringup.studies.engines import LocalEngine
from ric_bringup.studies.table import read_table
from ric_bringup.studies.tune import (
    feasible,
    load_tune,
    objective,
    run_tune,
    write_figure,
    write_result,
)

# f = (a - 0.3)^2 + (b - 0.7)^2, least at (0.3, 0.7); the constraint a + b <= 0.8 cuts
# that point off: the constrained optimum is (0.2, 0.6), f = 0.02. b above 0.95 is
# "unstable", and a above 0.95 fails the run.
SPEC = """
    name: synthetic
    seed: 7
    fixed:
      ric_controller.mode: ric
    space:
      ric_controller.a: {uniform: [0.0, 1.0]}
      ric_controller.b: {uniform: [0.0, 1.0]}
    minimise: f
    constraints:
      g: {max: 0.8}
      stable: true
    rounds: 6
    samples: 12
    shrink: 0.5
"""
OPTIMUM, F_OPT = (0.2, 0.6), 0.02


def synthetic_runner(row, spec, out_dir):
    a, b = row["inputs"]["ric_controller.a"], row["inputs"]["ric_controller.b"]
    calls = Path(out_dir) / "calls"
    calls.mkdir(exist_ok=True)
    (calls / row["run_id"]).touch()  # which runs were computed, by this call
    if a > 0.95:
        raise RuntimeError("the run failed")
    return {"f": (a - 0.3) ** 2 + (b - 0.7) ** 2, "g": a + b, "stable": b < 0.95}


def _spec(tmp_path: Path, body: str = SPEC):
    path = tmp_path / "tune.yaml"
    path.write_text(textwrap.dedent(body))
    return load_tune(path)


def _quiet(s):
    pass


def test_the_search_finds_the_constrained_optimum_and_reports_only_a_feasible_best(tmp_path):
    spec = _spec(tmp_path)
    result = run_tune(spec, tmp_path / "t", LocalEngine(jobs=2), synthetic_runner, _quiet)
    rows, best = result["rows"], result["best"]
    assert len(rows) == 6 * 12 and len(result["rounds"]) == 6
    assert best is not None and feasible(spec, best)
    assert best["g"] <= 0.8 and best["stable"] is True
    a, b = best["ric_controller.a"], best["ric_controller.b"]
    assert math.hypot(a - OPTIMUM[0], b - OPTIMUM[1]) < 0.03, (a, b)
    assert F_OPT <= objective(spec, best) < F_OPT + 0.003
    # the constraint was binding: runs of lower objective exist, and were all refused
    better = [r for r in rows if not r["error"] and objective(spec, r) < objective(spec, best)]
    assert better and not any(feasible(spec, r) for r in better)
    assert any(r["error"] for r in rows) or any(r["stable"] is False for r in rows)
    # the best is the least objective of the feasible runs, and the rounds' record says so
    ok = [objective(spec, r) for r in rows if feasible(spec, r)]
    assert objective(spec, best) == min(ok) == result["rounds"][-1]["best_so_far"]
    # later rounds look closer to the incumbent: the last round's runs are near it
    last = [r for r in rows if r["round"] == 5]
    assert (
        max(math.hypot(r["ric_controller.a"] - a, r["ric_controller.b"] - b) for r in last) < 0.05
    )
    text = write_result(spec, result, tmp_path / "t").read_text()
    assert f"objective **{objective(spec, best):.4g}**" in text
    assert f"| `ric_controller.a` | {a:.4g} |" in text
    from PIL import Image

    with Image.open(write_figure(spec, result, tmp_path / "t")) as img:
        assert img.size[0] > 600 and img.size[1] > 300


def test_with_no_feasible_run_nothing_is_reported_as_best(tmp_path):
    spec = _spec(
        tmp_path, SPEC.replace("g: {max: 0.8}", "g: {max: -1.0}").replace("rounds: 6", "rounds: 2")
    )
    result = run_tune(spec, tmp_path / "t", LocalEngine(jobs=2), synthetic_runner, _quiet)
    assert result["best"] is None
    assert all(math.isnan(r["best_so_far"]) for r in result["rounds"])
    assert "No run met the constraints" in write_result(spec, result, tmp_path / "t").read_text()


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "pid")} for r in rows]


def test_an_interrupted_tune_started_again_computes_only_the_runs_it_lacks(tmp_path):
    spec = _spec(tmp_path, SPEC.replace("rounds: 6", "rounds: 4"))
    whole = run_tune(spec, tmp_path / "a", LocalEngine(jobs=2), synthetic_runner, _quiet)
    # interrupted in its third round: the table on disk holds 2 rounds and 5 runs
    out = tmp_path / "b"
    run_tune(spec, out, LocalEngine(jobs=2), synthetic_runner, _quiet)
    kept = read_table(out / "runs.csv")[: 2 * 12 + 5]
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(kept[0]))
        w.writeheader()
        w.writerows(kept)
    for marker in (out / "calls").iterdir():
        marker.unlink()
    resumed = run_tune(spec, out, LocalEngine(jobs=2), synthetic_runner, _quiet)
    computed = {p.name for p in (out / "calls").iterdir()}
    assert len(computed) == 4 * 12 - len(kept)
    assert not computed & {r["run_id"] for r in kept}
    assert _strip(read_table(out / "runs.csv")) == _strip(read_table(tmp_path / "a" / "runs.csv"))
    assert resumed["best"]["run_id"] == whole["best"]["run_id"]
    assert resumed["rounds"] == whole["rounds"]


@pytest.mark.parametrize(
    "change, words",
    [
        (
            ("ric_controller.a: {uniform: [0.0, 1.0]}", "ric_controller.a: {uniform: [1.0, 0.0]}"),
            "low < high",
        ),
        (
            (
                "ric_controller.a: {uniform: [0.0, 1.0]}",
                "ric_controller.a: {log_uniform: [0.0, 1.0]}",
            ),
            "low > 0",
        ),
        (("ric_controller.a:", "a:"), "<node>.<parameter>"),
        (("ric_controller.a:", "ric_controller.mode[0]:"), "'mode' of the config is not a list"),
        (("ric_controller.a:", "ric_controller.K_j_des[4]:"), "not a list with elements \\[4\\]"),
        (("g: {max: 0.8}", "g: {below: 0.8}"), "constraint 'g'"),
        (("minimise: f", "minimise: []"), "minimise needs"),
        (("shrink: 0.5", "shrink: 1.5"), "shrink"),
        (("rounds: 6", "rounds: 6\n    colour: red"), "unknown keys"),
    ],
)
def test_a_bad_tune_spec_is_refused_naming_what_is_wrong(tmp_path, change, words):
    with pytest.raises(ValueError, match=words):
        _spec(tmp_path, SPEC.replace(*change))


def test_a_tune_on_ray_gives_the_local_engines_table_and_best(tmp_path):
    """The same spec on a local Ray of 2 workers (in a process of its own, as `ric tune
    --engine ray` runs) and on local processes: the same runs, results and best."""
    import json
    import os
    import subprocess
    import sys

    pytest.importorskip("ray")
    spec = _spec(
        tmp_path, SPEC.replace("rounds: 6", "rounds: 3").replace("samples: 12", "samples: 6")
    )
    local = run_tune(spec, tmp_path / "local", LocalEngine(jobs=2), synthetic_runner, _quiet)
    here = Path(__file__).parent
    code = textwrap.dedent(f"""
        import json
        from ric_bringup.studies.engines import RayEngine
        from ric_bringup.studies.tune import load_tune, run_tune
        from test_tune import synthetic_runner
        r = run_tune(load_tune({str(tmp_path / "tune.yaml")!r}), {str(tmp_path / "ray")!r},
                     RayEngine(jobs=2), synthetic_runner, lambda s: None)
        print(json.dumps(r["best"]["run_id"]))
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here.parent), str(here)])}
    p = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert json.loads(p.stdout.strip().splitlines()[-1]) == local["best"]["run_id"]
    on_ray = _strip(read_table(tmp_path / "ray" / "runs.csv"))
    assert on_ray == _strip(read_table(tmp_path / "local" / "runs.csv"))
    assert len(on_ray) == 3 * 6


def scenario_runner(row, spec, out_dir):
    return {"f": row["inputs"]["ric_controller.K_j_des[6]"], "scenario": spec["scenario"]}


SCENARIO_SPEC = """
    name: iiwa
    scenario: iiwa_circle
    space:
      ric_controller.K_j_des[6]: {log_uniform: [10.0, 1000.0]}
    minimise: f
    rounds: 1
    samples: 2
"""


def test_a_tune_of_a_scenario_searches_its_parameters_and_runs_it(tmp_path):
    """A tune spec's scenario is the params file its elements are of (the iiwa's joint 7,
    which the paper's arm has not) and what every run starts from."""
    spec = _spec(tmp_path, SCENARIO_SPEC)
    result = run_tune(spec, tmp_path / "t", LocalEngine(jobs=1), scenario_runner, _quiet)
    assert [r["scenario"] for r in result["rows"]] == ["iiwa_circle"] * 2
    assert result["best"]["f"] == min(r["f"] for r in result["rows"])
    with pytest.raises(ValueError, match="not a list with elements \\[6\\]"):
        _spec(tmp_path, SCENARIO_SPEC.replace("scenario: iiwa_circle", "scenario: paper"))
    with pytest.raises(ValueError, match="no scenario 'nosuch'"):
        _spec(tmp_path, SCENARIO_SPEC.replace("iiwa_circle", "nosuch"))
