"""A run's configuration, resolved once: every parameter of both nodes as they start with
it (the value a scenario, a params file or the command line gave, else the schema's
default, else the value the node computes at start from the URDF), typed and frozen, and
the arm it runs (:class:`RobotConfig`). ``ric run`` writes it into the run's folder as
``config.yaml`` beside ``params.yaml`` (what the nodes were given, in ROS 2's format);
metrics, plots, the margin and the studies read it back (:func:`run_config_of`) instead of
re-deriving a default from the partial params file.

Where a value comes from: the params file's contents (scenario, ``--config`` layered over
it, the CLI's values written in: :func:`ric_bringup.running.scenarios.prepare_config`); per-joint
values written as maps by joint name (:func:`joint_maps_to_arrays`); the schema's defaults
(the parameter YAML files, through :func:`ric_msgs_py.params.load_schema`); the defaults
computed at start as the nodes compute them (:func:`ric_controller.core.computed_defaults`
and the URDF's controlled joints and effort limits). No node runs here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

import ric_msgs_py as contract
from ric_msgs_py.params import PER_JOINT_PARAMS, ParameterConfigError, joint_map_values

CONFIG_FILE = "config.yaml"
# config.yaml's format: bump when its layout changes
VERSION = 1


def _frozen(value: Any) -> Any:
    """A parameter value as the frozen configuration holds it: arrays as tuples, numbers
    as Python's (not numpy's)."""
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        items = value.tolist() if hasattr(value, "tolist") else value
        if not isinstance(items, list):  # a numpy scalar
            return items
        return tuple(v if isinstance(v, str) else float(v) for v in items)
    return value


def _plain(value: Any) -> Any:
    """A frozen value as YAML and the consumers' dicts take it (arrays as lists)."""
    return list(value) if isinstance(value, tuple) else value


@dataclass(frozen=True)
class NodeConfig:
    """One node's parameters as it starts: ``values`` {dotted name: value} holds every
    parameter of its schema (arrays as tuples) and any other the params file gives it
    (``use_sim_time``); ``given``: the names the params file set (the rest are the
    schema's defaults or computed at start)."""

    node: str
    values: Mapping[str, Any]
    given: frozenset[str]

    def __getitem__(self, name: str) -> Any:
        try:
            return self.values[name]
        except KeyError:
            raise KeyError(f"{self.node} has no parameter {name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.values

    def as_dict(self) -> dict:
        """{name: value} with arrays as lists: a copy the caller may change."""
        return {k: _plain(v) for k, v in self.values.items()}


@dataclass(frozen=True)
class RobotConfig:
    """The arm a run drives.

    Attributes:
        urdf_path: the ``urdf_path`` parameter as given ('' is the default robot).
        robot: the robot folder of ``config/robots/`` it names, '' for a URDF given by path.
        ee_link: the end-effector frame.
        joints: the controlled joints, in the order of every per-joint array.
        initial_joint_angles_deg: (m,) the initial posture [deg], in ``joints``' order.
        friction: viscous friction of every controlled joint [Nms/rad].
    """

    urdf_path: str
    robot: str
    ee_link: str
    joints: tuple[str, ...]
    initial_joint_angles_deg: tuple[float, ...]
    friction: float

    @property
    def m(self) -> int:
        """The number of controlled joints."""
        return len(self.joints)


@dataclass(frozen=True)
class RunConfig:
    """A run's resolved configuration: the arm and both nodes' parameters."""

    robot: RobotConfig
    controller: NodeConfig
    sim: NodeConfig

    def node(self, name: str) -> NodeConfig:
        """The configuration of the node ``name`` (``ric_controller``, ``ric_sim``)."""
        nodes = {contract.CONTROLLER_NODE: self.controller, contract.SIM_NODE: self.sim}
        if name not in nodes:
            raise KeyError(f"no node {name!r} in a run's configuration ({', '.join(nodes)})")
        return nodes[name]

    def given_to(self, name: str, values: Mapping[str, Any]) -> RunConfig:
        """This configuration with ``values`` {name: value} given to the node ``name`` as
        its params file would give them (a run's own ``stop_at_s``); a parameter whose
        default is computed from another is not recomputed."""
        n = self.node(name)
        # in the order resolve() gives: the names given (file order, these last), the rest
        new = [k for k in values if k not in n.given]
        order = [k for k in n.values if k in n.given] + new
        order += [k for k in n.values if k not in order]
        merged = {k: values[k] if k in values else n.values[k] for k in order}
        node = _node_config(n.node, merged, n.given | set(values))
        if name == contract.CONTROLLER_NODE:
            return RunConfig(self.robot, node, self.sim)
        return RunConfig(self.robot, self.controller, node)

    def params(self) -> dict[str, dict]:
        """{node: {name: value}}: both nodes' values as plain dicts (copies)."""
        return {
            contract.CONTROLLER_NODE: self.controller.as_dict(),
            contract.SIM_NODE: self.sim.as_dict(),
        }

    def to_data(self) -> dict:
        """The configuration as config.yaml holds it (plain YAML types)."""
        robot = {
            "urdf_path": self.robot.urdf_path,
            "robot": self.robot.robot,
            "ee_link": self.robot.ee_link,
            "joints": list(self.robot.joints),
            "initial_joint_angles_deg": list(self.robot.initial_joint_angles_deg),
            "friction": self.robot.friction,
        }
        return {
            "version": VERSION,
            "robot": robot,
            "nodes": {
                n.node: {"given": sorted(n.given), "values": n.as_dict()}
                for n in (self.controller, self.sim)
            },
        }

    @classmethod
    def from_data(cls, data: dict) -> RunConfig:
        """The configuration :meth:`to_data` wrote; ValueError for another file."""
        if not isinstance(data, dict) or data.get("version") != VERSION:
            raise ValueError(
                f"not a run configuration of version {VERSION} "
                f"(got version {data.get('version') if isinstance(data, dict) else None!r})"
            )
        try:
            r = data["robot"]
            robot = RobotConfig(
                urdf_path=str(r["urdf_path"]),
                robot=str(r["robot"]),
                ee_link=str(r["ee_link"]),
                joints=tuple(str(j) for j in r["joints"]),
                initial_joint_angles_deg=tuple(float(v) for v in r["initial_joint_angles_deg"]),
                friction=float(r["friction"]),
            )
            nodes = {
                name: _node_config(name, n["values"], n["given"])
                for name, n in data["nodes"].items()
            }
            return cls(robot, nodes[contract.CONTROLLER_NODE], nodes[contract.SIM_NODE])
        except (KeyError, TypeError) as exc:
            raise ValueError(f"a run configuration without {exc}") from None

    def write(self, folder: str | Path) -> Path:
        """Write ``folder``/config.yaml; its path."""
        path = Path(folder) / CONFIG_FILE
        head = (
            "# The run's configuration as both nodes started with it: every parameter, "
            "given or default\n# (ric_bringup.running.run_config; params.yaml is what the "
            "nodes were given).\n"
        )
        path.write_text(head + yaml.safe_dump(self.to_data(), sort_keys=False))
        return path


def _node_config(node: str, values: Mapping[str, Any], given) -> NodeConfig:
    return NodeConfig(
        node, MappingProxyType({k: _frozen(v) for k, v in values.items()}), frozenset(given)
    )


def read(folder: str | Path) -> RunConfig:
    """The configuration ``folder``/config.yaml holds (OSError without it, ValueError for
    another file)."""
    path = Path(folder) / CONFIG_FILE
    try:
        return RunConfig.from_data(yaml.safe_load(path.read_text()))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


_KINDS = {float: float, int: int, str: str, bool: bool}


def declared_values(cfg: dict, node: str, specs) -> dict:
    """{name: value} that ``node`` declares from the params file ``cfg``: the file's value
    or the spec's default, with the types rclpy accepts (an integer for a double is
    refused, as the node refuses it) and the spec's checks; a bad one raises
    :class:`ParameterConfigError` naming it. Names the node does not declare are ignored,
    as rclpy ignores them."""
    from ..config import node_params

    given = node_params(cfg, node)
    values = {}
    for spec in specs:
        if spec.required and given.get(spec.name) in (None, [], ""):
            raise ParameterConfigError(spec.name, spec.required)  # as the node refuses it
        if spec.name not in given:
            value = (
                list(map(float, spec.default))
                if spec.kind == "float[]"
                else list(spec.default)
                if spec.kind == "str[]"
                else spec.default
            )
        else:
            value = given[spec.name]
            if spec.kind in ("float[]", "str[]"):  # names (controlled_joints) or numbers
                item = float if spec.kind == "float[]" else str
                ok = isinstance(value, list) and all(type(v) is item for v in value)
            else:
                ok = type(value) is _KINDS[spec.kind]
            if not ok:
                raise ParameterConfigError(spec.name, f"wrong type ({value!r})")
        reason = spec.check(value)
        if reason:
            raise ParameterConfigError(spec.name, reason)
        values[spec.name] = value
    return values


def resolve(cfg: dict) -> RunConfig:
    """The configuration both nodes start with from the params file ``cfg`` (its contents,
    as ``ric run`` writes it: scenario, params files and CLI values in): each parameter's
    value as the node declares it, its default computed at start as the node computes it
    (the simulator's crank centre through the controller's model: pybullet's forward
    kinematics, which the simulator uses, agrees with it to 1e-8 m in the paper's
    scenario; test_run_config.py holds every shipped scenario to 1e-6 m).
    Raises :class:`ric_msgs_py.params.ParameterConfigError` naming a value a node would
    refuse, ValueError (:class:`ric_bringup.errors.RunError`) for a bad per-joint map."""
    from ric_controller.core import check_params, computed_defaults, crank_centre
    from ric_controller.node_params import arm_params, model_from_params, shared_values
    from ric_msgs_py.robot import SHARED_PARAMS
    from ric_sim.environment import load_environment
    from ric_sim.node_params import sim_values

    cfg = joint_maps_to_arrays(cfg)  # (prepare_config did; a params file given as it is)
    ctl_node, sim_node = contract.CONTROLLER_NODE, contract.SIM_NODE
    # each node's shared values with the defaults of its arm's robot folder, as it takes them
    shared = shared_values(lambda specs: declared_values(cfg, ctl_node, specs))
    model = model_from_params(shared)
    joints = list(model.joint_names)
    specs = {s.name: s for s in arm_params(shared, model)}
    ctl = declared_values(cfg, ctl_node, specs.values())
    ctl.update(shared)
    for name, value in computed_defaults(model, ctl).items():
        ctl[name] = ctl[name] or [float(v) for v in value]
    for name in ("command_joints", "controlled_joints"):
        ctl[name] = ctl[name] or list(joints)
    errors = check_params(specs, ctl)
    if errors:
        raise ParameterConfigError(*errors[0])

    sim = sim_values(lambda specs: declared_values(cfg, sim_node, specs))
    try:
        crank = load_environment(sim["environment"]).kind == "crank"
    except ValueError as exc:
        raise ParameterConfigError("environment", str(exc)) from None
    sim_shared = {s.name: sim[s.name] for s in SHARED_PARAMS}
    sim_model = model if sim_shared == {k: shared[k] for k in sim_shared} else None
    if sim_model is None:  # the sim's section names another arm than the controller's
        sim_model = model_from_params({**sim_shared, "gravity_compensation": True})
    for name, value in (
        ("crank.centre", crank_centre(sim_model, sim) if crank else []),
        ("controlled_joints", sim_model.joint_names),
        ("effort_limits", sim_model.effort_limits),
        ("command_joints", sim_model.joint_names),
    ):
        sim[name] = sim[name] or [v if isinstance(v, str) else float(v) for v in value]

    return from_values(cfg, ctl, sim)


def from_values(cfg: dict, ctl: dict, sim: dict) -> RunConfig:
    """The configuration of the params file ``cfg`` whose nodes declared the values
    ``ctl`` and ``sim`` ({name: value}, computed defaults filled in: as
    :func:`ric_bringup.running.inproc.build` sets the nodes up, or :func:`resolve`)."""
    from ric_controller.node_params import robot_of

    from ..config import node_params

    ctl_node, sim_node = contract.CONTROLLER_NODE, contract.SIM_NODE
    given = {node: node_params(cfg, node) for node in (ctl_node, sim_node)}
    url = ctl["urdf_path"]
    robot = RobotConfig(
        urdf_path=url,
        robot=robot_of(url),
        ee_link=ctl["ee_link"],
        joints=tuple(ctl["controlled_joints"]),
        initial_joint_angles_deg=tuple(float(v) for v in ctl["initial_joint_angles_deg"]),
        friction=float(ctl["friction"]),
    )
    # what the file gives a node beyond its schema (use_sim_time) is kept too
    return RunConfig(
        robot,
        _node_config(ctl_node, {**given[ctl_node], **ctl}, given[ctl_node]),
        _node_config(sim_node, {**given[sim_node], **sim}, given[sim_node]),
    )


def write_resolved(cfg: dict, folder: str | Path) -> RunConfig | None:
    """Resolve ``cfg`` (:func:`resolve`) and write it into ``folder`` as config.yaml; None
    (and no file) where a node would refuse the file: the node says why, as it starts."""
    from ric_msgs_py.params import ParameterConfigError

    try:
        config = resolve(cfg)
    except (ParameterConfigError, ValueError):
        return None
    config.write(folder)
    return config


def run_config_of(folder: str | Path | None, params: dict | None) -> RunConfig:
    """A recorded run's configuration: its folder's config.yaml where there is one, else
    resolved from the params file ``params`` it ran with (a recording from before
    config.yaml, or one ``ros2 bag record`` made, with a params file given)."""
    if folder is not None and (Path(folder) / CONFIG_FILE).is_file():
        return read(folder)
    return resolve(params or {})


# Per-joint parameters, which a scenario or params file may write as maps by joint name.
PER_JOINT = PER_JOINT_PARAMS


def flatten_params(params: dict, prefix: str = "", out: dict | None = None) -> dict:
    """A section's parameters by dotted name, as :func:`ric_bringup.config._flatten`
    gives them, but a per-joint map (:data:`PER_JOINT`) kept whole as one value: layering
    a params file over another replaces the map (or the array) as a whole."""
    out = {} if out is None else out
    for k, v in params.items():
        if isinstance(v, dict) and f"{prefix}{k}" not in PER_JOINT:
            flatten_params(v, f"{prefix}{k}.", out)
        else:
            out[f"{prefix}{k}"] = v
    return out


def joint_maps_to_arrays(cfg: dict) -> dict:
    """The params file ``cfg`` with every per-joint value (:data:`PER_JOINT`) written as a
    map by joint name (``weight: {joint1: 50.0, joint2: 1.0, ...}``) made the positional
    array the nodes' parameters carry, in the order of the controlled joints of the arm
    the file names (its ``urdf_path`` and ``controlled_joints``, as the controller reads
    them). A positional list stays as it is. A copy where a map was found, else ``cfg``.
    Raises :class:`ric_bringup.errors.RunError` naming the parameter and the joint for a
    map that names a joint the arm does not control, or misses one."""
    import copy

    from ..config import PARAMS_KEY
    from ..errors import RunError

    found: list[tuple[dict, str]] = []

    def walk(d: dict, under_params: bool, prefix: str) -> None:
        for k, v in d.items():
            if not isinstance(v, dict):
                continue
            if not under_params:
                walk(v, str(k).startswith(PARAMS_KEY), "")
            elif f"{prefix}{k}" in PER_JOINT:
                found.append((d, k))
            else:
                walk(v, True, f"{prefix}{k}.")

    out = copy.deepcopy(cfg)
    walk(out, False, "")
    if not found:
        return cfg
    joints = _controlled_joints(out, [(d, k) for d, k in found])
    for d, k in found:
        try:
            d[k] = joint_map_values(k, d[k], joints)
        except ParameterConfigError as exc:
            raise RunError(str(exc)) from None
    return out


def _controlled_joints(cfg: dict, maps: list[tuple[dict, str]]) -> list[str]:
    """The controlled joints of the arm ``cfg`` names (the controller's view), with the
    per-joint maps ``maps`` taken out for the look-up (a map under ``controlled_joints``'s
    section would otherwise read as parameters ``weight.joint1``, ...)."""
    from ric_msgs_py import robot

    from ..config import node_params
    from ..errors import RunError

    saved = [(d, k, d.pop(k)) for d, k in maps]
    try:
        p = node_params(cfg, contract.CONTROLLER_NODE)
    finally:
        for d, k, v in saved:
            d[k] = v
    from ric_msgs_py.robot import SHARED_PARAMS

    shared = {s.name: p.get(s.name, s.default) for s in SHARED_PARAMS}
    try:
        return list(robot.arm_joints(shared))
    except (ValueError, OSError) as exc:
        raise RunError(f"per-joint maps need the arm's joints: {exc}") from None
