"""A params file's ``[]`` for a parameter whose default is computed (documented as "the
default") runs as that default, through every consumer: the controller and the run's metrics
(the impedance residual of M_e, B_e, K_e; a contact's expected force, K_e x depth). Before, a
run of ``K_e: []`` ended in a numpy broadcast error in the metrics."""

from __future__ import annotations

import json
import math

import pytest
import yaml

from ric_bringup.analysis.run_metrics import run
from ric_controller.core import TASK_GAINS
from ric_controller.node_params import task_gains_of

WALL = {"wall_time_s", "realtime_factor", "startup_s", "out", "recording", "recording_bytes"}


def _run(tmp_path, tag: str, scenario: str, ctl: dict, duration: float) -> dict:
    """An in-process run of ``scenario`` with a params file that sets ``ctl`` on the
    controller, layered over it."""
    path = tmp_path / f"{tag}.yaml"
    path.write_text(yaml.safe_dump({"ric_controller": {"ros__parameters": ctl}}))
    return run(
        config=path,
        scenario=scenario,
        duration=duration,
        lockstep=True,
        transport="inproc",
        keep="none",
        out=tmp_path / tag,
    )


def _same(a: dict, b: dict) -> list[str]:
    keys = set(a) - WALL - {"health", "parameters"}  # parameters: as each file gave them
    return [k for k in keys if json.dumps(a[k]) != json.dumps(b[k])]


def test_empty_task_gains_in_a_params_file_run_as_the_tasks_defaults(tmp_path):
    """The paper's crank (polar task): ``M_e, B_e, K_e: []`` is the run with the polar
    defaults written out, every metric equal, the residual finite."""
    empty = _run(tmp_path, "empty", "paper", {n: [] for n in ("M_e", "B_e", "K_e")}, 0.3)
    given = _run(tmp_path, "given", "paper", dict(TASK_GAINS["polar"]), 0.3)
    residual = empty["ee_impedance_residual_rms"]
    assert residual and all(math.isfinite(v) for v in residual.values())
    assert _same(empty, given) == []


def test_empty_stiffness_gives_a_contacts_expected_force(tmp_path):
    """A wall scenario (pose task) with ``K_e: []``: the expected contact force is that of
    the pose task's default stiffness, as with it written out."""
    empty = _run(tmp_path, "empty", "iiwa_wall", {"K_e": []}, 0.05)
    given = _run(tmp_path, "given", "iiwa_wall", {"K_e": TASK_GAINS["pose"]["K_e"]}, 0.05)
    assert math.isfinite(empty["contact"]["expected_force_n"])
    assert _same(empty, given) == []


@pytest.mark.parametrize("task", list(TASK_GAINS))
def test_task_gains_of_a_params_file(task):
    assert task_gains_of({"task": task, "K_e": []}) == TASK_GAINS[task]
    assert task_gains_of({"task": task, "K_e": [1.0] * 2})["K_e"] == [1.0, 1.0]
    assert task_gains_of({}) == TASK_GAINS["polar"]  # the schema's default task
