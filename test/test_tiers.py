"""The tiers of test/tiers.py are true: every listed file exists, and the guard stops a
unit test that starts a process or a ROS context, and a node test that starts a process."""

import subprocess
import sys
from pathlib import Path

import pytest
from tiers import NODE, UNIT, WrongTier, guard, tier_of

HERE = Path(__file__).parent


def test_every_listed_file_exists_and_is_in_one_tier():
    assert not UNIT & NODE
    missing = sorted(f for f in UNIT | NODE if not (HERE / f).is_file())
    assert not missing, f"test/tiers.py lists files that do not exist: {missing}"
    assert tier_of("test_tiers.py") == "unit" and tier_of("test_e2e.py") == "system"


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
