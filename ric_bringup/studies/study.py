"""`ric study SPEC.yaml`: a table of runs — grids and random samples of any parameter of
either node, repeated with seeds — on this machine's processes or on a Ray cluster.

A spec (YAML)::

    name: robustness
    config: config/crank_task.yaml      # the params file every run starts from
    # scenario: iiwa_circle             # or a scenario (config/scenarios/), config over it
    duration: 3.0                       # simulated seconds per run (default: the file's)
    repetitions: 5                      # runs per grid cell, each with its own seed
    seed: 1
    grid:                               # every combination of these values
      ric_controller.mode: [ric, consistent]
      # scenario: [paper, iiwa_circle]  # or the scenario as an axis: each row its own
    random:                             # drawn per run from its seed
      ric_controller.force_filter_tau_s: {uniform: [0.02, 0.08]}
      ric_sim.crank.friction: {choice: [0.0, 0.1]}
      ric_sim.perturb.seed: {integers: [1, 1000000]}   # a model error per run
    # margin: 8                         # the stability margin at 8 postures of each run's
                                        # path (ric_bringup.analysis.margin): `stable` from it, and
                                        # its margin_weakest_* columns (0, the default: none)
    # record: metrics                   # what each run keeps in runs/<id>/: metrics (the
                                        # default: metrics.json and params.yaml, no bag),
                                        # bag (its rosbag2 bag too) or none (no files; the
                                        # row in runs.csv only). In-process runs; a ROS
                                        # run always records its bag
    # artifacts: {bags: /shared/bags}   # where bags go: a folder every host sees (default:
                                        # the driver's runs/<id>/; the small files always
                                        # come back to it through the engine)

Each run has an id made of its inputs, so a study interrupted and started again skips the
runs already in its table (``runs.csv``, one row per run, appended as each ends) and
computes only the rest: nothing computed is lost. Any row is reproduced by ``ric run``
with the row's parameters (its ``params_file`` column names the file it ran; ``--transport
inproc`` gives the same numbers as a ROS run, bit for bit).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .engines import add_engine_options, engine_of
from .runners import RUNNERS, check_runner, inproc_runner
from .spec import StudySpec, base_params, expand, load_spec, scenarios_of, settings_of
from .summaries import unhealthy_rows, write_figure, write_summary
from .table import TABLE, TableWriter, run_rows


def run_study(
    spec: StudySpec,
    out: str | Path,
    engine,
    runner=inproc_runner,
    progress=print,
    writer: TableWriter | None = None,
) -> list[dict]:
    """Run every row of ``spec`` not yet in ``out/runs.csv`` on ``engine``; each row is
    appended to the table as its run ends (:func:`run_rows`; ``writer``: the table's, to
    count what it writes). Returns all rows (old and
    new) in the spec's order. ValueError: a scenario that does not exist (before any run)."""
    from ..errors import RunError

    if runner is not check_runner:
        for scenario in scenarios_of(spec):
            try:
                base_params(spec.config, scenario)
            except RunError as exc:
                raise ValueError(str(exc)) from None
    spec_d = {**settings_of(spec), "record": spec.record}
    if spec.artifacts.get("bags"):  # the driver's view of it: absolute, for every host
        spec_d["bags"] = os.path.abspath(os.path.expanduser(spec.artifacts["bags"]))
    label = f"ric study {spec.name}"
    return run_rows(expand(spec), out, engine, runner, spec_d, label, progress, writer=writer)


def main(argv: list[str] | None = None) -> int:
    """``ric study SPEC.yaml [--engine local|ray] [--address A] [--jobs N] [--out DIR]
    [--transport inproc|ros]``."""
    import argparse

    p = argparse.ArgumentParser(
        prog="ric study",
        description="run a study: a table of runs over grids and random samples of node parameters",
    )
    p.add_argument("spec", help="the study's YAML file")
    add_engine_options(p)
    p.add_argument(
        "--check",
        action="store_true",
        help="run each row as a millisecond computation instead of a simulation: "
        "tries the spec and the engine before a long study",
    )
    args = p.parse_args(argv)
    try:
        spec = load_spec(args.spec)
        out = Path(args.out or f"runs/study-{spec.name}")
        rows = run_study(
            spec, out, engine_of(args), check_runner if args.check else RUNNERS[args.transport]
        )
    except ValueError as exc:
        print(f"ric study: {exc}", file=sys.stderr)
        return 2
    failed = sum(bool(r.get("error")) for r in rows)
    print(f"table: {out / TABLE} ({len(rows)} runs, {failed} failed)")
    print(f"summary: {write_summary(spec, rows, out)}")
    figure = write_figure(spec, rows, out)
    if figure is not None:
        print(f"figure: {figure}")
    sick = unhealthy_rows(rows)
    if sick:  # results still (a study may explore where runs break), but said
        print(
            f"ric study: {len(sick)} of {len(rows)} runs not healthy (column healthy; each "
            f"run's metrics.json names the cause), e.g. {sick[0].get('params_file', '?')}",
            file=sys.stderr,
        )
    control = [r for r in rows if not r.get("error") and str(r.get("control_ok")) == "False"]
    if control:  # results still: a study explores where the control breaks
        print(
            f"ric study: the controller failed in {len(control)} of {len(rows)} runs (column "
            f"control_ok; guard.trips, task_error.diverged say why), e.g. "
            f"{control[0].get('params_file', '?')}",
            file=sys.stderr,
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
