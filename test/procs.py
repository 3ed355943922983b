"""Helpers for tests that start real processes."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

RIC = str(Path(sys.executable).parent / "ric")


def children(pid: int) -> dict[int, str]:
    """Direct child processes of ``pid``: {pid: command line}."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def wait_for(predicate, timeout: float, interval: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    return predicate()


def ros_env() -> dict:
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)  # ric picks a free private one itself
    return env
