"""The bounds the schema documents are the ones the code accepts: at every documented bound of
a controller or simulator parameter, the value is refused where the schema says the bound is
excluded and accepted where it says it is included, by the spec (what ``ros2 param set``
and a params file meet) and by the code behind it (the law's and the core's checks, the
world), each asked on its own."""

from __future__ import annotations

import pytest

from ric_controller.core import ControllerCore, check_params, computed_defaults
from ric_controller.node_params import controller_params, model_from_params, shared_params
from ric_msgs_py.params import ParameterConfigError
from ric_sim.node_params import SIM_PARAMS, world_from_params

SHARED = {s.name: (list(s.default) if s.kind == "float[]" else s.default) for s in shared_params()}
MODEL = model_from_params(SHARED)
SPECS = {s.name: s for s in controller_params(MODEL.m)}


def _controller_defaults() -> dict:
    p = {s.name: (list(s.default) if s.kind == "float[]" else s.default) for s in SPECS.values()}
    p.update(SHARED)
    for name, value in computed_defaults(MODEL, p).items():
        p[name] = p[name] or [float(v) for v in value]
    return p


BASE = _controller_defaults()


def _bounds(specs, base):
    """(name, which end, value at it, excluded) of every documented bound of ``specs``; an
    array's every element at the bound, as many as ``base`` holds."""
    out = []
    for s in specs:
        for which, b in (("low", s.low), ("high", s.high)):
            if b is None:
                continue
            value = [float(b)] * len(base[s.name]) if s.kind == "float[]" else b
            out.append((s.name, which, value, which == "low" and s.low_exclusive))
    return out


def _controller_refusal(name: str, value) -> str | None:
    """Why the controller's own code (check_params without the spec's own check, then the
    core built from the values) refuses ``name`` = ``value``, or None."""
    p = {**BASE, name: value}
    others = {n: s for n, s in SPECS.items() if n != name}
    errors = check_params(others, p)
    if errors:
        return str(errors)
    try:
        ControllerCore(MODEL, p)
    except ValueError as exc:
        return str(exc)
    return None


def test_the_defaults_are_accepted():
    assert check_params(SPECS, BASE) == []


@pytest.mark.parametrize("name,which,value,excluded", _bounds(SPECS.values(), BASE))
def test_the_controller_accepts_exactly_its_documented_bounds(name, which, value, excluded):
    spec = SPECS[name]
    by_spec = spec.check(value)
    by_code = _controller_refusal(name, value)
    if excluded:
        assert by_spec and by_code, (by_spec, by_code)
        # just inside: accepted by both
        inside = [v + 1e-9 for v in value] if isinstance(value, list) else value + 1e-9
        assert spec.check(inside) is None and _controller_refusal(name, inside) is None
    else:
        assert by_spec is None and by_code is None, (by_spec, by_code)


def test_the_law_refuses_exactly_the_excluded_bounds():
    """The bounds the law's own checks exclude (law.validate_gains: M_e and weight > 0)
    are the ones the schema marks excluded, and no other."""
    excluded = {n for n, _, _, ex in _bounds(SPECS.values(), BASE) if ex}
    assert excluded == {"M_e", "weight"}


SIM = {s.name: s for s in SIM_PARAMS}
SIM_BASE = {s.name: (list(s.default) if s.kind == "float[]" else s.default) for s in SIM_PARAMS}
SIM_BASE["effort_limits"] = [100.0] * MODEL.m
# Bounds whose acceptance depends on another parameter, as their descriptions say:
# rate_hz x substeps at least 100; a posture noise needs a perturbation seed.
CONDITIONAL = {
    ("rate_hz", "low"): {"substeps": 10},
    ("perturb.initial_posture_std_deg", "high"): {"perturb.seed": 1},
}


def _world_refusal(p: dict) -> str | None:
    try:
        world = world_from_params(p)
    except ParameterConfigError as exc:
        return str(exc)
    world.close()
    return None


@pytest.mark.parametrize("name,which,value,excluded", _bounds(SIM_PARAMS, SIM_BASE))
def test_the_simulator_accepts_exactly_its_documented_bounds(name, which, value, excluded):
    p = {**SIM_BASE, **CONDITIONAL.get((name, which), {}), name: value}
    by_spec = SIM[name].check(value)
    by_world = _world_refusal(p)
    if excluded:
        assert by_spec and by_world, (by_spec, by_world)
        inside = [v + 1e-9 for v in value]
        assert SIM[name].check(inside) is None
        assert _world_refusal({**p, name: inside}) is None
    else:
        assert by_spec is None and by_world is None, (by_spec, by_world)


def test_the_conditions_the_descriptions_name_hold():
    assert "rate_hz" in _world_refusal({**SIM_BASE, "rate_hz": 10.0, "substeps": 1})
    assert "perturb.initial_posture_std_deg" in _world_refusal(
        {**SIM_BASE, "perturb.initial_posture_std_deg": 30.0}
    )
    assert "rate_hz x substeps at least 100" in SIM["rate_hz"].description


def test_the_documented_text_says_the_bound():
    assert SPECS["weight"].constraints().startswith(f"{MODEL.m} finite values, each > 0")
    assert SPECS["M_e"].constraints() == "finite values, each > 0, [] stands for the default"
    assert SPECS["K_e"].constraints() == "finite values, each >= 0, [] stands for the default"
    assert SIM["effort_limits"].constraints().startswith("finite values, each > 0")
    assert SPECS["tool.com"].constraints() == "3 finite values, each in [-10, 10]"
    assert "must be >" in SPECS["weight"].check([1.0, 0.0, 1.0, 1.0])
    assert "<= 10" in SPECS["tool.com"].check([0.0, 0.0, 10.5])
