"""Scenarios: ROS 2 params files in ``config/scenarios/`` that name the arm, the task, the
environment, the trajectory or targets and the gains (``ric run --scenario NAME|PATH``).

A scenario is a standard params file: the nodes' sections (``/**``, ``ric_sim``,
``ric_controller``) and, optionally, a ``ric_run`` section the orchestrator reads (the
nodes ignore a section that names no node of theirs): the run's duration and a target pose
sent to the controller during the run. Its first comment line is its one-line description
(``ric scenarios``).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

from ric_msgs_py.params import ParamSpec

from ..config import _flatten, _sections, _set, load_config
from ..errors import RunError
from ..paths import DEFAULT_CONFIG, SCENARIO_DIR

DEFAULT_SCENARIO = "paper"
RUN_SECTION = "ric_run"
HEALTH_PREFIX = "health."  # ric_run.health.<limit>: a health limit of the run

# What the orchestrator reads from a scenario's ric_run section.
RUN_PARAMS = (
    ParamSpec(
        "duration_s",
        0.0,
        "Simulated seconds of the run; 0: the trajectory's "
        "start_s + t_f + 1 s (ric run --duration wins).",
        0.0,
        1e6,
    ),
    ParamSpec(
        "target_pose.at_s",
        -1.0,
        "Simulation time at which the run sends "
        "target_pose.position / .orientation to /ric_controller/target_pose; "
        "negative: no target.",
        -1.0,
        1e6,
    ),
    ParamSpec(
        "target_pose.position", [0.0, 0.0, 0.0], "The target's position, world [m].", length=3
    ),
    ParamSpec(
        "target_pose.orientation",
        [0.0, 0.0, 0.0, 1.0],
        "The target's orientation, a unit quaternion (x, y, z, w), world frame.",
        length=4,
    ),
)


def scenario_names() -> list[str]:
    """The scenarios shipped in ``config/scenarios/``, sorted (``paper`` first)."""
    names = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
    return sorted(names, key=lambda n: n != DEFAULT_SCENARIO)


def scenario_path(scenario: str | Path) -> Path:
    """The params file of ``scenario``: a name of ``config/scenarios/`` (``iiwa_circle``)
    or the path of a file; RunError naming the known scenarios otherwise."""
    path = Path(scenario)
    if path.suffix in (".yaml", ".yml") or path.is_file():
        if not path.is_file():
            raise RunError(f"scenario {str(scenario)!r}: no such file")
        return path
    named = SCENARIO_DIR / f"{scenario}.yaml"
    if not named.is_file():
        raise RunError(
            f"no scenario {str(scenario)!r}; scenarios: "
            f"{', '.join(scenario_names())} (or the path of a params file)"
        )
    return named


def description(path: Path) -> str:
    """The first comment line of a scenario file, without its '#'."""
    for line in Path(path).read_text().splitlines():
        if line.strip().startswith("#"):
            return line.strip().lstrip("#").strip()
    return ""


def list_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every shipped scenario."""
    return [(n, description(SCENARIO_DIR / f"{n}.yaml")) for n in scenario_names()]


def layer(base: dict, overlay: dict) -> dict:
    """``overlay`` (a params file) written over ``base``: every value of each of its
    sections set in ``base`` where that section's nodes read it, so the overlay's values
    win, as a second ``--params-file`` does in ROS 2. A copy; RunError when a later
    section of ``base`` would still win over one (:func:`config._set`)."""
    from .run_config import flatten_params

    out = copy.deepcopy(base)
    for section, params in _sections(overlay):
        for name, value in flatten_params(params).items():
            _set(out, section, name, copy.deepcopy(value))
    return out


def load_run_config(config: str | Path | None = None, scenario: str | Path | None = None) -> dict:
    """The params file of a run: the scenario's (default: the paper's
    ``config/crank_task.yaml``), with ``config`` layered over it when both are given
    (:func:`layer`: the config's values win); ``config`` alone is the whole file, as
    before scenarios."""
    if scenario is None:
        return load_config(Path(config or DEFAULT_CONFIG))
    cfg = load_config(scenario_path(scenario))
    return layer(cfg, load_config(Path(config))) if config else cfg


def run_params(cfg: dict) -> dict:
    """The ``ric_run`` section's values (defaults for those it does not set), and under
    ``"health"`` its ``health.<limit>`` values ({limit: value}: the run's health limits in
    place of the simulation mode's defaults; the orchestrator refuses an unknown limit);
    RunError naming a parameter it does not know or a bad value."""
    given: dict = {}
    for section, params in _sections(cfg):  # its own section only: /** is the nodes'
        if section.lstrip("/") == RUN_SECTION:
            _flatten(params, "", given)
    specs = {s.name: s for s in RUN_PARAMS}
    health = {k: given.pop(k) for k in list(given) if k.startswith(HEALTH_PREFIX)}
    unknown = sorted(set(given) - set(specs))
    if unknown:
        raise RunError(
            f"{RUN_SECTION}: unknown parameter(s) {', '.join(unknown)}; known: "
            f"{', '.join(specs)}, {HEALTH_PREFIX}<limit>"
        )
    out: dict = {"health": {}}
    for name, value in health.items():
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not (ok and math.isfinite(value) and value >= 0):
            raise RunError(f"{RUN_SECTION}.{name}: {value!r} is no finite number >= 0")
        out["health"][name[len(HEALTH_PREFIX) :]] = float(value)
    for name, spec in specs.items():
        value = given.get(name, spec.default)
        reason = spec.check(value)
        if reason:
            raise RunError(f"{RUN_SECTION}.{name}: {reason}")
        out[name] = value
    return out


def prepare_config(
    config: str | Path | None = None,
    mode: str | None = None,
    lockstep: bool = True,
    params: dict | None = None,
    scenario: str | Path | None = None,
) -> dict:
    """The params-file contents of a run: ``config`` (or the ``scenario``, with ``config``
    layered over it: :func:`load_run_config`) with mode, simulation mode and
    ``params`` ({node: {dotted name: value}}) written in, and every per-joint value
    written as a map by joint name made the array the nodes take
    (:func:`ric_bringup.running.run_config.joint_maps_to_arrays`; RunError for a map that names a
    joint the arm does not control, or misses one)."""
    if scenario is None:
        cfg = copy.deepcopy(load_config(Path(config or DEFAULT_CONFIG)))
    else:
        cfg = load_run_config(config, scenario)
    if mode is not None:
        _set(cfg, "ric_controller", "mode", mode)
    _set(cfg, "ric_sim", "mode", "lockstep" if lockstep else "realtime")
    _set(cfg, "ric_sim", "wait_for_start", True)
    for node, values in (params or {}).items():
        for name, value in values.items():
            _set(cfg, node, name, copy.deepcopy(value))  # no YAML aliases: rcl refuses them
    from .run_config import joint_maps_to_arrays

    # the nodes take per-joint arrays: a map by joint name becomes one, in the arm's order
    return joint_maps_to_arrays(cfg)


def target_send_s(target: dict) -> float:
    """When a run sends the scenario's ``ric_run`` target pose (``target`` as
    :func:`run_params` gives it) [s of simulation]: at the start, stamped at its
    ``target_pose.at_s``, so that the controller holds it and starts its move exactly
    at the state of that stamp (:meth:`ControllerCore.target_pose
    <ric_controller.core.ControllerCore.target_pose>`); for a time beyond half the
    controller's lead limit, that much before it. inf: no target."""
    at = target["target_pose.at_s"]
    if at < 0:
        return math.inf
    from ric_controller.core import TARGET_MAX_LEAD_NS

    return max(0.0, at - TARGET_MAX_LEAD_NS * 1e-9 / 2)
