"""`ric bench law --instructions`: the law's cost in instructions per control step.

A wall-clock figure moves with the machine (this one runs the same code at half speed on
some days); the number of instructions a step executes does not. Valgrind's callgrind counts
them: each (arm, mode) row runs one small worker process under it twice, with ``n_short``
and ``n_long`` calls of :func:`~ric_controller.law.compute_torque` on the states
:func:`~ric_lab.bench.law.time_law` uses, and the difference of the two totals divided
by ``n_long - n_short`` is one step's count: the interpreter's start-up, the imports, the
model's loading and the first calls' warm-up are in both totals and cancel.

The count is of the whole process (Python's interpreter, numpy, Pinocchio, OpenBLAS in
one thread), which is what a step costs; it is the same on every run of the same code and
libraries (a few instructions of a per-call allocator's luck aside), so a change of the law
is judged on it.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

# the rows counted: the paper's arm and the iiwa with the 6-D pose task, every mode
CASES = ("planar arm", "iiwa pose")
_TOTALS = re.compile(r"^(?:summary|totals):\s+(\d+)", re.M)


class NoValgrind(RuntimeError):
    """Valgrind is not installed: there is nothing to count instructions with."""


def _worker(case: str, mode: str, n: int) -> None:
    """The counted process: ``n`` law calls of ``case`` in ``mode`` (nothing timed)."""
    from ric_controller.law import compute_torque

    from .law import _cases, law_inputs

    # the cases are built lazily: stop at the one counted (the larger chains are not built)
    found = next((c for c in _cases() if c[0] == case), None)
    if found is None:
        raise SystemExit(f"no case {case!r}; cases: {', '.join(CASES)}")
    _, model, q0, kind = found
    task, gains, target, states = law_inputs(model, q0, kind, mode)
    for i in range(n):
        compute_torque(states[i % 64], target, gains, model, task)


def _count(case: str, mode: str, n: int, out: Path) -> int:
    """Instructions the worker process executes with ``n`` calls (callgrind's total,
    written to the file ``out``)."""
    return _count_cmd([__name__, case, mode, str(n)], out, f"({case}, {mode}, n={n})")


def _count_cmd(module_args: list[str], out: Path, label: str) -> int:
    """Instructions of ``python -m *module_args`` under callgrind (its total, written to
    the file ``out``); ``label`` names the worker in an error."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    cmd = [
        "valgrind",
        "--tool=callgrind",
        f"--callgrind-out-file={out}",
        sys.executable,
        "-m",
        *module_args,
    ]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-5:])
        raise RuntimeError(f"the counted worker {label} failed:\n{tail}")
    found = _TOTALS.search(out.read_text()) if out.exists() else None
    if found is None:
        # the interpreter re-executed itself out of valgrind's sight (a .pth bootstrap
        # that sets the library path): callgrind then saw no instruction of the work
        raise RuntimeError(f"callgrind wrote no total for {label} in {out}")
    return int(found.group(1))


def check_counting(short, long, names: tuple[str, str]) -> None:
    """Refuse a count before any worker starts: :class:`NoValgrind` when valgrind is not on
    the PATH, ValueError unless the long run (``long``) exceeds the short one (``short``),
    whose difference is what is counted; ``names``: the two arguments', for the message."""
    if shutil.which("valgrind") is None:
        raise NoValgrind(
            "valgrind is not installed (Debian: apt-get install valgrind): the instruction "
            "counts need its callgrind tool"
        )
    if long <= short:
        raise ValueError(f"{names[1]} ({long}) must exceed {names[0]} ({short})")


def count_law(
    cases=CASES, modes=None, n_short: int = 20, n_long: int = 220, progress=None
) -> list[dict]:
    """Rows {case, mode, m, l, instructions_per_step, n_short, n_long} for every case and
    mode. Raises :class:`NoValgrind` when valgrind is not on the PATH."""
    from ric_controller.law import MODES

    from .law import TASK_DIM, _cases

    check_counting(n_short, n_long, ("n_short", "n_long"))
    dims = {name: (model.m, TASK_DIM[kind]) for name, model, _, kind in _cases()}
    for case in cases:
        if case not in dims:
            raise ValueError(f"no case {case!r}; cases: {', '.join(dims)}")
    jobs = [(case, mode, n) for case in cases for mode in modes or MODES for n in (n_short, n_long)]
    if progress is not None:
        progress(f"{len(jobs)} processes under callgrind, {os.cpu_count()} at a time")
    with tempfile.TemporaryDirectory(prefix="ric-callgrind-") as tmp:
        # one process a core: each runs single-threaded, and the counts do not depend on
        # what runs beside them (a count is not a time)
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            totals = dict(
                zip(
                    jobs,
                    pool.map(lambda job: _count(*job, Path(tmp) / "_".join(map(str, job))), jobs),
                )
            )
    rows = []
    for case in cases:
        for mode in modes or MODES:
            m, l = dims[case]
            per_step = (totals[case, mode, n_long] - totals[case, mode, n_short]) / (
                n_long - n_short
            )
            rows.append(
                {
                    "case": case,
                    "mode": mode,
                    "m": m,
                    "l": l,
                    "instructions_per_step": per_step,
                    "n_short": n_short,
                    "n_long": n_long,
                }
            )
    return rows


def print_counts(rows: list[dict]) -> None:
    print(f"{'case':<20} {'m':>3} {'l':>2} {'mode':<13} {'instructions/step':>18}")
    for r in rows:
        print(
            f"{r['case']:<20} {r['m']:>3} {r['l']:>2} {r['mode']:<13} "
            f"{r['instructions_per_step']:>18,.0f}"
        )
    if rows:
        print(
            f"(callgrind: the total of {rows[0]['n_long']} calls less that of "
            f"{rows[0]['n_short']}, per call; the whole process, one OpenBLAS thread)"
        )


if __name__ == "__main__":
    _worker(sys.argv[1], sys.argv[2], int(sys.argv[3]))
