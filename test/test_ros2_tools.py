"""The nodes through the calls the Jazzy ``ros2`` command-line tools make.

ros2cli is not installed here, so each test makes the same service calls and writes and
reads the same YAML as the tool does. What is relied on, from ros2cli's jazzy branch
(ros2param/verb/dump.py, load.py, describe.py):

- ``ros2 param dump /n``: ListParameters, then ONE GetParameters naming every listed
  name (sorted); each value through ``rclpy.parameter.parameter_value_to_python``;
  dotted names nested into dicts (``insert_dict`` splits at the first '.', recursively);
  printed as ``yaml.dump({node.full_name: {'ros__parameters': {...}}},
  default_flow_style=False)``.
- ``ros2 param load /n FILE``: ``AsyncParameterClient.load_parameter_file(FILE,
  use_wildcard=True)``, i.e. ``parameter_dict_from_yaml_file`` and ONE SetParameters
  request with every value of the file; rclpy's service sets each one on its own (a
  read-only one is refused and the tool prints that it failed; the others are set).
- ``ros2 param describe /n NAME``: DescribeParameters; prints the read-only flag, the
  first floating_point_range or integer_range, and ``additional_constraints``.
"""

import signal
import subprocess
import sys
import time

import pytest
import rclpy
import yaml
from conftest import ROOT
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import (
    Parameter,
    get_parameter_value,
    parameter_dict_from_yaml_file,
    parameter_value_to_python,
)

import ric_msgs_py as contract
from ric_bringup.analysis.run_metrics import run
from ric_bringup.running.orchestrator import node_params, prepare_config
from ric_controller.node import ControllerNode
from ric_controller.node_params import controller_params, shared_params
from ric_sim.node import SimNode
from ric_sim.node_params import SIM_PARAMS

NODES = {contract.CONTROLLER_NODE: ControllerNode, contract.SIM_NODE: SimNode}
SPECS = {
    contract.CONTROLLER_NODE: [*shared_params(), *controller_params(4)],
    contract.SIM_NODE: list(SIM_PARAMS),
}


class Tool:
    """The test's own node, calling a node's parameter services as ``ros2 param`` does,
    and the nodes under test, in-process in the test's private Context."""

    def __init__(self, context) -> None:
        self.context = context
        self.node = rclpy.create_node("ros2cli_stand_in", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.nodes = []

    def start(self, name: str, **kwargs):
        node = NODES[name](context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def stop(self, node) -> None:
        self.nodes.remove(node)
        self.executor.remove_node(node)
        node.destroy_node()

    def call(self, target: str, srv_type, srv: str, request, timeout: float = 10.0):
        client = self.node.create_client(srv_type, f"/{target}/{srv}")
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"no /{target}/{srv}"
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            assert future.done(), f"no answer from /{target}/{srv}"
            return future.result()
        finally:
            self.node.destroy_client(client)

    def dump(self, target: str, timeout: float = 10.0) -> tuple[str, dict]:
        """``ros2 param dump /target``'s output, and {name: value}."""
        names = sorted(
            self.call(
                target, ListParameters, "list_parameters", ListParameters.Request(), timeout
            ).result.names
        )
        response = self.call(
            target, GetParameters, "get_parameters", GetParameters.Request(names=names)
        )
        assert len(response.values) == len(names), (
            f"GetParameters answered {len(response.values)} values for {len(names)} names"
        )
        values = [parameter_value_to_python(v) for v in response.values]
        assert ParameterType.PARAMETER_NOT_SET not in [v.type for v in response.values]
        out = {f"/{target}": {"ros__parameters": {}}}
        for name, value in zip(names, values):
            _insert_dict(out[f"/{target}"]["ros__parameters"], name, value)
        return yaml.dump(out, default_flow_style=False), dict(zip(names, values))

    def describe(self, target: str, names: list[str]) -> dict:
        response = self.call(
            target,
            DescribeParameters,
            "describe_parameters",
            DescribeParameters.Request(names=names),
        )
        return {d.name: d for d in response.descriptors}

    def close(self) -> None:
        for node in list(self.nodes):
            self.stop(node)
        self.executor.shutdown()
        self.node.destroy_node()


def _insert_dict(dictionary: dict, key: str, value) -> None:
    # ros2param's DumpVerb.insert_dict
    split = key.split(".", 1)
    if len(split) > 1:
        dictionary.setdefault(split[0], {})
        _insert_dict(dictionary[split[0]], split[1], value)
    else:
        dictionary[key] = value


@pytest.fixture
def tool(ros_context):
    t = Tool(ros_context)
    yield t
    t.close()


@pytest.mark.parametrize("name", NODES)
def test_dump_holds_every_value_and_loads_back_both_ways(tool, tmp_path, name):
    node = tool.start(name)
    text, values = tool.dump(name)
    # the values the node computed at start are there, as it uses them
    if name == contract.CONTROLLER_NODE:
        assert values["q_d_deg"] == values["initial_joint_angles_deg"]
        assert values["torque_limits"] == node.limits.tolist()
        assert values["crank.centre"] == node.task.centre.tolist()
    else:
        assert values["effort_limits"] == node.world.effort_limits.tolist()
        assert values["crank.centre"] == node.world.crank_centre.tolist()
    assert len(values["crank.centre"]) == 2
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    assert text.startswith(f"/{name}:\n  ros__parameters:\n")
    assert "\n    crank:\n      centre:\n      - " in text  # groups nested, lists in block style
    tool.stop(node)

    # (a) a node started with --ros-args --params-file DUMP has the same live values
    node = tool.start(name, cli_args=["--ros-args", "--params-file", str(path)])
    assert tool.dump(name)[1] == values

    # (b) ros2 param load DUMP after live changes: every writable value back, every
    # read-only one refused by name (it can only be given at start) and unchanged
    changes = (
        [
            Parameter("mode", value="conventional"),
            Parameter("K_e", value=[30.0, 12.0]),
            Parameter("q_d_deg", value=[80.0, 30.0, -110.0, -40.0]),
            Parameter("torque_limits", value=[50.0] * 4),
        ]
        if name == contract.CONTROLLER_NODE
        else [Parameter("fallback", value="hold"), Parameter("watchdog_s", value=0.2)]
    )
    result = tool.call(
        name,
        SetParameters,
        "set_parameters",
        SetParameters.Request(parameters=[p.to_parameter_msg() for p in changes]),
    )
    assert all(r.successful for r in result.results), result
    assert tool.dump(name)[1] != values
    loaded = list(parameter_dict_from_yaml_file(str(path), True).values())
    assert sorted(p.name for p in loaded) == sorted(values)
    result = tool.call(
        name, SetParameters, "set_parameters", SetParameters.Request(parameters=loaded)
    )
    read_only = {s.name for s in SPECS[name] if s.read_only} | {"start_type_description_service"}
    for p, r in zip(loaded, result.results):
        if p.name in read_only:
            assert not r.successful and "read-only" in r.reason, (p.name, r)
        else:
            assert r.successful, (p.name, r.reason)
    assert tool.dump(name)[1] == values
    # ... and the file's writable values in one atomic request are accepted as a whole
    result = tool.call(
        name,
        SetParametersAtomically,
        "set_parameters_atomically",
        SetParametersAtomically.Request(parameters=[p for p in loaded if p.name not in read_only]),
    )
    assert result.result.successful, result.result.reason
    assert tool.dump(name)[1] == values


def test_a_node_process_started_with_a_dump_has_its_values(tool, tmp_path):
    # as a user starts it: python -m ric_controller --ros-args --params-file DUMP
    node = tool.start(
        contract.CONTROLLER_NODE,
        parameter_overrides=[
            Parameter("mode", value="consistent"),
            Parameter("q_d_deg", value=[85.0, 30.0, -110.0, -40.0]),
        ],
    )
    text, values = tool.dump(contract.CONTROLLER_NODE)
    tool.stop(node)
    path = tmp_path / "dump.yaml"
    path.write_text(text)
    log = tmp_path / "ric_controller.log"
    with open(log, "w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "ric_controller", "--ros-args", "--params-file", str(path)],
            cwd=ROOT,
            stdout=f,
            stderr=subprocess.STDOUT,
        )
    try:
        # a generous wait for the process to come up (imports, model), not a speed limit
        assert tool.dump(contract.CONTROLLER_NODE, timeout=60.0)[1] == values
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, log.read_text()


def test_set_takes_numbers_that_yaml_reads_as_text(tool):
    # ros2 param set /ric_controller NAME VALUE types VALUE by its YAML 1.1 text, where
    # 1e-06 and [0.001, 1e-05] are strings; the node reads them as the numbers they are
    tool.start(contract.CONTROLLER_NODE)
    requests = {
        "singularity_damping": "1e-06",
        "M_j_des": "[0.001, 1e-05, 0.0001, 0.001]",
        "K_e": "stiff",
        "gain_blend_tau_s": "[0.1]",
    }
    result = tool.call(
        contract.CONTROLLER_NODE,
        SetParameters,
        "set_parameters",
        SetParameters.Request(
            parameters=[
                ParameterMsg(name=n, value=get_parameter_value(v)) for n, v in requests.items()
            ]
        ),
    )
    ok = {n: r.successful for n, r in zip(requests, result.results)}
    assert ok == {
        "singularity_damping": True,
        "M_j_des": True,
        "K_e": False,
        "gain_blend_tau_s": False,
    }
    values = tool.dump(contract.CONTROLLER_NODE)[1]
    assert values["singularity_damping"] == 1e-06
    assert values["M_j_des"] == [0.001, 1e-05, 0.0001, 0.001]
    assert values["K_e"] == [22.5, 10.0]


def test_describe_shows_the_constraints_of_lists_and_choices(tool):
    tool.start(contract.CONTROLLER_NODE)
    d = tool.describe(
        contract.CONTROLLER_NODE,
        [
            "mode",
            "K_j_des",
            "weight",
            "M_e",
            "q_d_deg",
            "torque_limits",
            "force_filter_tau_s",
            "crank.centre",
        ],
    )
    assert d["mode"].additional_constraints == "one of: conventional, ric, consistent"
    for n in ("K_j_des", "torque_limits"):
        assert d[n].additional_constraints.startswith("4 finite values, each >= 0"), n
    # the law refuses a zero weight or target inertia: their bound is excluded
    assert d["weight"].additional_constraints == "4 finite values, each > 0"
    # one value per task coordinate: the length depends on the task (core.check_params)
    assert d["M_e"].additional_constraints == "finite values, each > 0, [] stands for the default"
    assert "per task: polar [0.00225, 0.1]" in d["M_e"].description
    assert d["q_d_deg"].additional_constraints == "4 finite values, [] stands for the default"
    assert "initial joint angles" in d["q_d_deg"].description
    assert d["crank.centre"].read_only
    assert "initial end-effector position + (radius, 0)" in d["crank.centre"].description
    # rclpy applies floating_point_range to a double only, so arrays carry none
    assert not d["K_j_des"].floating_point_range
    r = d["force_filter_tau_s"].floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, 10.0)

    tool.start(contract.SIM_NODE)
    d = tool.describe(contract.SIM_NODE, ["fallback", "mode", "cpu", "effort_limits"])
    assert d["fallback"].additional_constraints == "one of: zero, hold"
    assert d["mode"].additional_constraints == "one of: lockstep, realtime"
    assert (d["cpu"].integer_range[0].from_value, d["cpu"].integer_range[0].to_value) == (-1, 4095)
    assert d["effort_limits"].read_only
    assert "URDF's effort limits" in d["effort_limits"].description


@pytest.mark.parametrize("name", NODES)
def test_every_list_and_choice_parameter_has_constraints(tool, name):
    tool.start(name)
    specs = [s for s in SPECS[name] if s.choices or s.kind == "float[]"]
    d = tool.describe(name, [s.name for s in specs])
    for s in specs:
        assert d[s.name].additional_constraints, s.name


# Each layout: (params file, node namespace). Parameter names that no node declares, so
# that what rclpy gives the node is exactly the file's.
rp = "ros__parameters"
LAYOUTS = [
    ({"/ric_controller": {rp: {"a": 1.0, "g": {"b": 2}}}}, "/"),
    ({"ric_controller": {rp: {"a": 1.0, "g.b": 2}}}, "/"),
    ({"/**": {rp: {"a": 1.0, "b": 2}}, "/ric_controller": {rp: {"b": 3}}}, "/"),
    ({"/ric_controller": {rp: {"b": 3}}, "/**": {rp: {"a": 1.0, "b": 4}}}, "/"),
    ({"ric_controller": {rp: {"b": 3}}, "/ric_controller": {rp: {"b": 5}}}, "/"),
    ({"/*": {rp: {"a": 1.0}}, "/ric_sim": {rp: {"b": 3}}}, "/"),
    ({"/**/ric_controller": {rp: {"a": 1.0}}, "/*/ric_controller": {rp: {"b": 2}}}, "/"),
    ({"/**/ric_controller": {rp: {"a": 1.0}}, "/*/ric_controller": {rp: {"b": 2}}}, "/ns"),
    ({"ns": {"ric_controller": {rp: {"a": 1.0}}}, "/ric_controller": {rp: {"b": 2}}}, "/ns"),
    ({"/ns/ric_controller": {rp: {"a": 1.0}}, "/*": {rp: {"b": 2}}}, "/ns"),
    ({"/ns/*": {rp: {"a": 1.0}}, "/**": {rp: {"b": 2}}}, "/ns"),
]


@pytest.mark.parametrize("cfg,namespace", LAYOUTS)
def test_params_file_sections_are_matched_as_rclpy_matches_them(
    ros_context, tmp_path, cfg, namespace
):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    node = rclpy.create_node(
        "ric_controller",
        namespace=namespace,
        context=ros_context,
        cli_args=["--ros-args", "--params-file", str(path)],
        automatically_declare_parameters_from_overrides=True,
    )
    try:
        got = {
            p.name: p.value
            for p in node.get_parameters(
                [
                    n
                    for n in node.list_parameters([], 0).names
                    if n not in ("use_sim_time", "start_type_description_service")
                ]
            )
        }
    finally:
        node.destroy_node()
    fqn = node_params(cfg, (namespace.rstrip("/") + "/ric_controller"))
    assert fqn == got
    if namespace == "/":
        assert node_params(cfg, "ric_controller") == got


def test_options_are_written_where_the_node_reads_them(tmp_path):
    cfg = {
        "/ric_controller": {rp: {"mode": "consistent", "trajectory": {"t_f": 3.0}}},
        "/**": {rp: {"friction": 5.0}},
    }
    path = tmp_path / "dump.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = prepare_config(
        path,
        mode="conventional",
        params={"ric_controller": {"trajectory.t_f": 4.0}, "/**": {"rt_priority": 0}},
    )
    assert set(out) == {"/ric_controller", "/**", "ric_sim"}  # no second controller section
    ctl = node_params(out, "ric_controller")
    assert ctl["mode"] == "conventional" and ctl["trajectory.t_f"] == 4.0
    assert ctl["friction"] == 5.0 and ctl["rt_priority"] == 0
    assert node_params(out, "ric_sim")["mode"] == "lockstep"
    assert "rt_priority" not in out["/ric_controller"][rp]


def test_run_with_a_dumped_config_reports_what_the_node_ran(tool, tmp_path):
    tool.start(
        contract.CONTROLLER_NODE,
        parameter_overrides=[
            Parameter("mode", value="consistent"),
            Parameter("K_e", value=[30.0, 12.0]),
        ],
    )
    text, values = tool.dump(contract.CONTROLLER_NODE)
    path = tmp_path / "ric_controller.yaml"
    path.write_text(text)
    m = run(config=path, duration=0.2, out=tmp_path / "run", low_latency=False)
    assert m["mode"] == "consistent"
    assert m["parameters"]["ric_controller"] == values
    assert m["parameters"]["ric_sim"]["mode"] == "lockstep"
    log = (tmp_path / "run" / "ric_controller.log").read_text()
    assert "mode consistent" in log, log


@pytest.mark.parametrize(
    "argv",
    [
        [sys.executable, "-m", "ric_controller", "--help"],
        [sys.executable, "-m", "ric_bringup.cli", "controller", "--help"],
        [
            sys.executable,
            "-m",
            "ric_bringup.cli",
            "sim",
            "-h",
            "--ros-args",
            "-p",
            "rate_hz:=500.0",
        ],
    ],
    ids=["python -m ric_controller", "ric controller", "ric sim"],
)
def test_help_prints_the_parameter_table_and_starts_nothing(ros_context, argv):
    name = contract.SIM_NODE if "sim" in argv else contract.CONTROLLER_NODE
    probe = rclpy.create_node("help_probe", context=ros_context)
    proc = subprocess.Popen(
        argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        seen = set()
        end = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < end and name not in seen:
            seen |= set(probe.get_node_names())
            time.sleep(0.05)
        assert name not in seen, f"--help started {name}"
        out, err = proc.communicate(timeout=5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        probe.destroy_node()
    assert proc.returncode == 0, err
    assert out.startswith("usage: ")
    rows = {line.split()[0]: line for line in out.splitlines() if line and not line.startswith(" ")}
    for spec in SPECS[name]:
        assert spec.name in rows, spec.name
        row = rows[spec.name]
        assert row.split()[-1] == ("no" if spec.read_only else "yes"), row
        assert spec.accepts_text() in row, row
    mode = rows["mode"].split()
    assert mode[1] == "string" and mode[2] == (
        "ric" if name == contract.CONTROLLER_NODE else "lockstep"
    ), mode
    assert "Default, computed at start: the URDF's effort limits." in " ".join(out.split())
