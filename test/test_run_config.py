"""A run's configuration, resolved once (ric_bringup.running.run_config): a params file that sets
nothing is the schema's defaults; a params file's value wins over the scenario's, the
command line's over both; the resolved values are those the nodes set themselves up with
(ric_bringup.running.inproc.build, the nodes' own start-up); config.yaml round-trips; per-joint
values written as maps by joint name become the arrays the nodes take, and a map that names
a joint the arm lacks, or misses one, is refused naming it. The consumers of a run's
config.yaml: test_run_config_consumers.py."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import ric_msgs_py as contract
from ric_bringup.config import load_config
from ric_bringup.errors import RunError
from ric_bringup.running import run_config
from ric_bringup.running.inproc import build
from ric_bringup.running.run_config import RunConfig, joint_maps_to_arrays, resolve
from ric_bringup.running.scenarios import prepare_config, scenario_names, scenario_path
from ric_controller.core import TASK_GAINS
from ric_controller.model import RobotModel
from ric_controller.node_params import controller_params
from ric_msgs_py import robot
from ric_msgs_py.robot import SHARED_PARAMS
from ric_sim.node_params import SIM_OWN_PARAMS

PLANAR = ["joint1", "joint2", "joint3", "joint4"]


def _file(tmp_path, name: str, data: dict):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_params_file_that_sets_nothing_is_the_schemas_defaults():
    config = resolve({})
    ctl, sim = config.controller, config.sim
    assert config.robot.robot == "planar4" and config.robot.joints == tuple(PLANAR)
    assert ctl.given == frozenset() and sim.given == frozenset()
    for spec in (*SHARED_PARAMS, *controller_params(4)):
        if spec.computed:
            continue
        want = tuple(spec.default) if isinstance(spec.default, list) else spec.default
        assert ctl[spec.name] == want, spec.name
    for spec in (*SHARED_PARAMS, *SIM_OWN_PARAMS):
        if not spec.computed:
            want = tuple(spec.default) if isinstance(spec.default, list) else spec.default
            assert sim[spec.name] == want, spec.name
    # the defaults the nodes compute at start: from the URDF and the initial posture
    text = robot.urdf_text("")
    model = RobotModel(text, "ee", friction=0.0)
    assert ctl["controlled_joints"] == ctl["command_joints"] == tuple(PLANAR)
    assert ctl["q_d_deg"] == ctl["initial_joint_angles_deg"]
    assert ctl["torque_limits"] == sim["effort_limits"] == tuple(model.effort_limits)
    task = ctl["task"]
    assert {n: list(ctl[n]) for n in ("M_e", "B_e", "K_e")} == TASK_GAINS[task]
    p0 = model.evaluate(np.radians(ctl["initial_joint_angles_deg"]), np.zeros(4)).p
    assert ctl["crank.centre"] == pytest.approx([p0[0] + ctl["crank.radius"], p0[1]], abs=1e-12)


def test_an_unknown_name_is_a_clear_error():
    with pytest.raises(KeyError, match="ric_controller has no parameter 'K_x'"):
        resolve({}).controller["K_x"]


def test_a_params_file_wins_over_the_scenario_and_the_command_line_over_both(tmp_path):
    over = _file(
        tmp_path,
        "over",
        {
            "ric_controller": {"ros__parameters": {"K_e": [30.0, 12.0], "B_e": [0.5, 2.5]}},
            "/**": {"ros__parameters": {"friction": 9.0}},
        },
    )
    cli = {"ric_controller": {"K_e": [40.0, 11.0]}}
    config = resolve(prepare_config(over, "consistent", True, cli, "paper"))
    ctl = config.controller
    assert ctl["K_e"] == (40.0, 11.0)  # the command line's
    assert ctl["B_e"] == (0.5, 2.5)  # the params file's, over the scenario's
    assert ctl["M_e"] == (0.00225, 0.1)  # the scenario's
    assert ctl["mode"] == "consistent"  # --mode
    assert config.robot.friction == config.sim["friction"] == 9.0
    assert {"K_e", "B_e", "M_e", "mode"} <= ctl.given
    assert "singularity_damping" in ctl.given and "guard.reaction" not in ctl.given


@pytest.mark.parametrize("scenario", scenario_names())
def test_the_resolved_values_are_those_the_nodes_start_with(scenario):
    cfg = prepare_config(scenario=scenario)
    config = resolve(cfg)
    sim, sim_p, ctl, ctl_p = build(cfg)
    try:
        for got, want in ((config.controller, ctl_p), (config.sim, sim_p)):
            for name, value in want.items():
                if hasattr(value, "tolist"):
                    value = value.tolist()
                if isinstance(value, list):
                    # the simulator's crank centre is pybullet's, the resolved one Pinocchio's
                    tol = 1e-6 if name == "crank.centre" else 0.0
                    assert got[name] == pytest.approx(tuple(value), abs=tol), name
                else:
                    assert got[name] == value, name
    finally:
        sim.world.close()
    assert config.robot.joints == tuple(ctl_p["controlled_joints"])


def test_the_written_configuration_round_trips(tmp_path):
    config = resolve(prepare_config(scenario="iiwa_wall"))
    path = config.write(tmp_path)
    assert path.name == run_config.CONFIG_FILE
    back = run_config.read(tmp_path)
    assert back == config
    assert RunConfig.from_data(back.to_data()) == config
    with pytest.raises(ValueError, match="version"):
        RunConfig.from_data({"version": 0})


def _weights(values: dict) -> dict:
    return {"ric_controller": {"ros__parameters": {"weight": values}}}


def test_per_joint_maps_become_the_arrays_in_the_arms_order(tmp_path):
    # written in another order than the URDF's: the array follows the arm's joints
    over = _file(
        tmp_path,
        "maps",
        {
            "/**": {
                "ros__parameters": {
                    "initial_joint_angles_deg": {
                        "joint4": -40.0,
                        "joint2": 30.0,
                        "joint1": 85.0,
                        "joint3": -110.0,
                    }
                }
            },
            "ric_controller": {
                "ros__parameters": {
                    "weight": {"joint3": 2.0, "joint1": 40.0, "joint4": 30.0, "joint2": 1.0},
                    "K_j_des": [900.0, 100.0, 100.0, 900.0],  # a list still works
                }
            },
        },
    )
    cfg = prepare_config(over, scenario="paper")
    ctl = resolve(cfg).controller
    assert ctl["weight"] == (40.0, 1.0, 2.0, 30.0)
    assert ctl["initial_joint_angles_deg"] == (85.0, 30.0, -110.0, -40.0)
    assert ctl["K_j_des"] == (900.0, 100.0, 100.0, 900.0)
    # the params file the nodes get carries arrays
    from ric_bringup.config import node_params

    assert node_params(cfg, contract.CONTROLLER_NODE)["weight"] == [40.0, 1.0, 2.0, 30.0]
    # a map layered over the scenario's list replaced it (above); a list over a map too
    listed = _file(tmp_path, "list", _weights([5.0, 1.0, 1.0, 5.0]))
    assert resolve(prepare_config(listed, scenario=over)).controller["weight"] == (
        5.0,
        1.0,
        1.0,
        5.0,
    )


def test_a_map_on_a_seven_joint_arm_follows_its_joint_names():
    cfg = load_config(scenario_path("iiwa_circle"))
    names = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    cfg["ric_controller"]["ros__parameters"]["weight"] = {
        n: (50.0 if n.endswith("_3") else 1.0) for n in reversed(names)
    }
    out = joint_maps_to_arrays(cfg)
    assert out["ric_controller"]["ros__parameters"]["weight"] == [1, 1, 50, 1, 1, 1, 1]
    assert isinstance(cfg["ric_controller"]["ros__parameters"]["weight"], dict)  # a copy


def test_a_map_that_names_a_joint_the_arm_lacks_is_refused_naming_it(tmp_path):
    bad = _file(
        tmp_path, "bad", _weights({"joint1": 1.0, "joint2": 1.0, "joint3": 1.0, "joint9": 1.0})
    )
    with pytest.raises(RunError, match=r"'weight'.*names joint9, no controlled joint"):
        prepare_config(bad, scenario="paper")


def test_a_map_that_misses_a_joint_is_refused_naming_it(tmp_path):
    short = _file(tmp_path, "short", _weights({"joint1": 1.0, "joint2": 1.0, "joint4": 1.0}))
    with pytest.raises(RunError, match=r"'weight'.*no value for joint3"):
        prepare_config(short, scenario="paper")
    # a params file given as it is (not through prepare_config) too
    with pytest.raises(RunError, match="no value for joint3, joint4"):
        resolve(load_config(_file(tmp_path, "s2", _weights({"joint1": 1.0, "joint2": 1.0}))))
