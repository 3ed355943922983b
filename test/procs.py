"""Helpers for tests that start real processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

RIC = str(Path(sys.executable).parent / "ric")


def start_ric_run(*args: str, output=subprocess.PIPE) -> subprocess.Popen:
    """`ric run` with ``args`` as a user starts it (it picks a free private domain
    itself); its stdout and stderr to ``output`` (text)."""
    return subprocess.Popen(
        [RIC, "run", *args], env=ros_env(), stdout=output, stderr=output, text=True
    )


def kill_the_controller(p: subprocess.Popen, kids: dict[int, str]) -> tuple[str, str, set[str]]:
    """SIGKILL the controller among ``kids`` (:func:`node_children` of the `ric run`
    ``p``, started with ``output=PIPE``): ``p``'s (stdout, stderr) once it has ended
    (30 s at most), and the Fast DDS files the controller used just before (its own and
    those it shared with its peers)."""
    ctl = next(pid for pid, cmd in kids.items() if "ric_controller" in cmd)
    used = fastdds_files_of([ctl])
    os.kill(ctl, signal.SIGKILL)
    out, err = p.communicate(timeout=30)
    return out, err, used


def node_children(pid: int, timeout: float = 30.0) -> dict[int, str] | None:
    """The two node processes (simulator and controller) of the ``ric run`` with ``pid``,
    once both have started their own program (a child caught between fork and exec still
    shows its parent's command line): {pid: command line}, or None after ``timeout``. (The
    run's state publisher, a third child, is not among them.)"""

    def both():
        kids = {
            k: c
            for k, c in children(pid).items()
            if any(f"-m {n}" in c for n in ("ric_sim", "ric_controller"))
        }
        return kids if len(kids) == 2 else None

    return wait_for(both, timeout)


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


def fastdds_files_of(pids) -> set[str]:
    """The Fast DDS files in /dev/shm that the processes ``pids`` map or hold open (their
    segments and ports, the peers' segments they write to, the lock files)."""
    out = set()
    for pid in pids:
        try:
            with open(f"/proc/{pid}/maps") as f:
                out.update(
                    line.split(None, 5)[-1].strip().removesuffix(" (deleted)")
                    for line in f
                    if "/dev/shm/" in line
                )
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith("/dev/shm/"):
                    out.add(target.removesuffix(" (deleted)"))
        except OSError:  # gone meanwhile
            continue
    return {f for f in out if Path(f).name.startswith(("fastrtps_", "sem.fastrtps_"))}


def left_behind(files) -> list[str]:
    """Those of ``files`` that are still in /dev/shm and stale (no living process maps or
    locks them, see ric_bringup.running.shm): what processes that are gone left."""
    from ric_bringup.running.shm import stale_fastdds_files

    stale = {str(p) for p in stale_fastdds_files()}
    return sorted(f for f in files if f in stale)


def clean_exit_codes() -> dict[str, int]:
    """The exit codes of a run's nodes that all stopped cleanly: the simulator, the
    controller and, where tf2_msgs is installed, the state publisher."""
    from ric_bringup.record.live_tf import NODE, tf_available

    return {"ric_sim": 0, "ric_controller": 0, **({NODE: 0} if tf_available() else {})}
