"""The tiers of test/tiers.py are true: every listed file exists, and the guard stops a
unit test that starts a process or a ROS context, and a node test that starts a process."""

import subprocess
import sys
from pathlib import Path

import pytest
from tiers import NODE, SERIAL, UNIT, WrongTier, guard, is_serial, tier_of

HERE = Path(__file__).parent


def test_every_listed_file_exists_and_is_in_one_tier():
    assert not UNIT & NODE
    missing = sorted(f for f in UNIT | NODE if not (HERE / f).is_file())
    assert not missing, f"test/tiers.py lists files that do not exist: {missing}"
    assert tier_of("test_tiers.py") == "unit" and tier_of("test_e2e.py") == "system"


def test_every_serial_entry_names_a_test_file_and_matches_by_file_or_name():
    missing = sorted(s for s in SERIAL if not (HERE / s.split("::")[0]).is_file())
    assert not missing, f"test/tiers.py lists serial tests of files that do not exist: {missing}"
    assert is_serial("test/test_faults.py::test_killed_controller_lets_the_simulator_brake_it")
    assert not is_serial("test/test_faults.py::test_two_runs_in_parallel_do_not_see_each_other")
    assert is_serial("test/test_run_health.py::test_normal_lockstep_run_is_healthy_and_exits_0")
    assert is_serial("test/test_faults.py::test_hung_controller_in_realtime_lets_it_brake")
    assert not is_serial("test_faults_other.py::test_x")  # a file of another name


def test_a_unit_test_that_starts_a_process_or_a_ros_context_fails_naming_the_tier(monkeypatch):
    guard("unit", monkeypatch)
    with pytest.raises(WrongTier, match="unit-tier test started a process"):
        subprocess.run([sys.executable, "-c", "pass"])
    import rclpy

    with pytest.raises(WrongTier, match="unit-tier test created an rclpy Context"):
        rclpy.Context().init()


def test_a_node_test_may_use_a_context_but_starts_no_process(monkeypatch):
    monkeypatch.undo()  # this file's own unit guard off: the node guard alone
    guard("node", monkeypatch)
    with pytest.raises(WrongTier, match="node-tier test started a process"):
        subprocess.Popen([sys.executable, "-c", "pass"])
