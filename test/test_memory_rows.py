"""An in-process run's memory (ric_bringup.running.inproc.MemoryRecording): the arrays its series
takes straight from the rows equal what monitor.series_from_records gives from the same
rows as a bag's messages give them, bit for bit; a run with a non-finite state goes
through that function (which leaves such a state out); the rows grow past their
allocation."""

from __future__ import annotations

import numpy as np
import pytest

from ric_bringup.record.monitor import series_from_records
from ric_bringup.running.inproc import Rows
from ric_lab.bench.steps import run_runner, scenario_config


def _same(a: dict, b: dict) -> list[str]:
    """The keys where two series differ (arrays: shape, dtype and values bit for bit)."""
    if set(a) != set(b):
        return [f"keys {sorted(set(a) ^ set(b))}"]
    out = []
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            x, y = np.asarray(x), np.asarray(y)
            if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(x, y, equal_nan=True):
                out.append(k)
        elif x != y:
            out.append(k)
    return out


def _by_records(mem) -> dict:
    states, commands, task, torques, forces, sensor, pushes = mem.records()
    return series_from_records(
        states, commands, task, torques, forces, mem._diagnostics(), sensor, pushes
    )


@pytest.mark.parametrize("scenario", ["paper", "iiwa_circle", "iiwa_elbow_push"])
def test_the_series_from_the_arrays_is_that_of_the_rows(scenario):
    mem = run_runner(scenario_config(scenario, 0.2))["memory"]
    fast, rows = mem.series(), _by_records(mem)
    assert not _same(fast, rows), _same(fast, rows)
    assert fast["q"].shape == (201, mem.commands.values.shape[1])
    assert fast["cmd_effort"].shape[0] == 201 and "f_task" in fast and "ft" in fast
    if scenario == "iiwa_elbow_push":
        assert fast["push"].shape == (201, 6)


def test_a_run_with_a_non_finite_state_leaves_it_out_as_a_bags_would():
    mem = run_runner(scenario_config("paper", 0.05))["memory"]
    stamps, values = mem.states.filled()
    values[10, 0] = np.nan  # the arm's first joint at the 11th state
    s = mem.series()
    assert len(s["state_t"]) == len(stamps) - 1
    assert stamps[10] * 1e-9 not in s["state_t"].tolist()
    assert np.isfinite(s["q"]).all()
    assert not _same(s, _by_records(mem))


def test_rows_grow_past_their_allocation_and_keep_every_value():
    rows = Rows(2, 3)
    for k in range(10):
        rows.next(k * 1000)[:] = (k, -k)
    stamps, values = rows.filled()
    assert stamps.tolist() == [k * 1000 for k in range(10)]
    assert values[:, 0].tolist() == list(range(10)) and values[:, 1].tolist() == [
        -k for k in range(10)
    ]
    assert rows.records(slice(None), "frame")[3] == (3000, [3.0, -3.0], "frame")
