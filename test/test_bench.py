"""`ric bench`: the law's rows and figure, the realtime figure and the attribution of its
figures to the machine's stalls (behaviour only: timing figures are the benchmark's
output, never asserted here)."""

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ric_controller.law import MODES
from ric_lab import bench


def test_law_benchmark_has_a_row_per_arm_and_mode_and_draws_them(tmp_path):
    told = []
    rows = bench.bench_law(n=5, rounds=2, warm_s=0.0, progress=told.append, paced_n=0)
    assert told == ["round 1 of 2: 7 arms x 3 modes", "round 2 of 2: 7 arms x 3 modes"]
    # (m, l) of each case: the iiwa with the position and the pose task
    cases = {
        "planar arm": (4, 2),
        "iiwa": (7, 3),
        "iiwa pose": (7, 6),
        **{f"planar chain m={m}": (m, 2) for m in (4, 8, 16, 32)},
    }
    assert {(r["case"], r["mode"]) for r in rows} == {(c, m) for c in cases for m in MODES}
    for r in rows:
        assert (r["m"], r["l"]) == cases[r["case"]]
        assert 0 < r["median_us"] <= r["p99_us"] and np.isfinite(r["p99_us"])

    path = bench.plot_law(rows, tmp_path / "sub" / "law_scaling.png")
    with Image.open(path) as img:
        assert img.size[0] > 600 and np.unique(np.asarray(img.convert("L"))).size > 20


def test_the_law_for_the_iiwa_pose_task_is_a_6d_pose_law_and_prints_against_its_target(capsys):
    """The iiwa pose row times the pose task's law (six task coordinates, the torque of a
    pose error), and the table ends with its line against the 45 µs target."""
    from ric_controller.law import ControlState, Target, compute_torque
    from ric_controller.pose_task import PoseTask

    case = {c[0]: c for c in bench._cases()}["iiwa pose"]
    _, model, q0, kind = case
    assert kind == "pose" and model.m == 7
    # the step it times gives a 6-D task state and a finite torque
    m = model.m
    x = PoseTask().terms(model.evaluate(q0, np.zeros(m)), np.zeros(m)).x
    parts = compute_torque(
        ControlState(q0, np.zeros(m), np.zeros(3)),
        Target(x + 0.01, np.zeros(6), np.zeros(6), q0, np.zeros(m), np.zeros(m)),
        bench.law._gains(m, 6, "ric"),
        model,
        PoseTask(),
    )
    assert parts.x.shape == (6,) and np.all(np.isfinite(parts.tau)) and np.any(parts.tau)

    rows = [
        {"case": "iiwa pose", "m": 7, "l": 6, "mode": mode, "median_us": us, "p99_us": 2 * us}
        for mode, us in (("ric", 30.0), ("consistent", 50.0))
    ]
    bench.print_table(rows)
    out = capsys.readouterr().out
    assert "iiwa pose              7  6 ric" in out
    assert (
        "iiwa, pose task (m = 7, l = 6): median ric 30.0 µs, consistent 50.0 µs; "
        "target 45 µs: missed (by the slowest mode)"
    ) in out
    bench.print_table(rows[:1])
    assert "target 45 µs: met" in capsys.readouterr().out


def test_the_iiwa_circle_loop_is_measured_over_ros_and_in_process_and_printed():
    # no capsys: the monitor's executor enables faulthandler, which needs a real stderr
    import contextlib
    import io

    r = bench.bench_scenario_loop(
        duration=0.1, rounds=1, low_latency=False, rt_priority=0, pin=False
    )
    assert (r["scenario"], r["mode"]) == ("iiwa_circle", "consistent")
    for key in ("ros", "inproc"):
        assert len(r[f"rounds_{key}_steps_per_s"]) == 1 and r[f"{key}_steps_per_s"] > 0
    assert len(r["load_average"]) == 3
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        bench.print_scenario_loop(r)
    lines = out.getvalue().splitlines()
    assert [line.split(":")[0] for line in lines] == [
        "iiwa_circle loop (lockstep, consistent), over ROS",
        "iiwa_circle loop (lockstep, consistent), in-process",
        "load average at the end (1, 5, 15 min)",
    ]
    assert all("control steps/s" in line and "target 2000: " in line for line in lines[:2])


def test_realtime_figure_draws_latencies_misses_and_stalls(tmp_path):
    rng = np.random.default_rng(1)
    sent = 100.0 + np.arange(2000) * 1e-3
    latency = rng.lognormal(np.log(250.0), 0.3, sent.size)
    latency[700:720] = 3000.0  # answers held up by a stall
    timing = {"sent_s": sent, "latency_us": latency, "missed_s": sent[700:720:2]}
    stalls = [
        {"cpu": 0, "stalls": [[100.7, 20.0], [50.0, 5.0]]},  # one before the run
        {"cpu": 1, "stalls": []},
    ]
    path = bench.plot_realtime(timing, stalls, 1000.0, tmp_path / "realtime.png")
    with Image.open(path) as img:
        assert img.size[0] > 800 and np.unique(np.asarray(img.convert("L"))).size > 20


def test_a_light_run_returns_the_simulators_timing_log():
    from ric_bringup.running.orchestrator import prepare_config

    r = bench._light_run(
        prepare_config(mode="ric", lockstep=True), 0.2, low_latency=False, timing=True
    )
    t = r["timing"]
    assert t is not None and set(t) == {"sent_s", "latency_us", "missed_s"}
    # every state of the run answered (lockstep), in order
    assert r["steps"] == 200 and len(t["sent_s"]) >= r["steps"]
    assert np.all(np.diff(t["sent_s"]) > 0) and np.all(t["latency_us"] > 0)


def test_loop_rounds_must_be_a_positive_whole_number(capsys):
    import pytest

    from ric_lab.cli import build_parser

    assert build_parser().parse_args(["loop", "--rounds", "5"]).rounds == 5
    for bad, why in (("0", "0 is not at least 1"), ("two", "'two' is not a whole number")):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["loop", "--rounds", bad])
        assert why in capsys.readouterr().err


def test_law_at_1khz_paces_its_calls_and_adds_its_columns(capsys):
    _, model, q0, kind = next(bench._cases())
    for between in ("sleep", "spin"):
        t0 = time.perf_counter()
        us = bench.time_law(
            model, q0, kind, "ric", n=20, warm_s=0.0, period_s=0.005, between=between
        )
        assert time.perf_counter() - t0 >= 20 * 0.005  # one call per period, not back to back
        assert us.shape == (20,) and np.all(us > 0)
    with pytest.raises(ValueError, match="between must be 'sleep' or 'spin'"):
        bench.time_law(model, q0, kind, "ric", n=1, warm_s=0.0, period_s=0.001, between="nap")

    told = []
    rows = bench.bench_law(
        n=3, rounds=1, warm_s=0.0, progress=told.append, paced_n=2, low_latency=False
    )
    assert told[-1].startswith("at 1 kHz: 2 calls per row")
    for r in rows:
        assert r["median_1khz_sleep_us"] > 0 and r["median_1khz_spin_us"] > 0
        assert r["low_latency_idle_1khz"] is False
    bench.print_table(rows)
    out = capsys.readouterr().out
    assert "1 kHz asleep" in out and "1 kHz busy" in out
    bench.print_table([{k: v for k, v in r.items() if "1khz" not in k} for r in rows])
    assert "1 kHz" not in capsys.readouterr().out


spans = st.lists(st.tuples(st.integers(0, 990), st.integers(1, 40)), max_size=12)


@settings(max_examples=60, deadline=None)
@given(st.lists(spans, min_size=2, max_size=3))
def test_machine_stopped_is_the_time_every_probe_was_stalled_at_once(per_probe):
    # stalls on a millisecond grid: [start, length] with start in s, length in ms
    probes = [
        {"cpu": k, "stalls": [[a * 1e-3, float(ms)] for a, ms in p]}
        for k, p in enumerate(per_probe)
    ]
    grid = np.ones(1100, dtype=bool)  # brute force: each millisecond stalled on every CPU?
    for p in per_probe:
        stalled = np.zeros(1100, dtype=bool)
        for a, ms in p:
            stalled[a : a + ms] = True
        grid &= stalled
    assert bench.machine_stopped_ms(probes) == pytest.approx(grid.sum(), abs=1e-6)


def test_machine_stopped_needs_two_probes():
    assert bench.machine_stopped_ms([{"cpu": 0, "stalls": [[1.0, 5.0]]}]) is None
    assert bench.machine_stopped_ms([{"cpu": 0, "stalls": []}, {"cpu": 1}]) == 0.0


def test_figures_away_from_stalls_leave_out_the_states_around_each_stall():
    sent = 10.0 + np.arange(3000) * 1e-3
    latency = np.full(sent.size, 200.0)
    latency[::100] = 400.0  # the run's own tail: 1 % of the states
    latency[1499:1530] = 5000.0  # held up by the stall at 11.5 s
    missed = np.array([11.5, 11.501, 11.52, 12.2])  # three by the stall, one not
    timing = {"sent_s": sent, "latency_us": latency, "missed_s": missed}
    probes = [{"cpu": 0, "stalls": [[11.5, 20.0]]}, {"cpu": 1, "stalls": [[5.0, 3.0]]}]
    a = bench.away_from_stalls(timing, probes, before_s=0.001, after_s=0.010)
    near = (sent >= 11.499) & (sent <= 11.53)
    assert a["left_out"] == near.sum() and a["states"] == sent.size - near.sum()
    assert a["latency_us"]["max"] == 400.0
    assert a["latency_us"]["p99"] == pytest.approx(np.percentile(latency[~near], 99))
    assert a["missed_deadlines"] == 1 and a["missed_in_all"] == 4
    none = bench.away_from_stalls(timing, [{"cpu": 0, "stalls": []}])
    assert none["left_out"] == 0 and none["latency_us"]["max"] == 5000.0


def test_the_instruction_counts_worker_runs_the_named_case_and_refuses_an_unknown_one(
    monkeypatch,
):
    """The process callgrind counts makes the law calls of its case (checked by counting
    the calls), and an unknown case stops it naming the cases."""
    from ric_lab.bench import instructions

    calls = []
    import ric_controller.law as law_module

    real = law_module.compute_torque

    def counted(*args, **kw):
        calls.append(args[4].dim)  # the task's dimension: the case's own task
        return real(*args, **kw)

    monkeypatch.setattr(law_module, "compute_torque", counted)
    instructions._worker("iiwa pose", "ric", 5)
    assert calls == [6] * 5
    with pytest.raises(SystemExit, match="no case 'nope'; cases: planar arm, iiwa pose"):
        instructions._worker("nope", "ric", 1)


def test_the_instruction_counts_are_the_difference_of_two_totals_per_extra_call(monkeypatch):
    """One step's count is (total of n_long calls - total of n_short) / (n_long - n_short):
    what both processes share (start-up, imports, the model) cancels."""
    from ric_lab.bench import instructions

    setup, per_call = (
        {"planar arm": 7_000_000, "iiwa pose": 9_000_000},
        {"ric": 300, "conventional": 100},
    )
    monkeypatch.setattr(instructions.shutil, "which", lambda name: "/usr/bin/valgrind")
    monkeypatch.setattr(
        instructions, "_count", lambda case, mode, n, out: setup[case] + per_call[mode] * n
    )
    rows = instructions.count_law(modes=("ric", "conventional"), n_short=10, n_long=30)
    got = {(r["case"], r["mode"]): r["instructions_per_step"] for r in rows}
    assert got == {
        ("planar arm", "ric"): 300,
        ("planar arm", "conventional"): 100,
        ("iiwa pose", "ric"): 300,
        ("iiwa pose", "conventional"): 100,
    }
    assert {(r["m"], r["l"]) for r in rows} == {(4, 2), (7, 6)}


def test_the_instruction_counts_without_valgrind_are_a_clear_error(monkeypatch):
    from ric_lab.bench import instructions

    monkeypatch.setattr(instructions.shutil, "which", lambda name: None)
    with pytest.raises(instructions.NoValgrind, match="valgrind is not installed"):
        instructions.count_law()
