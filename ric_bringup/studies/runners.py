"""A study's runners (one row run in-process, as a ROS system, or as a millisecond check)
and what wraps each run on the worker that runs it: its scratch folder, its metrics
flattened into a row, its files collected to travel back to the driver."""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .spec import _needs_base, base_params, params_of, scenario_of


def flatten(metrics: dict, prefix: str = "") -> dict:
    """Nested metrics as one level of ``a.b`` columns (lists and dicts of numbers)."""
    out = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, (int, float, str, bool)) or v is None:
            out[key] = v
    return out


KEEP = (
    "crank_tracking_max_deg",
    "crank_tracking_rms_deg",
    "joint_excursion_deg",
    "peak_torque_nm",
    "ee_impedance_residual_rms",
    "steps",
    "missed_deadlines",
    "finite",
    "stable",
    "torque_saturation_fraction",
    "torque_rate_limited_fraction",
    "torque_ripple_rms_nm",
    "torque_ripple_growth",
    "torque_ripple_unexplained_nm",
    "stable_signals",
    "stable_by",
    "margin_weakest_per_s",
    "margin_weakest_rho",
    "margin_weakest_t_s",
    "healthy",
    "control_ok",  # the control verdict (control_verdict.py): stable, task error, guard
    "task_error",
    "guard",
)
# ... and of a position / pose run (a scenario's): its end-effector errors, posture error,
# contact and disturbance
TASK_KEEP = (
    "task",
    "position_error_max_mm",
    "position_error_rms_mm",
    "orientation_error_max_deg",
    "orientation_error_rms_deg",
    "posture_error_max_deg",
    "contact",
    "disturbance",
)


CRANK_ONLY = ("crank_tracking_max_deg", "crank_tracking_rms_deg")  # NaN without a crank


def _run_row(row: dict, spec: dict, out_dir: str, transport: str) -> dict:
    m, run_dir = run_metrics(row, spec, out_dir, transport)
    crank = m.get("task", "polar") == "polar"
    # a crank run's posture error too: its columns name the weighted joints (the
    # summary's excursion columns, :func:`weighted_names`)
    keep = (
        KEEP + ("posture_error_max_deg",)
        if crank
        else tuple(k for k in KEEP if k not in CRANK_ONLY) + TASK_KEEP
    )
    # the file's name in the run's folder; the driver, which stores the folder, makes it
    # the path there (store_artifacts)
    params_file = run_dir / PARAMS
    return {k: m[k] for k in keep if k in m} | {
        "params_file": PARAMS if params_file.exists() else ""  # record: none
    }


def run_metrics(row: dict, spec: dict, out_dir: str, transport: str) -> tuple[dict, Path]:
    """Run a row (lockstep, in ``out_dir/runs/<dir or run id>``, replacing what a run cut
    short left there): all its metrics, and its folder."""
    from ..analysis.run_metrics import run

    run_dir = Path(out_dir) / "runs" / run_dir_name(row)
    if run_dir.exists():  # a run cut short (its row is not in the table): start it afresh
        import shutil

        shutil.rmtree(run_dir)
    scenario = scenario_of(row, spec)
    base = base_params(spec.get("config"), scenario) if _needs_base(row["inputs"]) else None
    m = run(
        config=spec.get("config"),
        lockstep=True,
        duration=spec.get("duration"),
        out=run_dir,
        params=params_of(row["inputs"], base),
        low_latency=False,
        transport=transport,
        scenario=scenario,
        margin_postures=int(spec.get("margin") or 0),
        # what the run keeps (a study's record:; a ROS run records its bag)
        keep=spec.get("record", "bag") if transport == "inproc" else "bag",
    )
    return m, run_dir


def ros_runner(row: dict, spec: dict, out_dir: str) -> dict:
    """One run as a ROS system (two node processes, private domain): its metrics."""
    return _run_row(row, spec, out_dir, "ros")


def inproc_runner(row: dict, spec: dict, out_dir: str) -> dict:
    """One run in the worker's own process (``ric run --transport inproc``: the nodes'
    per-step code, no DDS; the same metrics as :func:`ros_runner`, bit for bit): its
    metrics."""
    return _run_row(row, spec, out_dir, "inproc")


RUNNERS = {"inproc": inproc_runner, "ros": ros_runner}


def check_runner(row: dict, spec: dict, out_dir: str) -> dict:
    """A run that costs milliseconds (no ROS, no physics): a fixed computation of the row's
    seed and inputs, and where it ran. ``ric study --check`` uses it to try an engine or a
    cluster and a spec before spending hours on them; its table is the same on every
    engine for the same spec."""
    rng = np.random.default_rng(row["seed"])
    A = rng.normal(size=(6, 6))
    x = float(np.linalg.norm(np.linalg.solve(A @ A.T + np.eye(6), rng.normal(size=6))))
    numbers = [v for v in row["inputs"].values() if isinstance(v, (int, float))]
    host = node = "local"
    ray = sys.modules.get("ray")  # a Ray worker has it; a local worker needs no import
    if ray is not None and ray.is_initialized():
        host = ray.util.get_node_ip_address()
        node = ray.get_runtime_context().get_node_id()[:12]
    return {"check": x + float(sum(numbers)), "host": host, "node": node, "pid": os.getpid()}


PARAMS = "params.yaml"
ARTIFACTS = "_artifacts"  # a result's key: the files of its run's folder, {name: bytes}
BAG_FILES = ("metadata.yaml", "*.mcap", "*.db3")  # a rosbag2 bag's files, in a run's folder


def run_dir_name(row: dict) -> str:
    """The name of a row's folder under ``runs/``: its "dir", else its run id."""
    return row.get("dir", row["run_id"])


def _is_bag_file(path: Path) -> bool:
    return any(path.match(pattern) for pattern in BAG_FILES)


def _collect(scratch: Path, bags: str | None) -> dict:
    """The files a run left in ``scratch`` (its out_dir on the host that ran it), to
    travel back: {path in it: bytes} of its small files (its folder's metrics.json,
    params.yaml, margin.json, a ROS run's node logs) and, without ``bags`` (a folder
    every host sees), its bag's files too; with it, the bag's files are moved there, as
    ``bags/<the run's folder name>/``."""
    files = {}
    for path in sorted(scratch.rglob("*")):
        if not path.is_file():
            continue
        rel = path.relative_to(scratch)
        if bags and _is_bag_file(path):
            dest = Path(bags, *(rel.parts[1:] if rel.parts[0] == "runs" else rel.parts))
            dest.parent.mkdir(parents=True, exist_ok=True)
            if dest.exists():  # a run cut short left its bag: this one replaces it
                dest.unlink()
            shutil.move(str(path), str(dest))
        else:
            files[str(rel)] = path.read_bytes()
    return files


def _clear(scratch: Path) -> None:
    for child in scratch.iterdir():
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child, ignore_errors=True)
        else:
            child.unlink(missing_ok=True)


_SCRATCH: dict[int, Path] = {}  # this process's scratch folder (by pid: a fork gets its own)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's: alive
        pass
    return True


def _scratch() -> Path:
    """The folder this worker process runs its runs in, one at a time (the ``out_dir``
    its runner gets: emptied once the run's files are collected): ``ric-runs-<uid>/<pid>``
    in the host's temp folder. Removed when the process exits; the folders of processes
    that ended without (a Ray worker killed, a pool's worker ending by ``os._exit``) are
    removed by the next process that makes its own."""
    pid = os.getpid()
    if pid not in _SCRATCH:
        import atexit
        import multiprocessing.util

        base = Path(tempfile.gettempdir()) / f"ric-runs-{os.getuid()}"
        base.mkdir(mode=0o700, exist_ok=True)
        for old in base.iterdir():
            if old.name.isdigit() and int(old.name) != pid and not _alive(int(old.name)):
                shutil.rmtree(old, ignore_errors=True)
        path = base / str(pid)
        if path.exists():  # a process of the same id, ended: its leftovers
            shutil.rmtree(path, ignore_errors=True)
        path.mkdir()
        _SCRATCH[pid] = path
        atexit.register(shutil.rmtree, path, True)
        # a multiprocessing worker ends by os._exit, past atexit, but runs these
        multiprocessing.util.Finalize(None, shutil.rmtree, (path, True), exitpriority=0)
    return _SCRATCH[pid]


def _safe(runner, row: dict, spec: dict, out_dir: str) -> dict:
    """A run's row: its inputs and metrics, or the error that ended it; and the files of
    its folder (:data:`ARTIFACTS`), which the driver stores (:func:`store_artifacts`).

    The runner works in a scratch folder of the host that runs it (:func:`_scratch`),
    emptied when the run ends however it ends: a run on another host leaves no file
    there. Its small files come back in the result (the driver writes them where the
    runner wrote them, its ``out`` for the scratch folder); its bag goes to
    ``spec["bags"]`` when there is one (the study's shared path; else the driver's
    ``out/runs`` when the engine runs on the driver's machine), else back in the result
    with the small ones."""
    t0 = time.monotonic()
    scratch = _scratch()
    try:
        try:
            metrics, error = runner(row, spec, str(scratch)), ""
            files = _collect(scratch, spec.get("bags"))
        except Exception as exc:  # a run that fails is a row too, marked, not the end
            metrics, error, files = {}, f"{type(exc).__name__}: {exc}", {}
    finally:
        _clear(scratch)  # however the run ended, none of its files stays here
    out = {
        "run_id": row["run_id"],
        "seed": row["seed"],
        **row.get("tags", {}),
        **row["inputs"],
        **flatten(metrics),
        "error": error,
        "wall_s": round(time.monotonic() - t0, 3),
    }
    if files:
        out[ARTIFACTS] = files
    return out


def store_artifacts(result: dict, out: Path, run_dir: Path) -> dict:
    """``result`` (:func:`_safe`'s) without its files, which are written where its runner
    wrote them, under the driver's ``out`` instead of the worker's scratch folder; its
    ``params_file`` (a name in its folder ``run_dir``, ``out/runs/<its folder>``) made
    the path there."""
    files = result.pop(ARTIFACTS, None)
    if not files:
        return result
    for name, data in files.items():
        path = out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    if result.get("params_file"):
        result["params_file"] = str(run_dir / result["params_file"])
    return result
