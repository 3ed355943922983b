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
