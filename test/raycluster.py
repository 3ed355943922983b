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
SINGLE_NODE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def loopback_alias() -> str:
    """A name of this host that resolves to 127.0.0.1 without being spelled 127.0.0.1 or
    localhost (which Ray rewrites): the host's name, or another name of 127.0.0.1 in
    /etc/hosts. RuntimeError without one."""
    names = [socket.gethostname()]
    try:
        for line in Path("/etc/hosts").read_text().splitlines():
            fields = line.split("#")[0].split()
            if fields and fields[0] == HOST:
                names += fields[1:]
    except OSError:
        pass
    for name in names:
        if name in ("localhost", HOST):
            continue
        try:
            if socket.gethostbyname(name) == HOST:
                return name
        except OSError:
            continue
    raise RuntimeError(
        "no name of this host resolves to 127.0.0.1 (other than localhost): add one to "
        "/etc/hosts to join a second node to a head bound to the loopback"
    )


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

    def _start(self, *args: str, env: dict | None = None) -> None:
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
            f"--num-cpus={self.cpus}",
            f"--temp-dir={self.temp}",
            "--disable-usage-stats",
            *ports,
        ]
        p = subprocess.run(
            cmd, env={**self.env, **(env or {})}, capture_output=True, text=True, timeout=180
        )
        self.log.append(p.stdout + p.stderr)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{p.stdout}\n{p.stderr}")

    def __enter__(self) -> Cluster:
        try:
            port = free_port()
            # Ray (2.61) turns 127.0.0.1 and localhost, as a node's address or as the
            # head's, into the machine's outward address, and a node whose address is not
            # 127.0.0.1 listens on every interface; except in its single-node mode, in
            # which `ray start` refuses to join a head. So the head starts in that mode
            # (all its servers on 127.0.0.1), and a node joins it by another name of
            # 127.0.0.1 (loopback_alias), taking 127.0.0.1 as its own address too
            self._start(
                "--head",
                f"--node-ip-address={HOST}",
                f"--port={port}",
                "--include-dashboard=false",
                env={SINGLE_NODE_ENV: "0"},
            )
            self.address = f"{HOST}:{port}"
            for _ in range(self.nodes - 1):
                self._start(f"--address={loopback_alias()}:{port}")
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

    def listening(self) -> set[str]:
        """The addresses this cluster's processes listen on (TCP)."""
        import psutil

        out = set()
        for pid in self.pids():
            try:
                conns = psutil.Process(pid).net_connections(kind="tcp")
            except psutil.Error:
                continue
            out |= {c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN}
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
        [sys.executable, "-c", code, address],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, SINGLE_NODE_ENV: "0"},  # else Ray rewrites 127.0.0.1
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
