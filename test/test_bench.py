"""`ric bench law`: a row per arm and mode, and its figure (behaviour only: timing
figures are the benchmark's output, never asserted here)."""

import numpy as np
from PIL import Image

from ric_bringup import bench
from ric_controller.law import MODES


def test_law_benchmark_has_a_row_per_arm_and_mode_and_draws_them(tmp_path):
    told = []
    rows = bench.bench_law(n=5, rounds=2, warm_s=0.0, progress=told.append)
    assert told == ["round 1 of 2: 6 arms x 3 modes", "round 2 of 2: 6 arms x 3 modes"]
    cases = {"planar arm": 4, "iiwa": 7, **{f"planar chain m={m}": m for m in (4, 8, 16, 32)}}
    assert {(r["case"], r["mode"]) for r in rows} == {(c, m) for c in cases for m in MODES}
    for r in rows:
        assert r["m"] == cases[r["case"]]
        assert 0 < r["median_us"] <= r["p99_us"] and np.isfinite(r["p99_us"])

    path = bench.plot_law(rows, tmp_path / "sub" / "law_scaling.png")
    with Image.open(path) as img:
        assert img.size[0] > 600 and np.unique(np.asarray(img.convert("L"))).size > 20


def test_realtime_figure_draws_latencies_misses_and_stalls(tmp_path):
    rng = np.random.default_rng(1)
    sent = 100.0 + np.arange(2000) * 1e-3
    latency = rng.lognormal(np.log(250.0), 0.3, sent.size)
    latency[700:720] = 3000.0  # answers held up by a stall
    timing = {"sent_s": sent, "latency_us": latency, "missed_s": sent[700:720:2]}
    stalls = [{"cpu": 0, "stalls": [[100.7, 20.0], [50.0, 5.0]]},  # one before the run
              {"cpu": 1, "stalls": []}]
    path = bench.plot_realtime(timing, stalls, 1000.0, tmp_path / "realtime.png")
    with Image.open(path) as img:
        assert img.size[0] > 800 and np.unique(np.asarray(img.convert("L"))).size > 20


def test_a_light_run_returns_the_simulators_timing_log():
    from ric_bringup.orchestrator import prepare_config

    r = bench._light_run(prepare_config(mode="ric", lockstep=True), 0.2, low_latency=False,
                         timing=True)
    t = r["timing"]
    assert t is not None and set(t) == {"sent_s", "latency_us", "missed_s"}
    # every state of the run answered (lockstep), in order
    assert r["steps"] == 200 and len(t["sent_s"]) >= r["steps"]
    assert np.all(np.diff(t["sent_s"]) > 0) and np.all(t["latency_us"] > 0)


def test_loop_rounds_must_be_a_positive_whole_number(capsys):
    import pytest

    from ric_bringup.cli import build_parser

    assert build_parser().parse_args(["bench", "loop", "--rounds", "5"]).rounds == 5
    for bad, why in (("0", "0 is not at least 1"), ("two", "'two' is not a whole number")):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["bench", "loop", "--rounds", bad])
        assert why in capsys.readouterr().err
