"""A private, machine-local ROS 2 environment for every process this project starts.

DDS discovery is limited to this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and
each run takes a ROS_DOMAIN_ID of its own, reserved with a lock file so that parallel
runs on one machine never share a domain. Fast DDS reads the project's profile
(config/dds/fastdds_profile.xml): reliable writers send a heartbeat every 50 ms.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

from ric_msgs_py.dds import use_project_profile

# Domain ids whose DDS ports stay below Linux's ephemeral range (ids 0-101 are safe);
# the low ids are left to the user's own systems.
DOMAIN_IDS = range(30, 101)
LOCK_DIR = Path(tempfile.gettempdir()) / "ric-ros-domains"

ERR_NO_DOMAIN = (
    "no free ROS domain id in {first}-{last}: every one is reserved by a running ric process "
    "(lock files in {dir})"
)


class DomainReservation:
    """A ROS_DOMAIN_ID reserved for this process until :meth:`release` (or exit)."""

    def __init__(self, domain_id: int, handle) -> None:
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None


def reserve_domain(preferred: int | None = None) -> DomainReservation:
    """Reserve a domain id: ``preferred`` if given (not locked against others), else the
    first free one of :data:`DOMAIN_IDS` starting from a pid-dependent offset."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    if preferred is not None:
        return DomainReservation(int(preferred), None)
    ids = list(DOMAIN_IDS)
    start = os.getpid() % len(ids)
    for k in range(len(ids)):
        did = ids[(start + k) % len(ids)]
        handle = open(LOCK_DIR / f"{did}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainReservation(did, handle)
    raise RuntimeError(ERR_NO_DOMAIN.format(first=ids[0], last=ids[-1], dir=LOCK_DIR))


def ros_environment(domain_id: int, base: dict | None = None) -> dict:
    """A copy of ``base`` (default: os.environ) set up for a private local ROS 2 domain."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # a reliable writer's heartbeat every 50 ms, so a missed sample is repaired at once
    use_project_profile(env)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env
