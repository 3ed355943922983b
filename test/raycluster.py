"""A real Ray cluster of two nodes on this machine, both bound to 127.0.0.1: a head and a
second node, each started by ``ray start`` (its own raylet, object store and workers, one
CPU each), in a private temp dir, and stopped by the ids of the processes it started —
never by ``ray stop``, which would stop every Ray of the machine's user.

``python test/raycluster.py`` starts one, prints its address and waits for Enter (or
Ctrl-C), then stops it; the tests use :class:`Cluster` as a context."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RAY = str(Path(sys.executable).with_name("ray"))
HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


class Cluster:
    """``with Cluster() as c:`` a head and ``nodes - 1`` more nodes, ``c.address`` to join.

    Every process it started carries its private temp dir in its command line (the raylets,
    the GCS, the workers: Ray's session folder is under it); stopping sends SIGTERM to
    those processes of this user, then SIGKILL to any left after ``grace`` seconds."""

    def __init__(self, nodes: int = 2, cpus: int = 1, env: dict | None = None) -> None:
        self.nodes, self.cpus = nodes, cpus
        self.env = {**os.environ, **(env or {}), "RAY_USAGE_STATS_ENABLED": "0"}
        # short: Ray's unix sockets live under it (a socket path has at most 107 bytes)
        self.temp = tempfile.mkdtemp(prefix="rcl", dir="/tmp")
        self.address = ""
        self.log: list[str] = []

    def _start(self, *args: str) -> None:
        # each node its own ports: two nodes on one host must not share an agent's port
        ports = [
            f"--node-manager-port={free_port()}",
            f"--object-manager-port={free_port()}",
            f"--dashboard-agent-listen-port={free_port()}",
            f"--dashboard-agent-grpc-port={free_port()}",
            f"--runtime-env-agent-port={free_port()}",
            f"--metrics-export-port={free_port()}",
        ]
        cmd = [
            RAY,
            "start",
            *args,
            f"--node-ip-address={HOST}",
            f"--num-cpus={self.cpus}",
            f"--temp-dir={self.temp}",
            "--disable-usage-stats",
            *ports,
        ]
        p = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=180)
        self.log.append(p.stdout + p.stderr)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{p.stdout}\n{p.stderr}")

    def __enter__(self) -> Cluster:
        try:
            port = free_port()
            self._start(
                "--head",
                f"--port={port}",
                "--include-dashboard=false",
            )
            self.address = f"{HOST}:{port}"
            for _ in range(self.nodes - 1):
                self._start(f"--address={self.address}")
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def pids(self) -> list[int]:
        """This cluster's processes: this user's whose command line names its temp dir."""
        out = []
        for proc in Path("/proc").iterdir():
            if not proc.name.isdigit():
                continue
            try:
                if proc.stat().st_uid != os.getuid():
                    continue
                cmdline = (proc / "cmdline").read_bytes()
            except OSError:
                continue
            if self.temp.encode() in cmdline and int(proc.name) != os.getpid():
                out.append(int(proc.name))
        return out

    def stop(self, grace: float = 15.0) -> None:
        for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, 5.0)):
            pids = self.pids()
            for pid in pids:
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    pass
            end = time.monotonic() + wait
            while self.pids() and time.monotonic() < end:
                time.sleep(0.2)
            if not self.pids():
                break
        shutil.rmtree(self.temp, ignore_errors=True)


def nodes_alive(address: str) -> int:
    """How many nodes the cluster at ``address`` has alive (asked in a process of its own:
    joining from this one would leave Ray initialised in it)."""
    code = (
        "import ray, sys; ray.init(address=sys.argv[1], logging_level='ERROR'); "
        "print(sum(n['Alive'] for n in ray.nodes()))"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, address], capture_output=True, text=True, timeout=120
    )
    if p.returncode != 0:
        raise RuntimeError(p.stderr)
    return int(p.stdout.split()[-1])


if __name__ == "__main__":
    with Cluster() as c:
        print(f"a Ray cluster of {c.nodes} nodes at {c.address} ({nodes_alive(c.address)} alive)")
        print(f"  ric study SPEC --engine ray --address {c.address}")
        try:
            input("Enter stops it ... ")
        except (KeyboardInterrupt, EOFError):
            pass
    print("stopped")
