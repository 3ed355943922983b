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

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

NODES = ("ric_sim", "ric_controller")
ERR_SPEC = "study spec {path}: {reason}"
ERR_NAME = (
    "parameter {name!r} must be <node>.<parameter>, <node>.<parameter>[i,j,...] "
    "(elements of a list parameter) or 'factor', with node one of {nodes}"
)
ERR_RANDOM = (
    "random parameter {name!r}: give {{uniform: [low, high]}}, "
    "{{normal: [mean, std]}}, {{integers: [low, high]}} or "
    "{{choice: [v1, v2, ...]}}, got {value!r}"
)
TABLE = "runs.csv"
SETTINGS = "study.json"  # what every run of a table shares (config, scenario, duration)
ERR_SETTINGS = (
    "{out} holds runs of other settings ({old}, not {new}): they would be taken "
    "as done; remove it or choose another output folder"
)
LOOPBACK = "127.0.0.1"
SINGLE_NODE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # 0: Ray's single-node, loopback mode
ERR_NOT_LOOPBACK = (
    "the local Ray came up on {ip}, not on 127.0.0.1: ray was imported before "
    "the study could ask for its single-node mode; start again with {env}=0 "
    "in the environment"
)


@dataclass(frozen=True)
class StudySpec:
    """What a study runs (see the module docstring for the file)."""

    name: str
    config: str | None = None
    scenario: str | None = None
    duration: float | None = None
    repetitions: int = 1
    seed: int = 0
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    margin: int = 0  # postures of the stability margin per run (0: none)
    record: str = "metrics"  # what each run keeps in its folder: none | metrics | bag
    artifacts: dict = field(default_factory=dict)  # {bags: a path every host shares}


ERR_ARTIFACTS = (
    "artifacts takes {{bags: PATH}} (a folder every host of the cluster sees), got {value!r}"
)
RECORD = ("none", "metrics", "bag")  # a run's record: ric_bringup.running.inproc.RECORD
ERR_RECORD = "record must be one of none, metrics, bag, got {value!r}"
ERR_MARGIN = "margin must be a whole number of postures >= 0, got {value!r}"


def check_margin(value) -> None:
    """ValueError unless ``value`` is a study's or a tune's ``margin`` (postures >= 0)."""
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
        raise ValueError(ERR_MARGIN.format(value=value))


FACTOR = "factor"  # the joint impedance of the weighted joints scaled (as `ric sweep` has it)
SCENARIO = "scenario"  # a grid axis: each row's scenario (a name or a path), config over it
ERR_SCENARIO = (
    "give the scenario as the spec's 'scenario:' or as a grid axis "
    "'scenario: [...]', not both, and not as a random draw"
)
ELEMENTS = re.compile(r"^(?P<name>[^\[\]]+)\[(?P<idx>\d+(?:\s*,\s*\d+)*)\]$")
ERR_ELEMENT = (
    "parameter {name!r}: {param!r} of the config is not a list with elements "
    "{idx} (it is {value!r})"
)
ERR_BASE = "{what} needs the list parameter {param!r} in the params file"


def _check_name(name: str) -> None:
    if name in (FACTOR, SCENARIO):
        return
    m = ELEMENTS.match(name)
    node, _, param = (m["name"] if m else name).partition(".")
    if node not in NODES or not param:
        raise ValueError(ERR_NAME.format(name=name, nodes=NODES))


def load_spec(path: str | Path) -> StudySpec:
    """Read and check a spec file; a ValueError names what is wrong."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(ERR_SPEC.format(path=path, reason=exc)) from None
    if not isinstance(data, dict):
        raise ValueError(ERR_SPEC.format(path=path, reason="not a mapping"))
    unknown = set(data) - set(StudySpec.__dataclass_fields__)
    if unknown:
        raise ValueError(ERR_SPEC.format(path=path, reason=f"unknown keys {sorted(unknown)}"))
    spec = StudySpec(**{"name": path.stem, **data})
    if SCENARIO in spec.random or (SCENARIO in spec.grid and spec.scenario is not None):
        raise ValueError(ERR_SPEC.format(path=path, reason=ERR_SCENARIO))
    for name, values in spec.grid.items():
        _check_name(name)
        if not isinstance(values, list) or not values:
            raise ValueError(
                ERR_SPEC.format(path=path, reason=f"grid {name!r} needs a list of values")
            )
    for name, dist in spec.random.items():
        _check_name(name)
        ok = (
            isinstance(dist, dict)
            and len(dist) == 1
            and (
                ("uniform" in dist and len(dist["uniform"]) == 2)
                or ("normal" in dist and len(dist["normal"]) == 2)
                or ("integers" in dist and len(dist["integers"]) == 2)
                or ("choice" in dist and len(dist["choice"]) > 0)
            )
        )
        if not ok:
            raise ValueError(ERR_RANDOM.format(name=name, value=dist))
    if not (isinstance(spec.repetitions, int) and spec.repetitions >= 1):
        raise ValueError(ERR_SPEC.format(path=path, reason="repetitions must be >= 1"))
    try:
        check_margin(spec.margin)
    except ValueError as exc:
        raise ValueError(ERR_SPEC.format(path=path, reason=exc)) from None
    if spec.record not in RECORD:
        raise ValueError(ERR_SPEC.format(path=path, reason=ERR_RECORD.format(value=spec.record)))
    a = spec.artifacts
    if (
        not (isinstance(a, dict) and set(a) <= {"bags"} and isinstance(a.get("bags", ""), str))
        or a.get("bags") == ""
    ):
        raise ValueError(ERR_SPEC.format(path=path, reason=ERR_ARTIFACTS.format(value=a)))
    return spec


def _draw(dist: dict, rng: np.random.Generator):
    if "uniform" in dist:
        return float(rng.uniform(*dist["uniform"]))
    if "normal" in dist:
        return float(rng.normal(*dist["normal"]))
    if "integers" in dist:  # low to high, both included
        low, high = dist["integers"]
        return int(rng.integers(low, high + 1))
    choices = dist["choice"]
    return choices[int(rng.integers(len(choices)))]


def run_id(inputs: dict) -> str:
    """A short name of a run made of its inputs (the same inputs: the same id)."""
    text = json.dumps(inputs, sort_keys=True, default=float)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def expand(spec: StudySpec) -> list[dict]:
    """Every run of the study, in a fixed order: {"run_id", "seed", "inputs"}, the inputs
    being {"node.param": value} of the grid cell and the random draws of the run's seed."""
    names = list(spec.grid)
    cells = list(itertools.product(*(spec.grid[n] for n in names))) or [()]
    out = []
    for cell in cells:
        for rep in range(spec.repetitions):
            seed = int(np.random.SeedSequence([spec.seed, rep]).generate_state(1)[0])
            rng = np.random.default_rng(seed)
            inputs = dict(zip(names, cell))
            inputs.update({n: _draw(d, rng) for n, d in sorted(spec.random.items())})
            out.append({"run_id": run_id({**inputs, "seed": seed}), "seed": seed, "inputs": inputs})
    return out


def base_params(config: str | None, scenario: str | None = None) -> dict:
    """{node: {param: value}} of a run's params file (the scenario's with ``config`` over
    it, or ``config``; default: the paper's: :func:`scenarios.load_run_config`), resolved
    as the run resolves it (:func:`run_config.resolve`: every parameter, per-joint maps as
    arrays, the defaults the nodes compute): the values that ``factor`` and
    ``node.param[i]`` inputs change. RunError: no such scenario or a bad per-joint map;
    ParameterConfigError: a value a node would refuse."""
    from ..running.run_config import resolve
    from ..running.scenarios import load_run_config

    params = resolve(load_run_config(config, scenario)).params()
    return {node: params[node] for node in NODES}


def scenarios_of(spec) -> list:
    """The scenarios a study's runs start from: its ``scenario`` axis's values, else
    [its ``scenario:``] (None: the params file alone)."""
    return list(getattr(spec, "grid", {}).get(SCENARIO) or [spec.scenario])


def settings_of(spec) -> dict:
    """What every run of a study's table shares (a StudySpec's or a TuneSpec's params
    file, scenario — the list of a ``scenario`` axis — and duration): ``study.json``, so a
    table of other settings is refused, not resumed."""
    scenario = scenarios_of(spec) if SCENARIO in getattr(spec, "grid", {}) else spec.scenario
    settings = {"config": spec.config, "scenario": scenario, "duration": spec.duration}
    if getattr(spec, "margin", 0):  # only when set: the tables of before stay resumable
        settings["margin"] = spec.margin
    return settings


def scenario_of(row: dict, spec: dict):
    """A row's scenario: its own (a ``scenario`` axis), else the study's (``spec``: the
    settings, :func:`settings_of`)."""
    return row["inputs"].get(SCENARIO, spec.get("scenario"))


def weighted_joints(base: dict) -> tuple[int, ...]:
    """The joints the factor scales (indices into the controlled joints): those weighted
    above the smallest weight in ``base`` (controller parameters): the paper's joints 1
    and 4, a scenario's null-space joint; every joint when every weight is the same or
    ``base`` has none (as metrics' posture error takes them)."""
    w = [float(x) for x in base.get("weight") or []]
    held = tuple(i for i, x in enumerate(w) if x > min(w)) if w else ()
    return held or tuple(range(len(w) or len(base.get("M_j_des") or [])))


def joint_label(name: str) -> str:
    """A joint's name as a table's label: ``joint4`` as "joint 4" (the paper's arm's
    names), any other name as it is."""
    m = re.fullmatch(r"joint(\d+)", name)
    return f"joint {m[1]}" if m else name


def joints_text(held: tuple[int, ...]) -> str:
    """Joint indices (from 0) in words, numbered from 1: "joint 3", "joints 1 and 4",
    "joints 1, 2 and 5"."""
    n = [str(i + 1) for i in held]
    if len(n) < 2:
        return "joint " + "".join(n)
    return "joints " + ", ".join(n[:-1]) + " and " + n[-1]


def weighted_names(row: dict, prefix: str = "joint_excursion_deg.") -> list[str]:
    """The weighted joints' names of a study row (flattened metrics): those with a
    ``posture_error_max_deg.<name>`` column (metrics computes it for the weighted joints
    only), in the order of the row's ``prefix`` columns; every joint of those columns when
    the row has no posture error (a table written before it was kept)."""
    names = [c[len(prefix) :] for c in row if c.startswith(prefix) and _has(row, c)]
    held = [n for n in names if _has(row, f"posture_error_max_deg.{n}")]
    return held or names


def scaled_gains(base: dict, factor: float) -> dict:
    """M_j*, B_j*, K_j* of ``base`` (controller parameters) with the weighted joints
    (:func:`weighted_joints`: the paper's joints 1 and 4) scaled: M_j* and K_j* by
    ``factor``, B_j* by its square root (the natural frequency kept; the damping ratio
    B/(2 sqrt(K M)) divided by the square root of ``factor``)."""
    out = {}
    for name, scale in (("M_j_des", factor), ("K_j_des", factor), ("B_j_des", math.sqrt(factor))):
        if not isinstance(base.get(name), list):
            raise ValueError(ERR_BASE.format(what="factor", param=name))
        v = [float(x) for x in base[name]]
        for i in weighted_joints(base):
            v[i] *= scale
        out[name] = v
    return out


def params_of(inputs: dict, base: dict | None = None) -> dict:
    """{node: {param: value}} of a run's inputs, as :func:`ric_bringup.run` takes them.

    ``node.param`` sets the parameter; ``node.param[i,j]`` sets elements i and j of the
    list parameter (the rest as in ``base``, {node: {param: value}} of the params file:
    :func:`base_params`); ``factor`` scales the joint impedance of the weighted joints
    (:func:`scaled_gains`: the paper's joints 1 and 4)."""
    out: dict = {}
    for name, value in inputs.items():
        if name == SCENARIO:  # not a parameter: the file the run starts from
            continue
        if name == FACTOR:
            out.setdefault("ric_controller", {}).update(
                scaled_gains(base["ric_controller"], float(value))
            )
            continue
        m = ELEMENTS.match(name)
        node, _, param = (m["name"] if m else name).partition(".")
        if m is None:
            out.setdefault(node, {})[param] = value
            continue
        idx = [int(i) for i in m["idx"].split(",")]
        current = out.get(node, {}).get(param, (base or {}).get(node, {}).get(param))
        if not isinstance(current, list) or max(idx) >= len(current):
            raise ValueError(ERR_ELEMENT.format(name=name, param=param, idx=idx, value=current))
        current = [float(x) for x in current]
        for i in idx:
            current[i] = float(value)
        out.setdefault(node, {})[param] = current
    return out


def _needs_base(inputs: dict) -> bool:
    return any(n == FACTOR or ELEMENTS.match(n) for n in inputs)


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


WINDOW_MIN = 16  # Ray tasks in flight at least (4 per CPU of the cluster otherwise)


class LocalEngine:
    """Runs on this machine, ``jobs`` worker processes at a time. Used as a context
    (``with engine:``), its workers stay up between calls of :meth:`map` (the rounds of a
    tune); otherwise each call starts and stops its own."""

    name = "local"
    local = True  # its workers see this machine's folders

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = jobs or os.cpu_count() or 1
        self._pool = None

    def _start(self):
        import concurrent.futures as cf
        import multiprocessing as mp

        # spawn: a worker starts clean (no rclpy context or threads of this process)
        return cf.ProcessPoolExecutor(self.jobs, mp_context=mp.get_context("spawn"))

    def __enter__(self):
        self._pool = self._start()
        return self

    def __exit__(self, *exc) -> None:
        self._pool.shutdown(cancel_futures=True)
        self._pool = None

    def map(self, runner, rows, spec: dict, out_dir: str):
        import concurrent.futures as cf

        pool = self._pool or self._start()
        try:
            futures = [pool.submit(_safe, runner, r, spec, out_dir) for r in rows]
            for f in cf.as_completed(futures):
                yield f.result()
        finally:
            if pool is not self._pool:
                pool.shutdown(cancel_futures=True)


class InlineEngine:
    """Runs in the driver's own process, one at a time: what the driver costs per run,
    without a worker between (``ric bench study-driver``, the driver's tests)."""

    name = "inline"
    local = True
    jobs = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass

    def map(self, runner, rows, spec: dict, out_dir: str):
        for r in rows:
            yield _safe(runner, r, spec, out_dir)


def windowed(submit, wait, items, window: int):
    """Results of ``submit(item)`` for every item, as they end, with at most ``window``
    submitted and not yet returned: ``wait(pending)`` -> (one done, the rest) never sees
    more than ``window`` of them, so what the driver spends per run on waiting does not
    grow with the number of runs (a wait on every pending task would cost the whole
    list for each run that ends: quadratic in the runs)."""
    items = iter(items)
    pending: list = []
    while True:
        for item in items:
            pending.append(submit(item))
            if len(pending) >= window:
                break
        if not pending:
            return
        done, pending = wait(pending)
        yield done


def _on_loopback(address: str | None) -> bool:
    """Whether a Ray address (``host:port``) names this machine's loopback."""
    host = (address or "").rpartition(":")[0].strip("[]")
    return host in (LOOPBACK, "localhost", "::1")


class RayEngine:
    """Runs as Ray tasks, one per run: on a local Ray (started here, bound to 127.0.0.1,
    no dashboard, shut down at the end however the study ends) or on the cluster at
    ``address``. Used as a context (``with engine:``), Ray stays up between calls of
    :meth:`map`; otherwise each call starts and stops it."""

    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None) -> None:
        self.address, self.jobs = address, jobs
        self._held = False

    @property
    def local(self) -> bool:
        """Whether its workers see this machine's folders (a Ray started here)."""
        return not self.address

    def _start(self):
        local = not self.address
        if (local or _on_loopback(self.address)) and "ray" not in sys.modules:
            # Ray's single-node mode: every Ray server of this machine's Ray on 127.0.0.1
            # (Ray reads the switch when it is imported); a driver joining a cluster at
            # 127.0.0.1 needs it too: without it Ray turns that address into the
            # machine's outward one, where a cluster bound to the loopback is not
            os.environ.setdefault(SINGLE_NODE_ENV, "0")
        import ray

        env = {"env_vars": {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}}
        try:
            if local:
                ctx = ray.init(
                    num_cpus=self.jobs or os.cpu_count(),
                    include_dashboard=False,
                    logging_level="ERROR",
                    runtime_env=env,
                )
                ip = ctx.address_info.get("node_ip_address")
                if ip != LOOPBACK:
                    raise RuntimeError(ERR_NOT_LOOPBACK.format(ip=ip, env=SINGLE_NODE_ENV))
            else:
                ray.init(address=self.address, logging_level="ERROR", runtime_env=env)
        except BaseException:
            if ray.is_initialized():
                ray.shutdown()
            raise
        return ray

    def __enter__(self):
        self._start()
        self._held = True
        return self

    def __exit__(self, *exc) -> None:
        import ray

        self._held = False
        if ray.is_initialized():
            ray.shutdown()

    def map(self, runner, rows, spec: dict, out_dir: str):
        owned = not self._held
        ray = self._start() if owned else sys.modules["ray"]
        try:
            task = ray.remote(num_cpus=1)(_safe)
            # enough in flight to keep every CPU of the cluster busy, not every run at once
            window = max(WINDOW_MIN, 4 * int(ray.cluster_resources().get("CPU", 1)))

            def wait(pending):
                done, rest = ray.wait(pending, num_returns=1)
                return done[0], rest

            for ref in windowed(
                lambda r: task.remote(runner, r, spec, out_dir), wait, rows, window
            ):
                yield ray.get(ref)
        finally:
            if owned and ray.is_initialized():
                ray.shutdown()


def _scan_table(path: Path) -> tuple[list[str], list[dict], int, int]:
    """``runs.csv`` read back: its columns, its complete rows, the byte length they take
    and how many records at its end were cut short (0 or 1).

    The table is appended a row at a time, so a process killed while writing leaves at
    most its last record incomplete: one not ending with its line end, ending inside a
    quoted field (a value with a line break), or with fewer fields than the header. That
    record is not a result: it is left out (its run runs again). An incomplete record
    anywhere else is a damaged table: ValueError."""
    if not path.exists():
        return [], [], 0, 0
    data = path.read_bytes()
    pos = 0

    def lines():
        nonlocal pos
        for raw in io.BytesIO(data):
            pos += len(raw)
            yield raw.decode("utf-8", "surrogateescape")

    records: list[tuple[list[str], int]] = []
    reader = csv.reader(lines(), strict=True)
    cut = 0
    try:
        for fields in reader:
            if fields:  # a blank line is no record
                records.append((fields, pos))
    except csv.Error as exc:
        if pos < len(data):
            raise ValueError(f"{path}: not a table ({exc})") from None
        cut = 1  # the file ends inside a quoted field: its last record cut short
    if records and not data[: records[-1][1]].endswith(b"\n"):
        records.pop()  # its last record has no line end: cut short
        cut = 1
    if not records:
        return [], [], 0, cut
    columns, good = records[0][0], records[0][1]
    rows = []
    for k, (fields, end) in enumerate(records[1:], start=2):
        if len(fields) != len(columns):
            if k < len(records):
                raise ValueError(
                    f"{path}: record {k} has {len(fields)} fields, the header {len(columns)}"
                )
            cut = 1
            break
        rows.append(dict(zip(columns, fields)))
        good = end
    return columns, rows, good, cut


def read_table(path: Path) -> list[dict]:
    """The complete rows of the table at ``path`` ([] without one): a record its writer
    was killed in the middle of is left out (:func:`_scan_table`)."""
    return _scan_table(path)[1]


class TableWriter:
    """``runs.csv`` written as runs end: each row appended and flushed (a process killed
    loses no row it reported; at most a record cut short, which :func:`read_table` leaves
    out), never the table rewritten per row.

    The header is the table's first row's columns; a row bringing columns the header lacks
    (a run whose task has other metrics, a first run that failed) has the table rewritten
    once, with the header widened (at most once per new column: their number, not the
    runs', bounds the rewrites), into a temporary file put in place whole. The driver
    rewrites it once more at the end, in the study's order (:func:`run_rows`).

    ``rows_written``, ``bytes_written`` and ``rewrites`` count what it wrote (a
    measure of the driver's cost per run that the machine's speed does not move)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.columns: list[str] = []
        self.rows_written = self.bytes_written = self.rewrites = 0
        self._f = None
        self._buf = io.StringIO()

    def open(self, columns: list[str], good_bytes: int) -> None:
        """Append to the table as read back (:func:`_scan_table`): a record cut short at
        its end is cut off first."""
        self.columns = list(columns)
        if self.path.exists() and self.path.stat().st_size != good_bytes:
            os.truncate(self.path, good_bytes)
        self._f = open(self.path, "a", newline="", encoding="utf-8", errors="surrogateescape")

    def _line(self, values) -> str:
        self._buf.seek(0)
        self._buf.truncate()
        csv.writer(self._buf).writerow(values)
        return self._buf.getvalue()

    def append(self, row: dict, table: list[dict]) -> None:
        """Add ``row``; ``table``: every row the file must then hold, ``row`` last (read
        only when the header must widen)."""
        if self._f is None:
            self.open([], 0)
        if not self.columns or any(k not in self.columns for k in row):
            if self.rows_written or self.path.stat().st_size:
                self.rewrite(table)
                return
            self.columns = list(row)
            self._write(self._line(self.columns))
        self._write(self._line(["" if row.get(c) is None else row[c] for c in self.columns]))
        self.rows_written += 1

    def _write(self, text: str) -> None:
        self._f.write(text)
        self._f.flush()
        self.bytes_written += len(text.encode("utf-8", "surrogateescape"))

    def rewrite(self, rows: list[dict]) -> None:
        """The whole table anew: ``rows`` under the columns they have, in the order they
        first appear; put in place whole (never half a table on disk)."""
        columns: dict[str, None] = {}
        for r in rows:
            columns.update(dict.fromkeys(r))
        self.columns = list(columns)
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="", encoding="utf-8", errors="surrogateescape") as f:
            w = csv.DictWriter(f, fieldnames=self.columns)
            w.writeheader()
            w.writerows(rows)
        if self._f is not None:
            self._f.close()
        os.replace(tmp, self.path)
        self.rewrites += 1
        self.rows_written += len(rows)
        self.bytes_written += self.path.stat().st_size
        self._f = open(self.path, "a", newline="", encoding="utf-8", errors="surrogateescape")

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def run_rows(
    rows: list[dict],
    out: str | Path,
    engine,
    runner,
    spec_d: dict,
    label: str,
    progress=print,
    before: list[dict] = (),
    writer: TableWriter | None = None,
) -> list[dict]:
    """Run every one of ``rows`` ({"run_id", "seed", "inputs"}, optionally "dir": its
    folder under ``out/runs`` and "tags": columns to add) not yet in ``out/runs.csv`` on
    ``engine``. Each row is appended to the table as its run ends (:class:`TableWriter`;
    its files written into ``out/runs/<dir>``: :func:`store_artifacts`); once they have
    all run the table is rewritten once, holding the rows ``before`` (earlier results to
    keep) and then ``rows``, in that order. Returns the rows' results in their order."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = out / TABLE
    columns, on_disk, good_bytes, cut = _scan_table(table)
    done = {r["run_id"]: r for r in on_disk}
    settings = out / SETTINGS
    # what the runs keep on disk, and where, changes no number: not a setting of the table
    spec_s = {k: v for k, v in spec_d.items() if k not in ("record", "bags")}
    if done and settings.exists() and json.loads(settings.read_text()) != spec_s:
        raise ValueError(
            ERR_SETTINGS.format(out=out, old=settings.read_text().strip(), new=json.dumps(spec_s))
        )
    settings.write_text(json.dumps(spec_s))
    todo = [r for r in rows if r["run_id"] not in done]
    results = dict(done)
    ids = {x["run_id"] for x in rows}
    keep = [r for r in before if r["run_id"] not in ids]
    t0, failed = time.monotonic(), 0
    if cut:
        progress(f"{table}: its last row was cut short (a study killed while writing it): dropped")
    progress(
        f"{label}: {len(rows)} runs, {len(rows) - len(todo)} already done, "
        f"{len(todo)} to run on {engine.name}"
    )
    dirs = {r["run_id"]: out / "runs" / run_dir_name(r) for r in todo}
    if not spec_d.get("bags") and getattr(engine, "local", True):
        # the engine's workers share this machine's folders: bags go straight to the runs'
        spec_d = {**spec_d, "bags": os.path.abspath(out / "runs")}
    writer = writer or TableWriter(table)
    writer.open(columns, good_bytes)
    try:
        for k, row in enumerate(engine.map(runner, todo, spec_d, str(out)), start=1):
            row = store_artifacts(row, out, dirs[row["run_id"]])
            results[row["run_id"]] = row
            on_disk.append(row)
            failed += bool(row.get("error"))
            writer.append(row, on_disk)
            left = (time.monotonic() - t0) / k * (len(todo) - k)
            progress(f"  {k}/{len(todo)} done, {failed} failed, about {left:.0f} s left")
        if todo:  # in the study's order, once
            writer.rewrite(keep + [results[r["run_id"]] for r in rows if r["run_id"] in results])
    finally:
        writer.close()
    return [results[r["run_id"]] for r in rows]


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


def _has(row: dict, column: str) -> bool:
    """Whether ``row`` has a value in ``column`` (a row read back from the table has every
    column of the table, empty where its run had no such metric)."""
    return row.get(column) not in (None, "")


def _number(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def summary(rows: list[dict], by: list[str], metrics: list[str]) -> str:
    """A Markdown table: per group of ``by`` columns, runs, failures, the stable runs
    (when the rows have the verdict), and mean / max of each metric column."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(str(r.get(b, "")) for b in by), []).append(r)
    verdict = any(_has(r, "stable") for r in rows)
    head = [*by, "runs", "failed"] + ["stable"] * verdict + [f"{m} mean / max" for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, rs in sorted(groups.items()):
        ok = [r for r in rs if not r.get("error")]
        cells = [*key, str(len(rs)), str(len(rs) - len(ok))]
        if verdict:
            cells.append(str(sum(str(r.get("stable")) == "True" for r in ok)))
        for m in metrics:
            v = np.array([_number(r.get(m)) for r in ok])
            v = v[np.isfinite(v)]
            cells.append(f"{v.mean():.3g} / {v.max():.3g}" if v.size else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def add_engine_options(p, out_default: str | None = "runs/study-<name>", jobs: bool = True) -> None:
    """The options every command built on studies takes (``ric study``, ``ric tune``,
    ``ric sweep``): --engine, --address, --jobs, --out, --transport (--out and --jobs
    left to the caller with ``out_default=None``, ``jobs=False``)."""
    p.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local worker processes (default) or Ray tasks",
    )
    p.add_argument(
        "--address",
        help="with --engine ray: an existing Ray cluster to join "
        "(default: a local Ray on 127.0.0.1, shut down at the end)",
    )
    if jobs:
        p.add_argument("--jobs", type=int, help="runs at a time (default: the number of cores)")
    if out_default:
        p.add_argument("--out", help=f"output folder (default {out_default})")
    p.add_argument(
        "--transport",
        choices=tuple(RUNNERS),
        default="inproc",
        help="inproc: each run in its worker's process, no DDS (default; the "
        "same table as ros, bit for bit, without the start-up and the "
        "transport); ros: each run as two node processes in a private "
        "ROS domain",
    )


def engine_of(args) -> LocalEngine | RayEngine:
    """The engine the options of :func:`add_engine_options` ask for."""
    return RayEngine(args.address, args.jobs) if args.engine == "ray" else LocalEngine(args.jobs)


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


def unhealthy_rows(rows: list[dict]) -> list[dict]:
    """The rows of runs that completed but were not healthy (metrics.md, Health)."""
    return [r for r in rows if not r.get("error") and str(r.get("healthy")) == "False"]


WEIGHTED_EXCURSION = "joint_excursion_deg.<weighted>"  # a column per weighted joint
# a crank run's (the paper's: its weighted joints' excursion, a column per joint), then a
# position / pose run's (a scenario's: its weighted joints' posture error, a column per
# joint: `.*`), then any run's
SUMMARY_METRICS = (
    "crank_tracking_max_deg",
    "crank_tracking_rms_deg",
    WEIGHTED_EXCURSION,
    "position_error_max_mm",
    "position_error_rms_mm",
    "orientation_error_max_deg",
    "posture_error_max_deg.*",
    "torque_ripple_rms_nm",
    "check",
)


def _weighted_excursion(rows: list[dict]) -> list[str]:
    """The excursion columns of the weighted joints of ``rows`` (:func:`weighted_names`)."""
    names = dict.fromkeys(n for r in rows for n in weighted_names(r))
    return [f"joint_excursion_deg.{n}" for n in names]


def summary_metrics(rows: list[dict]) -> list[str]:
    """The columns of :data:`SUMMARY_METRICS` that ``rows`` have values in (``x.*``: every
    such ``x.<name>`` column; :data:`WEIGHTED_EXCURSION`: the weighted joints' excursion,
    of crank runs; the posture error columns, of position / pose runs)."""
    columns = list(dict.fromkeys(c for r in rows for c in r if _has(r, c)))
    crank = [r for r in rows if _has(r, "crank_tracking_max_deg")]
    out = []
    for m in SUMMARY_METRICS:
        if m == WEIGHTED_EXCURSION:
            out += [c for c in _weighted_excursion(crank) if c in columns]
        elif m == "posture_error_max_deg.*":  # a pose run's; a crank run's names joints
            if any(_has(r, "position_error_max_mm") for r in rows):
                out += sorted(c for c in columns if c.startswith(m[:-1]))
        elif m.endswith(".*"):
            out += sorted(c for c in columns if c.startswith(m[:-1]))
        elif m in columns:
            out.append(m)
    return out


def by_scenario(spec: StudySpec, rows: list[dict]) -> dict:
    """{scenario: its rows}, in the order of the spec's scenarios (one, None, without a
    ``scenario`` axis)."""
    if SCENARIO not in spec.grid:
        return {spec.scenario: rows}
    return {
        str(s): [r for r in rows if str(r.get(SCENARIO)) == str(s)] for s in spec.grid[SCENARIO]
    }


def _verdict_kind(rows: list[dict]) -> str:
    """Which verdict a table's ``stable`` is: the margin's (docs/metrics.md) or the
    torque's signals' (a study without ``margin``)."""
    if any(str(r.get("stable_by")) == "margin" for r in rows):
        return "the verdict from the stability margin along each path and the run"
    return "the torque's signals; set margin: K for the verdict from the margin"


def write_summary(spec: StudySpec, rows: list[dict], out: Path) -> Path:
    """``summary.md``: per grid cell, the runs, the failures, how many were stable, and
    mean / max of the metrics its runs have (of :data:`SUMMARY_METRICS`: a crank run's
    tracking and its weighted joints' excursion (the paper's joints 1 and 4), a pose run's
    end-effector and posture errors); a table per scenario of a ``scenario`` axis. Axes
    of one value are stated above the tables, not repeated in every row."""
    fixed = {n: v[0] for n, v in spec.grid.items() if len(v) == 1}
    by = [n for n in spec.grid if n not in fixed and n != SCENARIO]
    text = (
        f"# Study {spec.name}: {len(rows)} runs\n\n"
        f"Per cell of the grid ({', '.join(by) or 'no grid'}), over its repetitions and "
        "random draws; every row is in runs.csv.\n"
    )
    if fixed:
        text += "Every run: " + ", ".join(f"{n} = {v}" for n, v in fixed.items()) + ".\n"
    groups = by_scenario(spec, rows)
    for scenario, rs in groups.items():
        if SCENARIO in spec.grid:
            text += f"\n## Scenario {scenario}: {len(rs)} runs\n"
        text += "\n" + summary(rs, by, summary_metrics(rs))
    if any(_has(r, "stable") for r in rows):
        stable = sum(str(r.get("stable")) == "True" for r in rows)
        text += f"\n{stable} of {len(rows)} runs stable ({_verdict_kind(rows)}).\n"
    if any(_has(r, "healthy") for r in rows):
        healthy = sum(str(r.get("healthy")) == "True" for r in rows)
        text += (
            f"\n{healthy} of {len(rows)} runs healthy (deadlines, rejected inputs, finite "
            "values: each run's metrics.json names what broke).\n"
        )
    if any(_has(r, "control_ok") for r in rows):
        failed = [r for r in rows if str(r.get("control_ok")) == "False"]
        tripped = sum(int(r.get("guard.trips") or 0) > 0 for r in rows)
        text += (
            f"\n{len(failed)} of {len(rows)} runs where the controller failed (not stable, "
            f"task error diverged or the guard tripped; column control_ok); the guard "
            f"tripped in {tripped}.\n"
        )
    path = out / "summary.md"
    path.write_text(text)
    return path


# what a panel pair plots of a crank run and of a position / pose run: (error column, its
# axis label, the columns of the weighted joints' excursion, that axis's label)
FIGURE_KINDS = (
    (
        "crank_tracking_max_deg",
        "crank tracking error, max [deg]",
        (WEIGHTED_EXCURSION,),
        "excursion of the weighted joints, max [deg]",
    ),
    (
        "position_error_max_mm",
        "position error, max [mm]",
        ("posture_error_max_deg.",),
        "weighted joints' posture error, max [deg]",
    ),
)


def _weighted(row: dict, columns: tuple) -> float:
    """The largest of the ``columns`` of ``row`` (one ending in '.': every such column;
    :data:`WEIGHTED_EXCURSION`: the weighted joints' excursion columns)."""
    if WEIGHTED_EXCURSION in columns:
        columns = tuple(c for c in columns if c != WEIGHTED_EXCURSION) + tuple(
            _weighted_excursion([row])
        )
    v = [
        _number(row[c])
        for c in row
        if _has(row, c) and any(c == k or (k.endswith(".") and c.startswith(k)) for k in columns)
    ]
    return max(v) if v else math.nan


def write_figure(spec: StudySpec, rows: list[dict], out: Path) -> Path | None:
    """``study.png``: a panel pair per scenario (one without a ``scenario`` axis): per grid
    cell, the distribution of the tracking error (a crank run's) or of the position error
    (a pose run's) (left), and the trade-off of each run, the weighted joints' excursion
    (posture error) against that error (right), a run the verdict finds not stable as a
    cross; None when the table has no such metrics (a ``--check`` study)."""
    from ..analysis.figures import headless, save

    ok = [r for r in rows if not r.get("error")]
    panels = []
    for scenario, rs in by_scenario(spec, ok).items():
        for kind in FIGURE_KINDS:
            mine = [r for r in rs if _has(r, kind[0])]
            if mine:
                panels.append((scenario, kind, mine))
                break
    if not panels:
        return None
    plt = headless()
    by = [n for n in spec.grid if len(spec.grid[n]) > 1 and n != SCENARIO]
    fig, axes = plt.subplots(len(panels), 2, figsize=(14, 6 * len(panels)), squeeze=False)
    for (scenario, (err, err_label, held, held_label), rs), (left, right) in zip(panels, axes):
        cells: dict[str, list[dict]] = {}
        for r in rs:
            label = ", ".join(f"{n.rsplit('.', 1)[-1]}={r[n]}" for n in by) or "all"
            cells.setdefault(label, []).append(r)
        labels = sorted(cells)
        left.boxplot([[_number(r[err]) for r in cells[k]] for k in labels])
        left.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=7)
        left.set_ylabel(err_label)
        left.set_yscale("log")
        name = f"{spec.name}, {scenario}" if scenario else spec.name
        left.set_title(f"{name}: {err_label.split(',')[0]} per cell ({len(rs)} runs)")
        colours = plt.get_cmap("tab20" if len(labels) > 10 else "tab10").colors
        for k, colour in zip(labels, itertools.cycle(colours)):
            label = k  # on the cell's first marker drawn
            for stable, marker in ((True, "o"), (False, "x")):
                rk = [r for r in cells[k] if (str(r.get("stable")) != "False") == stable]
                if rk:
                    right.plot(
                        [_number(r[err]) for r in rk],
                        [_weighted(r, held) for r in rk],
                        marker,
                        color=colour,
                        alpha=0.6,
                        ms=4,
                        ls="none",
                        label=label,
                    )
                    label = None
        right.set_xscale("log")
        right.set_xlabel(err_label)
        right.set_ylabel(held_label)
        right.set_title("what each run traded (x: not stable)")
        right.legend(fontsize=6)
        for ax in (left, right):
            ax.grid(alpha=0.3, which="both")
    return save(fig, out / "study.png")


if __name__ == "__main__":
    sys.exit(main())
