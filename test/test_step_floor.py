"""The in-process runner's step against its floor (ric_lab.bench.steps): the floor goes
through the runner's very states, the measurements alternate, and the ratio printer says
what it measured. Behaviour only: no time is asserted (fake measurements stand in for the
clock)."""

from __future__ import annotations

import numpy as np
import pytest

from ric_lab.bench.steps import (
    instruction_lines,
    interleaved,
    run_floor,
    run_runner,
    scenario_config,
    step_lines,
)


@pytest.mark.parametrize("scenario", ["paper", "iiwa_circle"])
def test_the_floor_goes_through_the_runners_states_bit_for_bit(scenario):
    cfg = scenario_config(scenario, 0.3)
    floor = run_floor(cfg)
    runner = run_runner(cfg)
    assert floor["steps"] == runner["steps"] == 300
    series = runner["memory"].series()
    m = floor["q"].size
    # the last state and the last command, exactly (the floor leaves out only what the
    # runner records and counts)
    assert np.array_equal(series["q"][-1][:m], floor["q"])
    assert np.array_equal(series["cmd_effort"][-1], floor["tau"])
    assert 0.0 < floor["controller_s"] + floor["physics_s"] <= floor["wall_s"]


def test_the_measurements_alternate_and_the_ratio_is_of_the_medians():
    calls = []
    a_values = iter([3.0, 9.0, 4.0])  # median 4
    b_values = iter([2.0, 1.0, 2.5])  # median 2

    def a():
        calls.append("a")
        return next(a_values)

    def b():
        calls.append("b")
        return next(b_values)

    r = interleaved(a, b, 3)
    assert calls == ["a", "b"] * 3
    assert r["a_median"] == 4.0 and r["b_median"] == 2.0 and r["ratio"] == 2.0
    assert r["pair_ratios"] == [1.5, 9.0, 1.6]
    with pytest.raises(ValueError, match="at least 1"):
        interleaved(a, b, 0)


def _figures(ratio_cpu: float) -> dict:
    return {
        "rounds": 2,
        "runner_cpu_us_median": 300.0 * ratio_cpu,
        "floor_cpu_us_median": 300.0,
        "ratio": ratio_cpu,
        "pair_ratios": [ratio_cpu, ratio_cpu],
        "wall_ratio": 1.25,
        "controller_us_median": 210.0,
        "physics_us_median": 90.0,
    }


def test_the_printer_says_whether_the_target_is_met():
    lines = step_lines({"paper": _figures(1.5), "iiwa_circle": _figures(2.5)})
    assert len(lines) == 2
    assert lines[0].startswith("step, paper: runner/floor x1.50 CPU time (target <= 2: met)")
    assert "x1.25 wall" in lines[0] and "runner 450 us, floor 300 us CPU" in lines[0]
    assert "controller core 210 us + physics 90 us" in lines[0]
    assert "(target <= 2: NOT met)" in lines[1]
    counted = instruction_lines(
        {"paper": {"runner": 1.2e6, "floor": 1.0e6, "ratio": 1.2, "steps": 800}}
    )
    assert counted == [
        "step, paper: runner/floor x1.20 instructions (target <= 2: met); runner 1,200,000, "
        "floor 1,000,000 instructions per step (callgrind, 800 steps)"
    ]


def test_the_counted_step_is_the_difference_of_two_runs_per_extra_step(monkeypatch):
    """One step's count is (total of the long run - total of the short) / (their steps'
    difference), for the runner and the floor alike: set-up and imports cancel."""
    import shutil

    from ric_lab.bench import instructions, steps

    setup = {"runner": 9_000_000_000, "floor": 8_000_000_000}
    per_step = {("runner", "paper"): 1_100, ("floor", "paper"): 1_000}
    seen = []

    def fake(module_args, out, label):
        _, kind, scenario, duration = module_args
        seen.append((kind, scenario, duration))
        return setup[kind] + per_step[kind, scenario] * round(float(duration) * 1000)

    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/valgrind")
    monkeypatch.setattr(instructions, "_count_cmd", fake)
    r = steps.count_steps(scenarios=("paper",), short_s=0.1, long_s=0.5)
    assert r == {"paper": {"runner": 1_100, "floor": 1_000, "ratio": 1.1, "steps": 400}}
    assert sorted(seen) == sorted(
        (k, "paper", d) for k in ("runner", "floor") for d in ("0.1", "0.5")
    )
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(instructions.NoValgrind, match="valgrind is not installed"):
        steps.count_steps()
