"""Test fixtures. Importing this module puts the whole test session on a private,
machine-local ROS 2 domain before any test touches rclpy."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ric_bringup.rosenv import reserve_domain, ros_environment  # noqa: E402

_RESERVATION = reserve_domain()
os.environ.update(ros_environment(_RESERVATION.domain_id))

CONFIG = ROOT / "config"
PLANAR_URDF = CONFIG / "robots" / "planar4.urdf"


@pytest.fixture(scope="session", autouse=True)
def _clean_shared_memory():
    """Fast DDS files that processes killed by the tests left in /dev/shm are removed."""
    yield
    from ric_bringup.shm import remove_stale_fastdds_files

    remove_stale_fastdds_files()


@pytest.fixture(scope="session")
def domain_id() -> int:
    return _RESERVATION.domain_id


@pytest.fixture
def ros_context(domain_id):
    """A private rclpy Context on the session's domain, shut down after the test."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    yield ctx
    ctx.try_shutdown()
