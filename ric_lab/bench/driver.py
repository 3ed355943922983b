"""What the study driver costs per run, beside the runs: studies of 1,000 and 10,000
``--check`` runs (millisecond computations) driven in the driver's own process (the
inline engine: no worker between), each run's share of the wall time, of the table's
bytes and of the rows written, for the first and the last thousand runs apart; and the
same on the local engine's worker processes (the driver plus the trip to a worker)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

SIZES = (1000, 10000)
SPEC = """name: driver
repetitions: {n}
seed: 1
random:
  ric_controller.force_filter_tau_s: {{uniform: [0.02, 0.08]}}
"""


def _one(n: int, engine, out: Path) -> dict:
    from ric_bringup.studies.runners import check_runner
    from ric_bringup.studies.spec import load_spec
    from ric_bringup.studies.study import run_study
    from ric_bringup.studies.table import TABLE, TableWriter

    spec_file = out / f"spec{n}.yaml"
    spec_file.write_text(SPEC.format(n=n))
    folder = out / f"s{n}-{engine.name}"
    writer = TableWriter(folder / TABLE)
    marks: list[tuple[float, int, int]] = []

    def progress(text: str) -> None:
        if text.startswith("  "):  # after each run
            marks.append((time.perf_counter(), writer.bytes_written, writer.rows_written))

    t0 = time.perf_counter()
    run_study(load_spec(spec_file), folder, engine, check_runner, progress, writer=writer)
    wall = time.perf_counter() - t0
    k = min(1000, n // 2)

    def per_run(a: int, b: int) -> dict:  # runs a+1 .. b
        (ta, ba, ra), (tb, bb, rb) = marks[a], marks[b]
        runs = b - a
        return {
            "ms": 1e3 * (tb - ta) / runs,
            "bytes": (bb - ba) / runs,
            "rows": (rb - ra) / runs,
        }

    return {
        "runs": n,
        "engine": engine.name,
        "wall_s": wall,
        "ms_per_run": 1e3 * wall / n,
        "window": k,
        "first": per_run(0, k),
        "last": per_run(n - 1 - k, n - 1),
        "rewrites": writer.rewrites,
        "table_bytes": (folder / TABLE).stat().st_size,
    }


def bench_driver(sizes=SIZES, local: bool = True, progress=print) -> list[dict]:
    """Per-run cost of the driver for studies of each size: on the inline engine and, with
    ``local``, on the local engine (one worker per core)."""
    from ric_bringup.studies.engines import InlineEngine, LocalEngine

    rows = []
    with tempfile.TemporaryDirectory(prefix="ric-bench-driver-") as tmp:
        for n in sizes:
            for engine in [InlineEngine()] + ([LocalEngine()] if local else []):
                progress(f"  {n} --check runs on the {engine.name} engine ...")
                rows.append(_one(n, engine, Path(tmp)))
    return rows


def print_driver(rows: list[dict]) -> None:
    print(
        f"{'runs':>6} {'engine':<7} {'ms/run':>7} | {'k':>5} | first k: {'ms':>6} {'bytes':>6} "
        f"{'rows':>5} | last k: {'ms':>6} {'bytes':>6} {'rows':>5}"
    )
    for r in rows:
        f, la = r["first"], r["last"]
        print(
            f"{r['runs']:>6} {r['engine']:<7} {r['ms_per_run']:>7.3f} | {r['window']:>5} | "
            f"{'':>8} {f['ms']:>6.3f} {f['bytes']:>6.1f} {f['rows']:>5.2f} | {'':>7} "
            f"{la['ms']:>6.3f} {la['bytes']:>6.1f} {la['rows']:>5.2f}"
        )
    print(
        "ms/run: the whole study's wall time per run; first / last k runs (1,000, or half "
        "the study): per run the wall time between two runs' ends, the bytes and rows the "
        "table got (it is rewritten once more at the end, in the study's order)"
    )


def run(args) -> int:
    """``ric bench study-driver``: the table above, and bench/results.json."""
    from .results import write_results

    print(
        "the study driver's cost per run: studies of 1,000 and 10,000 --check runs ...",
        flush=True,
    )
    rows = bench_driver(progress=lambda text: print(text, flush=True))
    print_driver(rows)
    print(f"wrote {write_results('study_driver', rows)}")
    return 0
