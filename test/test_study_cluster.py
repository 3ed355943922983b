"""A study on a real Ray cluster of two nodes (a head and a second node, each started by
``ray start`` bound to 127.0.0.1, one CPU each): ``ric study --engine ray --address``
gives the table ``--engine local`` gives, its runs spread over both nodes, their files in
the driver's folder, every server of the cluster on the loopback, and nothing of it left
running afterwards. About a minute (mostly the nodes' start-up), so it runs when asked:
``RIC_RAY_CLUSTER=1 pytest test/test_study_cluster.py``."""

from __future__ import annotations

import os
import subprocess
import textwrap
from pathlib import Path

import pytest
from procs import RIC
from raycluster import Cluster, nodes_alive
from study_rows import results

from ric_bringup.studies.table import read_table

ROOT = Path(__file__).resolve().parents[1]

CHECK = """
    name: cluster
    repetitions: 4
    seed: 7
    grid:
      ric_controller.mode: [ric, consistent]
    random:
      ric_controller.force_filter_tau_s: {uniform: [0.02, 0.08]}
"""
RUNS = """
    name: cluster-runs
    duration: 0.2
    seed: 3
    grid:
      ric_controller.mode: [ric, consistent]
    random:
      ric_sim.crank.friction: {uniform: [0.0, 0.2]}
"""


def _study(spec: Path, out: Path, *engine: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [RIC, "study", str(spec), "--out", str(out), *engine],
        capture_output=True,
        text=True,
        timeout=600,
    )


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, ended and not yet reaped, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in "ZX"
    except OSError:
        return False


@pytest.mark.skipif(
    os.environ.get("RIC_RAY_CLUSTER") != "1",
    reason="a minute of cluster start-up and runs: RIC_RAY_CLUSTER=1 runs it",
)
def test_a_two_node_ray_cluster_gives_the_local_engines_table(tmp_path):
    pytest.importorskip("ray")
    check, runs = tmp_path / "check.yaml", tmp_path / "runs.yaml"
    check.write_text(textwrap.dedent(CHECK))
    runs.write_text(textwrap.dedent(RUNS))
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    with Cluster(nodes=2, cpus=1, env={"PYTHONPATH": path}) as cluster:
        assert nodes_alive(cluster.address) == 2
        # every server of both nodes on the loopback (an IPv6 socket's v4-mapped form)
        assert cluster.listening() <= {"127.0.0.1", "::ffff:127.0.0.1"}, cluster.listening()
        ray = ("--engine", "ray", "--address", cluster.address)
        r = _study(check, tmp_path / "ray-check", *ray, "--check")
        assert r.returncode == 0, r.stdout + r.stderr
        on_ray = read_table(tmp_path / "ray-check" / "runs.csv")
        assert {row["host"] for row in on_ray} == {"127.0.0.1"}
        assert len({row["node"] for row in on_ray}) == 2  # both nodes ran runs
        r = _study(runs, tmp_path / "ray-runs", *ray)
        assert r.returncode == 0, r.stdout + r.stderr
        pids = cluster.pids()
        assert pids
    assert cluster.pids() == [] and not any(_alive(p) for p in pids)
    for spec, name in ((check, "check"), (runs, "runs")):
        r = _study(
            spec,
            tmp_path / f"local-{name}",
            "--engine",
            "local",
            "--jobs",
            "2",
            *(("--check",) if name == "check" else ()),
        )
        assert r.returncode == 0, r.stdout + r.stderr
    assert results(on_ray, tmp_path / "ray-check") == results(
        read_table(tmp_path / "local-check" / "runs.csv"), tmp_path / "local-check"
    )
    ray_runs = read_table(tmp_path / "ray-runs" / "runs.csv")
    local_runs = read_table(tmp_path / "local-runs" / "runs.csv")
    assert len(ray_runs) == 2 and all(not row["error"] for row in ray_runs)
    assert "crank_tracking_max_deg" in ray_runs[0]
    # the same numbers, bit for bit (the table's text of each float is its repr)
    assert results(ray_runs, tmp_path / "ray-runs") == results(local_runs, tmp_path / "local-runs")
    for row in ray_runs:  # each run's files reached the driver's folder
        run_dir = Path(row["params_file"]).parent
        assert run_dir.parent == tmp_path / "ray-runs" / "runs"
        names = sorted(p.name for p in run_dir.iterdir())
        assert names == ["config.yaml", "metrics.json", "params.yaml"]
