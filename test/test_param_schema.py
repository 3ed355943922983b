"""The parameter schema as data (ric_controller/parameters.yaml, ric_sim/parameters.yaml,
ric_msgs_py/shared_parameters.yaml): a node declares exactly the schema's parameters, and
``ros2 param list/describe/get`` answer what it says; a bad schema is refused naming the
entry; the rules of computed defaults give what the arm's joint count asks for.

(Before the Python tables were deleted, the specs loaded from the YAML were compared with
them field by field, values and their types, for m = 1..8 controlled joints, the
simulator's own and the shared ones: no difference.)"""

from __future__ import annotations

import pytest
import rclpy
import yaml
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python

import ric_msgs_py as contract
from ric_controller import core
from ric_controller.node import ControllerNode
from ric_controller.node_params import CHOICES, controller_params, shared_params
from ric_msgs_py.params import ParameterConfigError, SchemaError, check_choices, load_schema
from ric_sim.node import SimNode
from ric_sim.node_params import SIM_PARAMS

# rclpy's own parameters, declared by every node, not the project's
RCLPY_OWN = {"use_sim_time", "start_type_description_service"}


def _call(executor, client_node, target: str, srv_type, srv: str, request):
    client = client_node.create_client(srv_type, f"/{target}/{srv}")
    try:
        assert client.wait_for_service(timeout_sec=10.0), f"no /{target}/{srv}"
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), f"no answer from /{target}/{srv}"
        return future.result()
    finally:
        client_node.destroy_client(client)


def _served(context, cls, name: str):
    """What a ``ros2 param`` client is told of node ``cls``: {name: (descriptor, value)}."""
    node = cls(context=context)
    tool = rclpy.create_node("schema_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(tool)
    try:
        names = list(
            _call(
                executor, tool, name, ListParameters, "list_parameters", ListParameters.Request()
            ).result.names
        )
        d = _call(
            executor,
            tool,
            name,
            DescribeParameters,
            "describe_parameters",
            DescribeParameters.Request(names=names),
        ).descriptors
        v = _call(
            executor,
            tool,
            name,
            GetParameters,
            "get_parameters",
            GetParameters.Request(names=names),
        ).values
        return {n: (dd, parameter_value_to_python(vv)) for n, dd, vv in zip(names, d, v)}
    finally:
        executor.shutdown()
        tool.destroy_node()
        node.destroy_node()


def _same_descriptor(got, spec) -> bool:
    want = spec.descriptor()
    return (
        got.description == want.description
        and got.type == want.type
        and got.read_only == want.read_only
        and got.additional_constraints == want.additional_constraints
        and list(got.floating_point_range) == list(want.floating_point_range)
        and list(got.integer_range) == list(want.integer_range)
    )


@pytest.mark.parametrize(
    "cls,name,specs",
    [
        (ControllerNode, contract.CONTROLLER_NODE, [*shared_params(), *controller_params(4)]),
        (SimNode, contract.SIM_NODE, list(SIM_PARAMS)),
    ],
    ids=["ric_controller", "ric_sim"],
)
def test_a_node_serves_exactly_the_schema(ros_context, cls, name, specs):
    served = _served(ros_context, cls, name)
    by_name = {s.name: s for s in specs}
    assert set(served) - RCLPY_OWN == set(by_name), (
        "declared but not in the schema, or not declared"
    )
    for n, spec in by_name.items():
        descriptor, value = served[n]
        assert _same_descriptor(descriptor, spec), n
        if spec.computed:  # the node's own value, filled in at start: never empty
            assert value, n
        elif spec.kind == "float[]":
            assert list(value) == spec.default, n
        else:
            assert value == spec.default and type(value) is type(spec.default), n


def test_per_joint_sizes_follow_the_joint_count_and_defaults_the_robot_folder():
    from ric_msgs_py.robot_folders import load_robot

    for m in (1, 2, 4, 7):
        specs = {s.name: s for s in controller_params(m)}
        for name in ("M_j_des", "B_j_des", "K_j_des", "weight", "q_d_deg", "torque_limits"):
            assert specs[name].length == m, (name, m)
        # no arm named: the default robot's (planar4, the paper's arm) where it has m joints
        want = [50.0, 1.0, 1.0, 50.0] if m == 4 else [1.0] * m
        assert specs["weight"].default == want
    paper = {s.name: s.default for s in controller_params(4)}
    assert paper["K_j_des"] == [1000.0, 100.0, 100.0, 1000.0]  # the paper's numbers
    assert paper["M_j_des"] == [0.001, 0.0001, 0.0001, 0.001]
    assert paper["B_j_des"] == [2.0, 0.2, 0.2, 2.0]
    # a robot folder's per-joint defaults, by its joints' names, in the order given
    iiwa = load_robot("iiwa")
    joints = tuple(reversed(iiwa.posture_deg))
    specs = {s.name: s.default for s in controller_params(7, "iiwa", joints)}
    for name in ("M_j_des", "B_j_des", "K_j_des", "weight"):
        assert specs[name] == [iiwa.joints[j][name] for j in joints], name
    # a robot without them (or a URDF of no folder): the schema's uniform values
    five = [f"joint{i}" for i in range(1, 6)]
    for robot in ("arm5_desk", ""):
        specs = {s.name: s.default for s in controller_params(5, robot, tuple(five))}
        assert specs["weight"] == [1.0] * 5 and specs["K_j_des"] == [100.0] * 5
    for name in ("M_e", "B_e", "K_e"):
        spec = {s.name: s for s in controller_params(4)}[name]
        assert spec.default == [] and spec.allow_empty
        for task, gains in core.TASK_GAINS.items():
            listed = ", ".join(f"{v:g}" for v in gains[name])
            assert f"{task} [{listed}]" in spec.computed


def test_the_schemas_choices_are_the_codes():
    specs = {s.name: s for s in controller_params()}
    for name, values in CHOICES.items():
        assert specs[name].choices == tuple(values)
    wrong = {"mode": ("ric", "conventional")}
    with pytest.raises(SchemaError, match="'mode': choices"):
        check_choices(controller_params(), wrong, "x.yaml")


ENTRY = {"type": "double", "default": 1.0, "description": "A length [m]."}


@pytest.mark.parametrize(
    "entry,why",
    [
        ({**ENTRY, "type": "float"}, "type must be one of"),
        ({k: v for k, v in ENTRY.items() if k != "description"}, "needs a description"),
        ({**ENTRY, "computed_at_start": "x"}, "exactly one of default"),
        ({**ENTRY, "defualt": 2.0}, "unknown keys"),
        ({**ENTRY, "default": "one"}, "'one' is not a double"),
        ({**ENTRY, "validation": {"element_bounds": {"lower": 0.0}}}, "a scalar bounds"),
        ({**ENTRY, "validation": {"bounds": {"lower": 0.0, "exclusive": True}}}, "bound keys"),
        ({**ENTRY, "default_rule": "nope", "default": None}, "exactly one of"),
        (
            {**ENTRY, "validation": {"bounds": {"lower": 0.0, "lower_exclusive": True}}},
            "a scalar's range is inclusive",
        ),
        (
            {"type": "double_array", "default_rule": "nope", "description": "d"},
            "unknown default_rule 'nope'",
        ),
        (
            {
                "type": "double_array",
                "default": [1.0],
                "description": "d",
                "validation": {"size": "per_joint"},
            },
            "needs the number of controlled joints",
        ),
    ],
)
def test_a_bad_entry_is_refused_naming_it(tmp_path, entry, why):
    path = tmp_path / "parameters.yaml"
    path.write_text(yaml.safe_dump({"a.length": entry}))
    with pytest.raises(SchemaError, match=why) as exc:
        load_schema(path)
    assert "'a.length'" in str(exc.value)


def test_a_schema_entry_becomes_its_spec(tmp_path):
    path = tmp_path / "parameters.yaml"
    path.write_text(
        "gain:\n  type: double_array\n  description: >-\n    A gain,\n    diagonal.\n"
        "  default: [1, 2]\n  read_only: true\n"
        "  validation: {size: per_joint,\n"
        "    element_bounds: {lower: 0, upper: 5, lower_exclusive: true}}\n"
        "rate:\n  type: int\n  default: 3\n  description: A rate.\n"
        "  validation: {bounds: {lower: 1, upper: 9}}\n"
    )
    gain, rate = load_schema(path, m=2)
    assert gain.default == [1.0, 2.0] and all(type(v) is float for v in gain.default)
    assert gain.description == "A gain, diagonal."
    assert (gain.length, gain.low, gain.high, gain.low_exclusive) == (2, 0.0, 5.0, True)
    assert gain.read_only and gain.kind == "float[]"
    assert (rate.kind, rate.default, rate.low, rate.high) == (int, 3, 1, 9)
    assert gain.check([0.0, 1.0]) and gain.check([1.0, 6.0]) and not gain.check([0.5, 5.0])


def _node_from_file(domain_id, tmp_path, cls, section: dict):
    """``cls`` started as ``--ros-args --params-file F`` starts it, F holding ``section``
    for every node; returns (node or None, the ParameterConfigError or None)."""
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": section}}))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id, args=["--ros-args", "--params-file", str(path)])
    try:
        node = cls(context=ctx)
        values = {n: node.get_parameter(n).value for n in section}
        node.destroy_node()
        return values, None
    except ParameterConfigError as exc:
        return None, exc
    finally:
        ctx.try_shutdown()


def test_a_params_file_at_an_excluded_bound_is_refused_naming_it(domain_id, tmp_path):
    _, err = _node_from_file(
        domain_id, tmp_path, ControllerNode, {"weight": [50.0, 1.0, 0.0, 50.0]}
    )
    assert err is not None and err.name == "weight" and "> 0" in err.reason
    _, err = _node_from_file(domain_id, tmp_path, SimNode, {"effort_limits": [0.0] * 4})
    assert err is not None and err.name == "effort_limits" and "> 0" in err.reason


def test_empty_computed_defaults_in_a_params_file_get_the_nodes_values(domain_id, tmp_path):
    given = {"K_e": [], "torque_limits": [], "q_d_deg": [], "crank.centre": []}
    values, err = _node_from_file(domain_id, tmp_path, ControllerNode, given)
    assert err is None
    assert list(values["K_e"]) == core.TASK_GAINS["polar"]["K_e"]
    assert list(values["q_d_deg"]) == [90.0, 30.0, -110.0, -40.0]
    assert len(values["torque_limits"]) == 4 and len(values["crank.centre"]) == 2


def test_a_default_a_caller_changes_is_its_own():
    weight = next(s for s in controller_params(4) if s.name == "weight")
    weight.default[0] = -1.0
    assert next(s for s in controller_params(4) if s.name == "weight").default[0] == 50.0


def test_a_per_joint_map_in_a_params_file_is_the_array_in_the_arms_order(domain_id, tmp_path):
    # given to the node itself (ros2 run ... --params-file): not left at its default
    weight = {"joint4": 30.0, "joint2": 1.0, "joint1": 40.0, "joint3": 2.0}
    values, err = _node_from_file(domain_id, tmp_path, ControllerNode, {"weight": weight})
    assert err is None and list(values["weight"]) == [40.0, 1.0, 2.0, 30.0]
    limits = {f"joint{i}": 50.0 + i for i in (3, 1, 4, 2)}
    values, err = _node_from_file(domain_id, tmp_path, SimNode, {"effort_limits": limits})
    assert err is None and list(values["effort_limits"]) == [51.0, 52.0, 53.0, 54.0]


def test_a_per_joint_map_naming_a_joint_the_arm_lacks_is_refused(domain_id, tmp_path):
    bad = {"joint1": 1.0, "joint2": 1.0, "joint3": 1.0, "joint9": 1.0}
    _, err = _node_from_file(domain_id, tmp_path, ControllerNode, {"weight": bad})
    assert err is not None and err.name == "weight" and "joint9" in err.reason
    short = {"joint1": 80.0, "joint2": 30.0, "joint4": -40.0}
    _, err = _node_from_file(
        domain_id, tmp_path, ControllerNode, {"initial_joint_angles_deg": short}
    )
    assert err is not None and err.name == "initial_joint_angles_deg"
    assert "no value for joint3" in err.reason
