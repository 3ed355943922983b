"""ROS 2 params files as the nodes read them: loading, finding a node's section the way rcl
matches them (``/name``, ``name``, ``/**``, namespaces, wildcards), reading a node's
parameters, and writing a run's values where the node will see them."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from .errors import RunError


def load_config(path: Path) -> dict:
    with open(path) as f:
        data = yaml.safe_load(f)
    if not isinstance(data, dict):
        raise RunError(f"{path}: not a ROS 2 params file (expected a mapping of node names)")
    return data


PARAMS_KEY = "ros__parameters"


def _sections(cfg: dict) -> list[tuple[str, dict]]:
    """(node name, parameters) of every section of a params file, in the order rcl reads
    them: the node names above ``ros__parameters`` joined by '/' (``ns: {name: {...}}`` is
    ``ns/name``), one entry per distinct name at its first place."""
    found: dict[str, dict] = {}

    def walk(prefix: str, d: dict) -> None:
        for k, v in d.items():
            if str(k).startswith(PARAMS_KEY):
                found.setdefault(prefix, {}).update(v if isinstance(v, dict) else {})
            elif isinstance(v, dict):
                walk(f"{prefix}/{k}" if prefix else str(k), v)

    walk("", cfg)
    return list(found.items())


def _fqn(node: str) -> str:
    return node if node.startswith("/") else "/" + node


def section_matches(section: str, node: str) -> bool:
    """Whether the params-file section ``section`` applies to the node ``node`` (its fully
    qualified name, or its name in the root namespace), as rclpy decides: a leading '/' is
    added, then '/*' stands for one name token and '/**' for any number of them
    (``/**``, ``/*/ric_controller``, ``/ns/ric_controller``, ``ric_controller`` ...)."""
    # rclpy's own rewrite, unescaped as there (a valid name has no other special character)
    pattern = _fqn(section).replace("/*", "(/[A-Za-z0-9_]+)")
    try:
        return re.fullmatch(pattern, _fqn(node)) is not None
    except re.error:  # not a node name; rcl refuses such a file
        return False


def _flatten(d: dict, prefix: str = "", out: dict | None = None) -> dict:
    out = {} if out is None else out
    for k, v in d.items():
        if isinstance(v, dict):
            _flatten(v, f"{prefix}{k}.", out)
        else:
            out[f"{prefix}{k}"] = v
    return out


def node_params(cfg: dict, node: str) -> dict:
    """The parameters (flattened, dotted names) that ``node`` gets from the params file
    ``cfg``: every section that matches it (:func:`section_matches`), a later one over an
    earlier one, as rclpy merges them."""
    out: dict = {}
    for section, params in _sections(cfg):
        if section_matches(section, node):
            _flatten(params, "", out)
    return out


def _pop(d: dict, name: str) -> None:
    """Remove ``name`` from a section's parameters, however it is written there (dotted
    key, nested groups, or a mix)."""
    d.pop(name, None)
    for k in list(d):
        if isinstance(d[k], dict) and name.startswith(f"{k}."):
            _pop(d[k], name[len(k) + 1 :])
            if not d[k]:
                del d[k]


def _set(cfg: dict, node: str, name: str, value) -> None:
    """Set ``name`` for ``node`` in the params file ``cfg`` where the node reads it: in the
    last top-level section that names the node itself (``node`` or ``/node``), else in a
    new ``node`` section. ``node`` may be a wildcard section (``/**``): that section is
    written. Raises :class:`RunError` if a later section matching the node sets the same
    parameter (the node would take that one)."""
    if "*" in node:
        key = node
    else:
        own = [k for k in cfg if isinstance(k, str) and "*" not in k and _fqn(k) == _fqn(node)]
        key = own[-1] if own else node
    section = cfg.get(key)
    if not isinstance(section, dict):
        section = cfg[key] = {}
    d = section.get(PARAMS_KEY)
    if not isinstance(d, dict):
        d = section[PARAMS_KEY] = {}
    _pop(d, name)
    *groups, leaf = name.split(".")
    for g in groups:
        d = d.setdefault(g, {})
    d[leaf] = value
    if "*" not in node and node_params(cfg, node).get(name, value) != value:
        later = [s for s, p in _sections(cfg) if section_matches(s, node) and name in _flatten(p)][
            -1
        ]
        raise RunError(
            f"cannot set {name} for {node}: the params file's section "
            f"{later!r}, after {key!r}, sets it too and the node would take that"
        )


def check_namespace(namespace: str | None) -> str:
    """``namespace`` as a node takes it ("" for none, else "/a" or "/a/b"); RunError for a
    name ROS would refuse."""
    name = (namespace or "").strip("/")
    if name and not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*", name):
        raise RunError(
            f"namespace {namespace!r}: letters, digits and '_' in names "
            "separated by '/', each starting with a letter or '_'"
        )
    return f"/{name}" if name else ""


def in_namespace(cfg: dict, namespace: str) -> dict:
    """The params file for the nodes in ``namespace``: every section that names a node
    (``ric_sim``, ``/ric_sim``, ``ns: {ric_sim: ...}``) moved under it; wildcard sections
    (``/**``) stay, they match there too."""
    if not namespace:
        return cfg
    return {k if "*" in str(k) else f"{namespace}/{str(k).lstrip('/')}": v for k, v in cfg.items()}


def namespace_args(namespace: str) -> list[str]:
    """ROS arguments that put a node in ``namespace``: every topic of the contract is
    relative and moves with it; /clock is absolute in rclpy's time source, so it is
    remapped to the simulator's namespaced clock."""
    if not namespace:
        return []
    return ["-r", f"__ns:={namespace}", "-r", f"/clock:={namespace}/clock"]
