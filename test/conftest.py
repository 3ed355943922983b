"""Test fixtures. Importing this module puts the whole test session on a private,
machine-local ROS 2 domain before any test touches rclpy."""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ric_bringup.running.rosenv import reserve_domain, ros_environment  # noqa: E402

_RESERVATION = reserve_domain()
os.environ.update(ros_environment(_RESERVATION.domain_id))

CONFIG = ROOT / "config"
PLANAR_URDF = CONFIG / "robots" / "planar4.urdf"


def pytest_collection_modifyitems(config, items):
    """Each test carries its file's tier as a marker (``-m unit``, ``-m "not system"``), and
    ``serial`` when it must run alone (test/tiers.py: ``make test`` runs those after the rest)."""
    from tiers import is_serial, tier_of

    for item in items:
        item.add_marker(getattr(pytest.mark, tier_of(item.path.name)))
        if is_serial(item.nodeid):
            item.add_marker(pytest.mark.serial)


@pytest.fixture(autouse=True)
def _tier_guard(request, monkeypatch):
    """A unit test uses no ROS context and no process, a node test no process."""
    from tiers import guard, tier_of

    guard(tier_of(request.node.path.name), monkeypatch)


@pytest.fixture(scope="session", autouse=True)
def _clean_shared_memory():
    """Fast DDS files that processes killed by the tests left in /dev/shm are removed (after
    a failure: :func:`_no_fastdds_file_left_by_a_run` has made the test fail first). Not by
    a worker of a parallel session, whose sweep could meet the files the other workers are
    making (``make test``'s serial part sweeps after them)."""
    yield
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    from ric_bringup.running.shm import remove_stale_fastdds_files

    remove_stale_fastdds_files()


@pytest.fixture(scope="session", autouse=True)
def _no_fastdds_file_left_by_a_run():
    """Every run (a :class:`ric_bringup.running.orchestrator.System`) leaves no Fast DDS file in
    /dev/shm: the files its node processes and this process used while it ran (taken once
    the nodes are up and again before they are stopped, so a node killed meanwhile counts)
    must not be stale once it has ended. Only this run's files: other test sessions may be
    running on the machine."""
    from procs import fastdds_files_of, left_behind

    from ric_bringup.running.orchestrator import System

    enter, exit_ = System.__enter__, System.__exit__

    def used(system):
        pids = [p.pid for p in system.procs.procs.values()] + [os.getpid()]
        system._shm_files = getattr(system, "_shm_files", set()) | fastdds_files_of(pids)

    def entered(self):
        out = enter(self)
        used(self)
        return out

    def exited(self, *exc):
        if hasattr(self, "procs"):
            used(self)
        exit_(self, *exc)
        left = left_behind(getattr(self, "_shm_files", ()))
        # not while another error propagates (a failed start calls __exit__ in an except)
        if left and exc[0] is None and sys.exc_info()[0] is None:
            raise AssertionError(f"the run left Fast DDS files in /dev/shm: {left}")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(System, "__enter__", entered)
        mp.setattr(System, "__exit__", exited)
        yield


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


@pytest.fixture
def harnesses(ros_context):
    """``make(cls, **params)``: ``cls(ros_context, **params)`` (a harness of
    :mod:`node_harness` or :mod:`sim_harness`), closed after the test."""
    made = []

    def make(cls, **params):
        made.append(cls(ros_context, **params))
        return made[-1]

    yield make
    for h in made:
        h.close()


@pytest.fixture
def controller(harnesses):
    """``make(**params)``: a :class:`node_harness.Harness` (the planar arm's controller)."""
    from node_harness import Harness

    return functools.partial(harnesses, Harness)


@pytest.fixture
def sim(harnesses):
    """``make(**params)``: a :class:`sim_harness.SimHarness`."""
    from sim_harness import SimHarness

    return functools.partial(harnesses, SimHarness)
