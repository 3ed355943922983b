"""Where a study's runs run: this machine's worker processes (:class:`LocalEngine`), the
driver's own process (:class:`InlineEngine`) or Ray tasks (:class:`RayEngine`), and the
command-line options that choose one."""

from __future__ import annotations

import os
import sys

from .runners import RUNNERS, _safe

LOOPBACK = "127.0.0.1"
SINGLE_NODE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # 0: Ray's single-node, loopback mode
ERR_NOT_LOOPBACK = (
    "the local Ray came up on {ip}, not on 127.0.0.1: ray was imported before "
    "the study could ask for its single-node mode; start again with {env}=0 "
    "in the environment"
)


WINDOW_MIN = 16  # Ray tasks in flight at least (4 per CPU of the cluster otherwise)


class LocalEngine:
    """Runs on this machine, ``jobs`` worker processes at a time. Used as a context
    (``with engine:``), its workers stay up between calls of :meth:`map` (the rounds of a
    tune); otherwise each call starts and stops its own."""

    name = "local"
    local = True  # its workers see this machine's folders

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = jobs or os.cpu_count() or 1
        self._pool = None

    def _start(self):
        import concurrent.futures as cf
        import multiprocessing as mp

        # spawn: a worker starts clean (no rclpy context or threads of this process)
        return cf.ProcessPoolExecutor(self.jobs, mp_context=mp.get_context("spawn"))

    def __enter__(self):
        self._pool = self._start()
        return self

    def __exit__(self, *exc) -> None:
        self._pool.shutdown(cancel_futures=True)
        self._pool = None

    def map(self, runner, rows, spec: dict, out_dir: str):
        import concurrent.futures as cf

        pool = self._pool or self._start()
        try:
            futures = [pool.submit(_safe, runner, r, spec, out_dir) for r in rows]
            for f in cf.as_completed(futures):
                yield f.result()
        finally:
            if pool is not self._pool:
                pool.shutdown(cancel_futures=True)


class InlineEngine:
    """Runs in the driver's own process, one at a time: what the driver costs per run,
    without a worker between (``ric bench study-driver``, the driver's tests)."""

    name = "inline"
    local = True
    jobs = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass

    def map(self, runner, rows, spec: dict, out_dir: str):
        for r in rows:
            yield _safe(runner, r, spec, out_dir)


def windowed(submit, wait, items, window: int):
    """Results of ``submit(item)`` for every item, as they end, with at most ``window``
    submitted and not yet returned: ``wait(pending)`` -> (one done, the rest) never sees
    more than ``window`` of them, so what the driver spends per run on waiting does not
    grow with the number of runs (a wait on every pending task would cost the whole
    list for each run that ends: quadratic in the runs)."""
    items = iter(items)
    pending: list = []
    while True:
        for item in items:
            pending.append(submit(item))
            if len(pending) >= window:
                break
        if not pending:
            return
        done, pending = wait(pending)
        yield done


def _on_loopback(address: str | None) -> bool:
    """Whether a Ray address (``host:port``) names this machine's loopback."""
    host = (address or "").rpartition(":")[0].strip("[]")
    return host in (LOOPBACK, "localhost", "::1")


class RayEngine:
    """Runs as Ray tasks, one per run: on a local Ray (started here, bound to 127.0.0.1,
    no dashboard, shut down at the end however the study ends) or on the cluster at
    ``address``. Used as a context (``with engine:``), Ray stays up between calls of
    :meth:`map`; otherwise each call starts and stops it."""

    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None) -> None:
        self.address, self.jobs = address, jobs
        self._held = False

    @property
    def local(self) -> bool:
        """Whether its workers see this machine's folders (a Ray started here)."""
        return not self.address

    def _start(self):
        local = not self.address
        if (local or _on_loopback(self.address)) and "ray" not in sys.modules:
            # Ray's single-node mode: every Ray server of this machine's Ray on 127.0.0.1
            # (Ray reads the switch when it is imported); a driver joining a cluster at
            # 127.0.0.1 needs it too: without it Ray turns that address into the
            # machine's outward one, where a cluster bound to the loopback is not
            os.environ.setdefault(SINGLE_NODE_ENV, "0")
        import ray

        env = {"env_vars": {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}}
        try:
            if local:
                ctx = ray.init(
                    num_cpus=self.jobs or os.cpu_count(),
                    include_dashboard=False,
                    logging_level="ERROR",
                    runtime_env=env,
                )
                ip = ctx.address_info.get("node_ip_address")
                if ip != LOOPBACK:
                    raise RuntimeError(ERR_NOT_LOOPBACK.format(ip=ip, env=SINGLE_NODE_ENV))
            else:
                ray.init(address=self.address, logging_level="ERROR", runtime_env=env)
        except BaseException:
            if ray.is_initialized():
                ray.shutdown()
            raise
        return ray

    def __enter__(self):
        self._start()
        self._held = True
        return self

    def __exit__(self, *exc) -> None:
        import ray

        self._held = False
        if ray.is_initialized():
            ray.shutdown()

    def map(self, runner, rows, spec: dict, out_dir: str):
        owned = not self._held
        ray = self._start() if owned else sys.modules["ray"]
        try:
            task = ray.remote(num_cpus=1)(_safe)
            # enough in flight to keep every CPU of the cluster busy, not every run at once
            window = max(WINDOW_MIN, 4 * int(ray.cluster_resources().get("CPU", 1)))

            def wait(pending):
                done, rest = ray.wait(pending, num_returns=1)
                return done[0], rest

            for ref in windowed(
                lambda r: task.remote(runner, r, spec, out_dir), wait, rows, window
            ):
                yield ray.get(ref)
        finally:
            if owned and ray.is_initialized():
                ray.shutdown()


def add_engine_options(p, out_default: str | None = "runs/study-<name>", jobs: bool = True) -> None:
    """The options every command built on studies takes (``ric study``, ``ric tune``,
    ``ric sweep``): --engine, --address, --jobs, --out, --transport (--out and --jobs
    left to the caller with ``out_default=None``, ``jobs=False``)."""
    p.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local worker processes (default) or Ray tasks",
    )
    p.add_argument(
        "--address",
        help="with --engine ray: an existing Ray cluster to join "
        "(default: a local Ray on 127.0.0.1, shut down at the end)",
    )
    if jobs:
        p.add_argument("--jobs", type=int, help="runs at a time (default: the number of cores)")
    if out_default:
        p.add_argument("--out", help=f"output folder (default {out_default})")
    p.add_argument(
        "--transport",
        choices=tuple(RUNNERS),
        default="inproc",
        help="inproc: each run in its worker's process, no DDS (default; the "
        "same table as ros, bit for bit, without the start-up and the "
        "transport); ros: each run as two node processes in a private "
        "ROS domain",
    )


def engine_of(args) -> LocalEngine | RayEngine:
    """The engine the options of :func:`add_engine_options` ask for."""
    return RayEngine(args.address, args.jobs) if args.engine == "ray" else LocalEngine(args.jobs)
