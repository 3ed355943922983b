"""`ric tune SPEC.yaml`: the gains that minimise an objective under constraints, searched
in rounds of study runs on the study's engines (this machine's processes or Ray).

A spec (YAML; this one the paper's arm's, whose joints are named ``joint1`` .. ``joint4``
and weighted at 0 and 3: a metric of a joint names it as the arm does)::

    name: tune_ric
    config: config/crank_task.yaml     # the params file every run starts from
    # scenario: iiwa_circle            # or a scenario (config/scenarios/), config over it
    duration: 3.0                      # simulated seconds per run
    seed: 19
    fixed:                             # every run, as a one-value study axis
      ric_controller.mode: ric
    space:                             # what is searched, a range each
      ric_controller.K_j_des[0,3]: {log_uniform: [300.0, 30000.0]}  # joints 1 and 4 alike
      ric_controller.weight[0,3]: {log_uniform: [5.0, 500.0]}
      ric_controller.force_filter_tau_s: {uniform: [0.02, 0.1]}
    minimise: [joint_excursion_deg.joint1, joint_excursion_deg.joint4]   # the largest of
    constraints:                       # a run that misses one is infeasible
      crank_tracking_max_deg: {max: 3.3}
      stable: true
      # margin_weakest_per_s: {min: 10.0}  # with margin: the loop's weakest margin [1/s]
    # margin: 8                        # the stability margin at 8 postures of each run
    rounds: 5                          # rounds of `samples` runs each
    samples: 8
    shrink: 0.5                        # each round's box: this times the last one's

The search (our own, on the study's engines; docs/studies.md says why not Ray Tune): round
0 is a Latin hypercube of ``samples`` points over the whole space (log ranges in their
logarithm); each later round is a Latin hypercube in a box around the incumbent — the
feasible run of least objective so far (while none is feasible, the run that misses the
constraints least) — whose half-width is ``shrink`` times the last round's, clipped to the
space. Every round is a batch of study runs, so a round runs in parallel on every worker,
and the table ``runs.csv`` (one row per run, with its round) is the study's: a tune
interrupted and started again recomputes nothing it has (the rounds are drawn again from
the seed and the table's results, which are the same numbers). Only a feasible run is ever
reported as the best; with none, the tune says so and exits 1.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ..errors import RunError
from .engines import add_engine_options, engine_of
from .runners import RUNNERS, inproc_runner
from .spec import _check_name, base_params, check_margin, params_of, run_id, settings_of
from .summaries import _number
from .table import TABLE, run_rows

ERR_SPEC = "tune spec {path}: {reason}"
ERR_RANGE = (
    "space {name!r}: give {{uniform: [low, high]}} or {{log_uniform: [low, high]}} "
    "with low < high (log: low > 0), got {value!r}"
)
ERR_CONSTRAINT = (
    "constraint {name!r}: give {{max: x}}, {{min: x}}, both, or a value the "
    "column must equal, got {value!r}"
)
DIGITS = 6  # significant digits of a sampled value: readable params files, stable run ids


@dataclass(frozen=True)
class TuneSpec:
    """What a tune searches (see the module docstring for the file)."""

    name: str
    minimise: list
    config: str | None = None
    scenario: str | None = None
    duration: float | None = None
    seed: int = 0
    fixed: dict = field(default_factory=dict)
    space: dict = field(default_factory=dict)
    constraints: dict = field(default_factory=dict)
    rounds: int = 4
    samples: int = 8
    shrink: float = 0.5
    margin: int = 0  # postures of the stability margin per run (0: none)


def load_tune(path: str | Path) -> TuneSpec:
    """Read and check a tune spec; a ValueError names what is wrong."""
    path = Path(path)

    def bad(reason):
        return ValueError(ERR_SPEC.format(path=path, reason=reason))

    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise bad(exc) from None
    if not isinstance(data, dict):
        raise bad("not a mapping")
    unknown = set(data) - set(TuneSpec.__dataclass_fields__)
    if unknown:
        raise bad(f"unknown keys {sorted(unknown)}")
    if isinstance(data.get("minimise"), str):
        data["minimise"] = [data["minimise"]]
    if not data.get("minimise") or not all(isinstance(c, str) for c in data["minimise"]):
        raise bad("minimise needs a metric column or a list of them (the largest counts)")
    spec = TuneSpec(**{"name": path.stem, **data})
    try:
        check_margin(spec.margin)
    except ValueError as exc:
        raise bad(exc) from None
    if not spec.space:
        raise bad("space is empty: nothing to search")
    for name in [*spec.fixed, *spec.space]:
        _check_name(name)
    for name, dist in spec.space.items():
        kind = next(iter(dist), None) if isinstance(dist, dict) and len(dist) == 1 else None
        lo_hi = dist.get(kind) if kind in ("uniform", "log_uniform") else None
        ok = (
            isinstance(lo_hi, list)
            and len(lo_hi) == 2
            and all(isinstance(v, (int, float)) and math.isfinite(v) for v in lo_hi)
            and lo_hi[0] < lo_hi[1]
            and (kind == "uniform" or lo_hi[0] > 0)
        )
        if not ok:
            raise ValueError(ERR_RANGE.format(name=name, value=dist))
    for name, cond in spec.constraints.items():
        if isinstance(cond, dict) and (
            not cond
            or set(cond) - {"max", "min"}
            or not all(isinstance(v, (int, float)) for v in cond.values())
        ):
            raise ValueError(ERR_CONSTRAINT.format(name=name, value=cond))
    # the inputs as a run takes them, before any run: a list element that is not there
    lows = {n: next(iter(d.values()))[0] for n, d in spec.space.items()}
    try:
        base = base_params(spec.config, spec.scenario)
    except RunError as exc:  # no such scenario
        raise bad(exc) from None
    params_of({**spec.fixed, **lows}, base)
    if not (isinstance(spec.rounds, int) and spec.rounds >= 1):
        raise bad("rounds must be >= 1")
    if not (isinstance(spec.samples, int) and spec.samples >= 2):
        raise bad("samples must be >= 2")
    if not (isinstance(spec.shrink, (int, float)) and 0 < spec.shrink < 1):
        raise bad("shrink must be in (0, 1)")
    return spec


def _value(dist: dict, u: float) -> float:
    """The value at ``u`` in [0, 1] of a range (log ranges uniform in the logarithm)."""
    ((kind, (lo, hi)),) = dist.items()
    v = (
        lo + u * (hi - lo)
        if kind == "uniform"
        else math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
    )
    return float(f"{v:.{DIGITS}g}")


def _unit(dist: dict, v: float) -> float:
    """The inverse of :func:`_value`: where ``v`` lies in the range, in [0, 1]."""
    ((kind, (lo, hi)),) = dist.items()
    u = (
        (v - lo) / (hi - lo)
        if kind == "uniform"
        else (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))
    )
    return min(max(u, 0.0), 1.0)


def latin_hypercube(rng: np.random.Generator, n: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``n`` points in the box [lo, hi] (shape (d,) each), one in each of the n slices of
    every coordinate: (n, d)."""
    d = lo.size
    strata = np.array([rng.permutation(n) for _ in range(d)]).T  # (n, d)
    return lo + (strata + rng.uniform(size=(n, d))) / n * (hi - lo)


def objective(spec: TuneSpec, row: dict) -> float:
    """The largest of the ``minimise`` columns of a row (NaN if one is missing)."""
    values = [_number(row.get(c)) for c in spec.minimise]
    return max(values) if all(math.isfinite(v) for v in values) else math.nan


def violation(spec: TuneSpec, row: dict) -> float:
    """How far a row misses its constraints: 0 when it meets them all; each bound missed
    adds its miss relative to the bound, each value not equalled 1; inf for a failed run
    or one without an objective."""
    if row.get("error") or not math.isfinite(objective(spec, row)):
        return math.inf
    total = 0.0
    for name, cond in spec.constraints.items():
        if not isinstance(cond, dict):  # a value the column must equal (true: "True")
            total += str(row.get(name)) != str(cond)
            continue
        v = _number(row.get(name))
        if not math.isfinite(v):
            return math.inf
        for side, sign in (("max", 1.0), ("min", -1.0)):
            if side in cond:
                miss = sign * (v - cond[side])
                total += max(miss, 0.0) / max(abs(cond[side]), 1e-12)
    return total


def feasible(spec: TuneSpec, row: dict) -> bool:
    return violation(spec, row) == 0.0


def incumbent(spec: TuneSpec, rows: list[dict]) -> dict | None:
    """The feasible row of least objective (the first of equals); None if none is."""
    ok = [r for r in rows if feasible(spec, r)]
    return min(ok, key=lambda r: objective(spec, r)) if ok else None


def _centre(spec: TuneSpec, rows: list[dict]) -> np.ndarray | None:
    """Where the next round looks: the incumbent, or while none is feasible the row that
    misses least (then of least objective); None if no row has an objective."""
    best = incumbent(spec, rows)
    if best is None:
        scored = [r for r in rows if math.isfinite(violation(spec, r))]
        if not scored:
            return None
        best = min(scored, key=lambda r: (violation(spec, r), objective(spec, r)))
    return np.array([_unit(d, _number(best[n])) for n, d in spec.space.items()])


def round_rows(spec: TuneSpec, k: int, centre: np.ndarray | None) -> list[dict]:
    """The runs of round ``k``: a Latin hypercube over the whole space (round 0, or no
    centre yet) or over a box of half-width 0.5 shrink^k around ``centre`` (unit
    coordinates of the space), drawn from the seed and the round."""
    d = len(spec.space)
    lo, hi = np.zeros(d), np.ones(d)
    if k > 0 and centre is not None:
        half = 0.5 * spec.shrink**k
        lo, hi = np.clip(centre - half, 0, 1), np.clip(centre + half, 0, 1)
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, k]))
    rows = []
    for u in latin_hypercube(rng, spec.samples, lo, hi):
        inputs = {
            **spec.fixed,
            **{n: _value(dist, x) for (n, dist), x in zip(spec.space.items(), u)},
        }
        rows.append(
            {"run_id": run_id(inputs), "seed": spec.seed, "inputs": inputs, "tags": {"round": k}}
        )
    return rows


def run_tune(spec: TuneSpec, out: str | Path, engine, runner=inproc_runner, progress=print) -> dict:
    """Run the rounds of ``spec`` on ``engine`` (each a batch of study runs; the runs
    already in ``out/runs.csv`` are not run again). Returns {"rows": every run in order,
    "best": the incumbent row or None, "rounds": per round its runs, feasible ones and the
    best objective so far}."""
    out = Path(out)
    spec_d = settings_of(spec)
    rows: list[dict] = []
    rounds = []
    with engine:
        for k in range(spec.rounds):
            batch = round_rows(spec, k, _centre(spec, rows) if rows else None)
            got = run_rows(
                batch,
                out,
                engine,
                runner,
                spec_d,
                f"ric tune {spec.name}, round {k + 1}/{spec.rounds}",
                progress,
                before=rows,
            )
            rows += got
            best = incumbent(spec, rows)
            rounds.append(
                {
                    "round": k,
                    "runs": len(got),
                    "feasible": sum(feasible(spec, r) for r in got),
                    "failed": sum(bool(r.get("error")) for r in got),
                    "best_in_round": min(
                        (objective(spec, r) for r in got if feasible(spec, r)), default=math.nan
                    ),
                    "best_so_far": math.nan if best is None else objective(spec, best),
                }
            )
            progress(
                f"  round {k + 1}: {rounds[-1]['feasible']} of {len(got)} feasible; best "
                f"so far {rounds[-1]['best_so_far']:.4g}"
            )
    return {"rows": rows, "best": incumbent(spec, rows), "rounds": rounds}


def _fmt(v) -> str:
    x = _number(v)
    return f"{x:.4g}" if math.isfinite(x) and not isinstance(v, bool) else str(v)


def write_result(spec: TuneSpec, result: dict, out: Path) -> Path:
    """``tune.md``: the best feasible run (its inputs, objective, constraint columns and
    params file) or that there is none, the rounds, and the five best feasible runs."""
    best, rows = result["best"], result["rows"]
    obj = " and ".join(f"`{c}`" for c in spec.minimise)
    cons = ", ".join(f"`{n}` {_cond_text(c)}" for n, c in spec.constraints.items()) or "none"
    lines = [
        f"# Tune {spec.name}: {len(rows)} runs in {len(result['rounds'])} rounds",
        "",
        f"Minimised: the largest of {obj}. Constraints: {cons}.",
        "",
    ]
    if best is None:
        lines += ["**No run met the constraints**: there is no best to report.", ""]
    else:
        lines += [
            f"Best feasible run `{best['run_id']}` (round {best.get('round')}): "
            f"objective **{objective(spec, best):.4g}**.",
            "",
            "| input | value |",
            "|---|---|",
        ]
        lines += [f"| `{n}` | {_fmt(best[n])} |" for n in spec.space]
        lines += ["", "| column | value |", "|---|---|"]
        lines += [
            f"| `{c}` | {_fmt(best.get(c))} |"
            for c in dict.fromkeys([*spec.minimise, *spec.constraints])
        ]
        if best.get("params_file"):
            lines += [
                "",
                f"Run it again: `ric run --transport inproc --config "
                f"{best['params_file']}"
                + (f" --duration {spec.duration:g}" if spec.duration else "")
                + "`",
            ]
        lines.append("")
    lines += [
        "| round | runs | feasible | failed | best in round | best so far |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r['round']} | {r['runs']} | {r['feasible']} | {r['failed']} | "
        f"{_fmt(r['best_in_round'])} | {_fmt(r['best_so_far'])} |"
        for r in result["rounds"]
    ]
    top = sorted((r for r in rows if feasible(spec, r)), key=lambda r: objective(spec, r))[:5]
    if top:
        names = list(spec.space)
        lines += [
            "",
            "The five best feasible runs:",
            "",
            "| run | round | " + " | ".join(f"`{n}`" for n in names) + " | objective |",
            "|---|---:|" + "---:|" * (len(names) + 1),
        ]
        lines += [
            f"| `{r['run_id']}` | {r.get('round')} | "
            + " | ".join(_fmt(r[n]) for n in names)
            + f" | {objective(spec, r):.4g} |"
            for r in top
        ]
    path = out / "tune.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _cond_text(cond) -> str:
    if not isinstance(cond, dict):
        return f"= {cond}"
    return " and ".join(f"{'≤' if k == 'max' else '≥'} {v:g}" for k, v in cond.items())


def write_figure(spec: TuneSpec, result: dict, out: Path) -> Path:
    """``tune.png``: every run's objective against its round, feasible runs as dots,
    infeasible ones as crosses (failed runs counted in the legend), and the best feasible
    objective so far as a line."""
    from ..analysis.figures import headless, save

    plt = headless()
    fig, ax = plt.subplots(figsize=(8, 5))
    rng = np.random.default_rng(0)  # the jitter only spreads the dots of a round
    rows = result["rows"]
    failed = sum(bool(r.get("error")) for r in rows)
    for ok, style, label in (
        (True, dict(marker="o", color="tab:blue"), "feasible"),
        (False, dict(marker="x", color="tab:red"), "infeasible"),
    ):
        pts = [
            (int(_number(r.get("round"))), objective(spec, r))
            for r in rows
            if feasible(spec, r) == ok and math.isfinite(objective(spec, r))
        ]
        if pts:
            x, y = np.array(pts).T
            ax.plot(
                x + rng.uniform(-0.15, 0.15, x.size),
                y,
                ls="none",
                alpha=0.7,
                label=f"{label} ({len(pts)})",
                **style,
            )
    so_far = [
        (r["round"], r["best_so_far"]) for r in result["rounds"] if math.isfinite(r["best_so_far"])
    ]
    if so_far:
        ax.step(*np.array(so_far).T, where="post", color="k", label="best feasible so far")
    if failed:
        ax.plot([], [], ls="none", label=f"failed runs ({failed}, not drawn)")
    ys = [objective(spec, r) for r in rows if math.isfinite(objective(spec, r))]
    if ys and min(ys) > 0:
        ax.set_yscale("log")
    ax.set_xticks(range(len(result["rounds"])))
    ax.set_xlabel("round")
    ax.set_ylabel("objective" if len(spec.minimise) > 1 else spec.minimise[0])
    ax.set_title(
        f"ric tune {spec.name}: each round's runs; objective: the largest of\n"
        + ", ".join(spec.minimise),
        fontsize=9,
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save(fig, out / "tune.png")


def main(argv: list[str] | None = None) -> int:
    """``ric tune SPEC.yaml [--engine local|ray] [--address A] [--jobs N] [--out DIR]
    [--transport inproc|ros]``: exit 0 with a feasible best, 1 without."""
    import argparse

    p = argparse.ArgumentParser(
        prog="ric tune",
        description="search the parameters that "
        "minimise an objective under constraints, in rounds of "
        "study runs",
    )
    p.add_argument("spec", help="the tune's YAML file")
    add_engine_options(p, "runs/tune-<name>")
    args = p.parse_args(argv)
    try:
        spec = load_tune(args.spec)
        out = Path(args.out or f"runs/tune-{spec.name}")
        result = run_tune(spec, out, engine_of(args), RUNNERS[args.transport])
    except ValueError as exc:
        print(f"ric tune: {exc}", file=sys.stderr)
        return 2
    print(f"table: {out / TABLE} ({len(result['rows'])} runs)")
    print(f"result: {write_result(spec, result, out)}")
    print(f"figure: {write_figure(spec, result, out)}")
    best = result["best"]
    if best is None:
        print("ric tune: no run met the constraints", file=sys.stderr)
        return 1
    print(
        f"best: objective {objective(spec, best):.4g} with "
        + ", ".join(f"{n} = {_fmt(best[n])}" for n in spec.space)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
