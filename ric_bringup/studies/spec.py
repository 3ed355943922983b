"""A study's spec (``ric study SPEC.yaml``: :mod:`.study`) and its checks, the grid
expanded into rows, and a row's inputs made the nodes' parameters (``node.param``,
``node.param[i]`` elements, ``factor``: the weighted joints' impedance scaled); shared
by ``ric tune`` and ``ric sweep``."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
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
    above the smallest weight in ``base`` (the controller's resolved parameters,
    :func:`base_params`: ``weight`` and ``M_j_des``, one per controlled joint): the paper's
    joints 1 and 4, a scenario's null-space joint; every joint when every weight is the
    same (as metrics' posture error takes them)."""
    w = [float(x) for x in base["weight"]]
    held = tuple(i for i, x in enumerate(w) if x > min(w)) if w else ()
    return held or tuple(range(len(w) or len(base["M_j_des"])))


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
