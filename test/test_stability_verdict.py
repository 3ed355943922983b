"""The stability verdict tells a loop that oscillates or diverges from a loop driven by
the F/T sensor's noise or by a transient that dies out (docs/metrics.md, "Stable").

Synthetic torques whose answer is known by construction, each loud enough (ripple
≥ RIPPLE_LIMIT_NM) that the ripple alone would have failed it, then real in-process runs
each way. Every torque stays below its limits, so the clamps' criteria decide nothing."""

import math

import numpy as np
import pytest

from ric_bringup.analysis.metrics import (
    RIPPLE_GROWTH_LIMIT,
    RIPPLE_LIMIT_NM,
    SATURATION_LIMIT,
    torque_stability,
)
from ric_bringup.analysis.run_metrics import run

DT = 1e-3
T = np.arange(3000) * DT
LIMITS = np.full(4, 100.0)


def four(column):
    """(K, 4): ``column`` on joint 2, a smooth small torque on the others."""
    tau = np.tile(5.0 * np.sin(2 * math.pi * 0.5 * T)[:, None], (1, 4))
    tau[:, 1] += column
    return tau


def feedthrough(force):
    """(K, 4) torque of a force (K, 3) through a gain that turns with the arm, as
    Jᵀ(I − ΛM_e⁻¹) does along the crank."""
    g = np.array([[40.0, -25.0, 10.0], [60.0, 30.0, -20.0], [15.0, 45.0, 5.0], [-10.0, 20.0, 30.0]])
    turn = 1.0 + 0.5 * np.sin(2 * math.pi * 0.3 * T)
    return np.einsum("k,jc,kc->kj", turn, g, force)


def lowpassed_noise(tau_s, std, seed=1):
    """(K, 3) white noise of ``std`` [N] through a first-order low-pass of ``tau_s``."""
    n = np.random.default_rng(seed).normal(0.0, std, (len(T), 3))
    a = DT / (tau_s + DT)
    f = np.zeros_like(n)
    for k in range(1, len(T)):
        f[k] = f[k - 1] + a * (n[k] - f[k - 1])
    return f


def loud(v):
    assert v["torque_saturation_fraction"] <= SATURATION_LIMIT
    assert v["torque_rate_limited_fraction"] == 0.0
    assert v["torque_ripple_rms_nm"] >= RIPPLE_LIMIT_NM
    return v


def test_a_decaying_start_up_transient_is_stable():
    # a 30 Nm, 125 Hz ring at the start dying with 50 ms: loud over the run (1.2 Nm
    # ripple), silent at its end
    ring = 30.0 * np.exp(-T / 0.05) * np.sin(2 * math.pi * 125.0 * T)
    v = loud(torque_stability(four(ring), LIMITS, 0.0, DT))
    assert v["torque_ripple_growth"] < 1.0
    assert v["torque_ripple_unexplained_nm"] < 1e-3
    assert v["stable"] is True


def test_stationary_noise_the_measured_force_explains_is_stable_and_without_it_not():
    force = lowpassed_noise(0.002, 0.025)
    tau = four(0.0) + feedthrough(force)
    v = loud(torque_stability(tau, LIMITS, 0.0, DT, force))
    assert v["torque_ripple_growth"] < RIPPLE_GROWTH_LIMIT
    assert v["torque_ripple_unexplained_nm"] < 0.1 * RIPPLE_LIMIT_NM
    assert v["stable"] is True
    # the same torque with no force to drive it is the loop's own: an oscillation
    alone = torque_stability(tau, LIMITS, 0.0, DT)
    assert alone["torque_ripple_unexplained_nm"] >= RIPPLE_LIMIT_NM
    assert alone["stable"] is False


def test_a_slowly_growing_oscillation_the_force_explains_is_unstable():
    # a force-feedback loop that diverges: the force grows (3.3/s, about ×1.2 per 50 ms)
    # and the torque answers it through the law's feedthrough; the force explains all of
    # the ripple (what is left is the gain's turn within a window), the growth fails it
    force = 1e-4 * np.exp(T / 0.3)[:, None] * np.cos(2 * math.pi * 40.0 * T[:, None] + np.arange(3))
    tau = four(0.0) + feedthrough(force)
    v = loud(torque_stability(tau, np.full(4, 1e6), 0.0, DT, force))
    assert v["torque_ripple_unexplained_nm"] < 0.1 * RIPPLE_LIMIT_NM
    assert v["torque_ripple_growth"] >= RIPPLE_GROWTH_LIMIT
    assert v["stable"] is False


def test_a_sustained_oscillation_below_the_clamps_without_a_force_is_unstable():
    # a limit cycle held by something other than the clamps (a joint stop): it neither
    # grows nor dies, and no force drives it
    v = loud(
        torque_stability(
            four(2.0 * np.sin(2 * math.pi * 125.0 * T)), LIMITS, 0.0, DT, np.zeros((len(T), 3))
        )
    )
    assert v["torque_ripple_growth"] < RIPPLE_GROWTH_LIMIT
    assert v["torque_ripple_unexplained_nm"] >= RIPPLE_LIMIT_NM
    assert v["stable"] is False


def test_a_clamped_limit_cycle_is_unstable_whatever_its_ripple():
    # a limit cycle switched on at 1 s, then held by the clamp
    osc = np.clip(150.0 * np.sin(2 * math.pi * 125.0 * T), -100.0, 100.0) * (T >= 1.0)
    v = torque_stability(four(osc), LIMITS, 0.0, DT)
    assert v["torque_saturation_fraction"] > SATURATION_LIMIT
    assert v["stable"] is False


# Real runs, in-process (lockstep): the numbers are in docs/metrics.md.
X30 = {
    "K_j_des": [30000.0, 100.0, 100.0, 30000.0],
    "M_j_des": [0.03, 0.0001, 0.0001, 0.03],
    "B_j_des": [10.954, 0.2, 0.2, 10.954],
}
# every protection lifted: the clamps, and the guard that would hold the arm at 0.19 s
UNCLAMPED = {"torque_limits": [1.0e6] * 4, "max_torque_step": 0.0, "guard.enabled": False}


@pytest.mark.parametrize(
    "name, kwargs",
    [
        ("ft noise", {"scenario": "paper", "params": {"ric_sim": {"ft": {"noise_std": 0.5}}}}),
        ("start-up", {"scenario": "iiwa_circle", "duration": 0.2}),
    ],
)
def test_real_runs_driven_by_noise_or_a_transient_are_stable(tmp_path, name, kwargs):
    m = run(out=tmp_path, transport="inproc", **kwargs)
    assert m["torque_ripple_rms_nm"] >= RIPPLE_LIMIT_NM  # the old rule failed them
    assert m["torque_ripple_growth"] < RIPPLE_GROWTH_LIMIT
    assert m["torque_ripple_unexplained_nm"] < 0.2 * RIPPLE_LIMIT_NM
    assert m["stable"] is True


def test_the_unclamped_x30_run_diverges_and_is_unstable(tmp_path):
    m = run(
        out=tmp_path,
        transport="inproc",
        scenario="paper",
        params={"ric_controller": {**X30, **UNCLAMPED}, "ric_sim": {"effort_limits": [1.0e6] * 4}},
    )
    assert m["torque_saturation_fraction"] == 0.0
    assert m["torque_rate_limited_fraction"] == 0.0
    assert m["torque_ripple_growth"] >= RIPPLE_GROWTH_LIMIT
    assert m["stable"] is False


def test_the_conventional_iiwa_in_its_joint_stop_is_unstable(tmp_path):
    # its null space falls into joint 3's and joint 6's limits after ~2.5 s and is kicked
    # by the stop every ~58 ms: a sustained ripple in free space, no force to explain it
    m = run(out=tmp_path, transport="inproc", scenario="iiwa_circle", mode="conventional")
    assert m["torque_saturation_fraction"] <= SATURATION_LIMIT
    assert m["torque_rate_limited_fraction"] <= SATURATION_LIMIT
    assert m["torque_ripple_unexplained_nm"] >= RIPPLE_LIMIT_NM
    assert m["stable"] is False
