"""An in-process run's metrics from the values it held equal those from its bag.

One in-process run per shipped scenario records its bag and keeps its values in memory
(:class:`ric_bringup.running.inproc_memory.MemoryRecording`); both go through
:func:`ric_bringup.analysis.metrics.metrics_from_series`, the one path of the metrics. Every key
is compared, floats exactly (the bag carries float64, read back bit for bit; NaN equals
NaN), counts and strings exactly. Only ``recording`` differs by design (the memory's
names no bag): it is compared to None. No wall-clock key is in either (those are added
after, by the orchestrator, from the run itself: ``wall_time_s``, ``realtime_factor``,
``startup_s``).

Durations are shortened where the scenario's features are still in the run: the circles
(iiwa_circle, panda_circle, panda_circle_drives) run 1 s of their circle; iiwa_elbow_push
2 s (1 s still, then the push of 1 s: the disturbance series is in); iiwa_wall 3 s (the
target pose sent at 0.5 s, reached along its 2 s approach, then pressing: the contact
metrics are in); paper its full 3 s. A paper run with a tight guard adds trip events.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from ric_bringup.analysis.metrics import metrics_from_recording
from ric_bringup.analysis.run_metrics import memory_metrics, run
from ric_bringup.config import _set
from ric_bringup.running.inproc import run_inproc
from ric_bringup.running.scenarios import prepare_config

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(p.stem for p in (ROOT / "config" / "scenarios").glob("*.yaml"))
DURATION = {
    "paper": 3.0,
    "iiwa_circle": 1.0,
    "iiwa_elbow_push": 2.0,
    "iiwa_wall": 3.0,
    "panda_circle": 1.0,
    "panda_circle_drives": 1.0,
}
CASES = {name: (name, None) for name in SCENARIOS}
# the guard trips (a 0.01 deg bound on the crank angle's error, its smallest):
# its events, peaks and the held torque
CASES["paper_guard_trip"] = (
    "paper",
    {"ric_controller": {"guard.max_rotation_error_deg": 0.01}},
)


def _one_run(tmp: Path, scenario: str, params: dict | None) -> tuple[dict, dict]:
    """(metrics from the bag, metrics from memory) of one in-process run."""
    duration = DURATION[scenario]
    cfg = prepare_config(None, None, True, params, scenario)
    _set(cfg, "ric_sim", "stop_at_s", duration)
    record = {"duration_s": duration, "mode": "x", "sim_mode": "lockstep", "transport": "inproc"}
    r = run_inproc(cfg, duration, tmp / "run", record, keep="bag")
    return metrics_from_recording(r["recording"], duration), memory_metrics(
        r["memory"], duration, duration
    )


def _differences(a, b, where="") -> list[str]:
    """Where ``a`` and ``b`` differ: types, keys, strings and counts exactly, floats bit
    for bit (NaN equal to NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{where}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in _differences(a[k], b[k], f"{where}.{k}")]
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return [f"{where}: lengths {len(a)} != {len(b)}"]
        return [
            d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{where}[{i}]")
        ]
    if type(a) is not type(b):
        return [f"{where}: {type(a).__name__} {a!r} != {type(b).__name__} {b!r}"]
    if isinstance(a, float):
        same = (math.isnan(a) and math.isnan(b)) or a == b
        return [] if same else [f"{where}: {a!r} != {b!r}"]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


@pytest.fixture(scope="module", params=list(CASES))
def both(request, tmp_path_factory):
    scenario, params = CASES[request.param]
    bag, memory = _one_run(tmp_path_factory.mktemp(request.param), scenario, params)
    return request.param, bag, memory


def test_the_metrics_from_memory_are_those_from_the_bag(both):
    case, bag, memory = both
    assert bag["recording"] and memory["recording"] is None
    bag = {k: v for k, v in bag.items() if k != "recording"}
    memory = {k: v for k, v in memory.items() if k != "recording"}
    differ = _differences(bag, memory)
    assert not differ, differ[:10]
    # the comparison covers what the scenario is about
    assert bag["steps"] == round(DURATION[CASES[case][0]] * 1000)
    assert bag["samples"]["states"] == bag["steps"] + 1
    assert bag["diagnostics_recorded"] == {"ric_sim": True, "ric_controller": True}
    assert bag["guard"]["peaks"], "the controller's last diagnostics carry the guard's peaks"
    if case == "iiwa_elbow_push":
        assert bag["disturbance"] is not None
    if case == "iiwa_wall":
        assert bag["contact"] and bag["contact"]["start_s"] > 0
    if case == "paper_guard_trip":
        assert bag["guard"]["trips"] >= 1 and bag["guard"]["events"]


def test_a_run_that_keeps_metrics_only_writes_no_bag(tmp_path):
    kw = dict(scenario="panda_circle", duration=0.2, lockstep=True, transport="inproc")
    with_bag = run(out=tmp_path / "bag", **kw)
    metrics = run(out=tmp_path / "metrics", keep="metrics", **kw)
    nothing = run(out=tmp_path / "none", keep="none", **kw)
    assert sorted(p.name for p in (tmp_path / "metrics").iterdir()) == [
        "config.yaml",
        "metrics.json",
        "params.yaml",
    ]
    assert not (tmp_path / "none").exists()
    assert metrics["recording"] is None and metrics["recording_bytes"] == 0
    on_disk = json.loads((tmp_path / "metrics" / "metrics.json").read_text())
    assert on_disk["steps"] == 200
    wall = {"wall_time_s", "realtime_factor", "startup_s", "out", "recording", "recording_bytes"}
    for m in (metrics, nothing):
        keys = set(with_bag) - wall - {"health"}
        differ = [k for k in keys if json.dumps(with_bag[k]) != json.dumps(m[k])]
        assert not differ, differ


def test_a_ros_run_refuses_to_keep_no_bag(tmp_path):
    with pytest.raises(ValueError, match="in-process"):
        run(out=tmp_path / "x", scenario="paper", transport="ros", keep="metrics")


def test_an_unknown_record_choice_is_refused(tmp_path):
    cfg = prepare_config(None, None, True, None, "paper")
    with pytest.raises(ValueError, match="record must be one of"):
        run_inproc(cfg, 0.1, tmp_path / "x", {}, keep="everything")
    assert not (tmp_path / "x").exists()


STUDY = """name: kept
duration: 0.2
grid:
  ric_controller.mode: [ric, consistent]
"""


def test_a_study_keeps_what_its_record_says_and_the_same_table(tmp_path):
    from ric_bringup.studies.engines import LocalEngine
    from ric_bringup.studies.runners import inproc_runner
    from ric_bringup.studies.spec import load_spec
    from ric_bringup.studies.study import run_study

    tables, files = {}, {}
    for record in (None, "bag", "none"):  # None: the default, metrics
        spec_file = tmp_path / f"{record}.yaml"
        spec_file.write_text(STUDY + (f"record: {record}\n" if record else ""))
        spec = load_spec(spec_file)
        assert spec.record == (record or "metrics")
        out = tmp_path / f"study-{record}"
        rows = run_study(spec, out, LocalEngine(jobs=1), inproc_runner, progress=lambda s: None)
        assert len(rows) == 2 and not any(r["error"] for r in rows), rows
        # the columns but the run's file and its wall time (the wall clock's)
        tables[record] = [
            {k: v for k, v in r.items() if k not in ("params_file", "wall_s")} for r in rows
        ]
        runs = out / "runs"
        files[record] = (
            sorted(p.name for d in runs.iterdir() for p in d.iterdir()) if (runs.exists()) else []
        )
        if record == "none":
            assert all(r["params_file"] == "" for r in rows)
    assert files[None] == sorted(["config.yaml", "metrics.json", "params.yaml"] * 2)
    assert "metadata.yaml" in files["bag"] and "metrics.json" in files["bag"]
    assert files["none"] == []
    for record in ("bag", "none"):
        differ = [
            (k, a[k], b.get(k))
            for a, b in zip(tables[None], tables[record])
            for k in a
            if json.dumps(a[k]) != json.dumps(b.get(k))
        ]
        assert not differ and len(tables[record]) == 2, (record, differ)


def test_a_study_spec_with_an_unknown_record_is_refused(tmp_path):
    from ric_bringup.studies.spec import load_spec

    spec_file = tmp_path / "bad.yaml"
    spec_file.write_text(STUDY + "record: all\n")
    with pytest.raises(ValueError, match="record must be one of none, metrics, bag"):
        load_spec(spec_file)


def test_ric_run_record_is_refused_where_it_cannot_apply(tmp_path, capsys):
    from ric_bringup.cli import main

    common = ["run", "--scenario", "paper", "--duration", "0.1", "--out", str(tmp_path / "x")]
    assert main([*common, "--record", "metrics", "--no-plot"]) != 0  # a ROS run
    assert "needs --transport inproc" in capsys.readouterr().err
    assert main([*common, "--record", "metrics", "--transport", "inproc"]) != 0
    assert "--no-plot" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert (
        main([*common, "--record", "none", "--transport", "inproc", "--no-plot", "--no-margin"])
        == 0
    )
    assert not (tmp_path / "x").exists()
