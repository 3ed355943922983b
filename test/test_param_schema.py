"""The parameter schema as data (ric_controller/parameters.yaml, ric_sim/parameters.yaml,
ric_msgs_py/shared_parameters.yaml): the specs loaded from it are the nodes' specs."""

import dataclasses
from pathlib import Path

import pytest

import ric_msgs_py
from ric_controller import node_params as cp
from ric_msgs_py import robot
from ric_msgs_py.params import load_schema
from ric_sim import node_params as sp


def _differences(old, new) -> list:
    """Every (parameter, field, old, new) where the specs differ, values and their types."""
    old, new = list(old), list(new)
    out: list = []
    if [s.name for s in old] != [s.name for s in new]:
        out.append(("names", [s.name for s in old], [s.name for s in new]))
    for a, b in zip(old, new):
        for f in dataclasses.fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            types = [type(v) for v in x] if isinstance(x, list) else type(x)
            got = [type(v) for v in y] if isinstance(y, list) else type(y)
            if x != y or types != got:
                out.append((a.name, f.name, x, y))
        if a.descriptor() != b.descriptor():
            out.append((a.name, "descriptor", a.descriptor(), b.descriptor()))
    return out


@pytest.mark.parametrize("m", range(1, 9))
def test_the_controller_schema_loads_the_python_specs(m):
    assert _differences(cp.controller_params(m), cp.schema_params(m)) == []


def test_the_sim_and_shared_schemas_load_the_python_specs():
    own = [s for s in sp.SIM_PARAMS if s not in robot.SHARED_PARAMS]
    sim = load_schema(Path(sp.__file__).with_name("parameters.yaml"))
    shared = load_schema(Path(ric_msgs_py.__file__).with_name("shared_parameters.yaml"))
    assert _differences(own, sim) == []
    assert _differences(robot.SHARED_PARAMS, shared) == []
