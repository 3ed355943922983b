"""The blend after a change of the law's targets (ric_controller.blend), alone: its weight
against the closed form 1 − exp(−Δt/τ), the blended gains and θ_d against the convex
combinations of the diagonals written out here, a blend started mid-way continuing from
where the law was, and a mode change's torques blended part by part."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ric_controller.blend import (
    BLEND_DONE,
    TORQUE_PARTS,
    LawTargets,
    blend_gains,
    blend_torques,
    blend_weight,
    law_of_mode,
)
from ric_controller.law import Gains, TorqueParts

MS = 1_000_000  # ns
OLD = {
    "M_e": [1.0, 2.0],
    "B_e": [3.0, 4.0],
    "K_e": [50.0, 60.0],
    "M_j_des": [0.1, 0.2, 0.3],
    "B_j_des": [1.0, 1.5, 2.0],
    "K_j_des": [5.0, 6.0, 7.0],
    "weight": [1.0, 2.0, 3.0],
}
NEW = {
    "M_e": [2.0, 1.0],
    "B_e": [6.0, 1.0],
    "K_e": [10.0, 90.0],
    "M_j_des": [0.2, 0.2, 0.1],
    "B_j_des": [3.0, 1.0, 2.5],
    "K_j_des": [1.0, 9.0, 4.0],
    "weight": [2.0, 1.0, 1.0],
}


def gains(d, mode="ric", damping=0.0):
    return Gains.from_diagonals(**d, mode=mode, damping=damping)


@pytest.mark.parametrize("tau_s", [0.01, 0.05, 0.3])
def test_the_weight_is_the_first_order_closed_form_until_it_snaps_to_one(tau_s):
    t0 = 7 * MS
    for dt_ms in (0, 1, 5, 10, 50, 200):
        want = 1.0 - math.exp(-(dt_ms * 1e-3) / tau_s)
        want = 1.0 if want > BLEND_DONE else want
        assert blend_weight(t0, t0 + dt_ms * MS, tau_s) == pytest.approx(want, rel=1e-12)
    # over exactly where 1 − exp(−Δt/τ) passes 0.9999: Δt = τ ln(10⁴)
    done_ns = round(tau_s * math.log(1e4) * 1e9)
    assert blend_weight(t0, t0 + done_ns - 1000, tau_s) < 1.0
    assert blend_weight(t0, t0 + done_ns + 1000, tau_s) == 1.0


def test_the_weight_is_zero_before_the_start_and_one_without_a_time_constant():
    assert blend_weight(10 * MS, 3 * MS, 0.05) == 0.0
    assert blend_weight(10 * MS, 10 * MS, 0.0) == 1.0
    assert blend_weight(10 * MS, 10 * MS, -1.0) == 1.0


def test_blended_gains_are_the_convex_combination_of_the_diagonals():
    old, new = gains(OLD, damping=1e-4), gains(NEW, "consistent", damping=3e-4)
    a = 0.3
    g = blend_gains(old, new, a)
    for name in ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des"):
        want = np.diag((1 - a) * np.array(OLD[name]) + a * np.array(NEW[name]))
        assert np.allclose(getattr(g, name), want, rtol=1e-15, atol=0), name
    assert np.allclose(g.weight, (1 - a) * np.array(OLD["weight"]) + a * np.array(NEW["weight"]))
    assert g.mode == "consistent"
    assert g.damping == pytest.approx(0.7e-4 + 0.9e-4)
    # the derived matrices are those of the combination: the same as validated gains
    fresh = Gains(g.M_e, g.B_e, g.K_e, g.M_j_des, g.B_j_des, g.K_j_des, g.weight, g.mode, g.damping)
    assert np.allclose(g._G_eff, fresh._G_eff) and np.allclose(g._M_e_inv, fresh._M_e_inv)


def test_law_targets_blend_gains_and_posture_from_the_old_to_the_new():
    tau_s = 0.02
    q_old, q_new = np.array([0.1, 0.2, 0.3]), np.array([0.5, -0.2, 0.0])
    law = LawTargets(gains(OLD), q_old)
    assert law.alpha(0, tau_s) == 1.0 and law.gains_at(0, tau_s) is law.gains
    law.start(10 * MS, tau_s)
    law.gains, law.q_d = gains(NEW), q_new
    for t_ms in (10, 15, 30, 60):
        a = 1.0 - math.exp(-((t_ms - 10) * 1e-3) / tau_s)
        assert np.allclose(law.q_d_at(t_ms * MS, tau_s), (1 - a) * q_old + a * q_new)
        K = (1 - a) * np.array(OLD["K_e"]) + a * np.array(NEW["K_e"])
        assert np.allclose(np.diag(law.gains_at(t_ms * MS, tau_s).K_e), K)
    # long after: the new values themselves
    assert law.gains_at(10 * MS + round(tau_s * 20e9), tau_s) is law.gains
    assert law.q_d_at(10 * MS + round(tau_s * 20e9), tau_s) is law.q_d


def test_a_blend_started_mid_way_continues_from_where_the_law_was():
    tau_s = 0.02
    law = LawTargets(gains(OLD), np.zeros(3))
    law.start(0, tau_s)
    law.gains, law.q_d = gains(NEW), np.ones(3)
    at = 12 * MS
    k_then, q_then = np.diag(law.gains_at(at, tau_s).K_e), law.q_d_at(at, tau_s)
    law.start(at, tau_s)  # a second change before the first blend ended
    law.gains, law.q_d = gains(OLD), -np.ones(3)
    # no jump: at its start the law is where it was, then it heads for the newest values
    assert np.allclose(np.diag(law.gains_at(at, tau_s).K_e), k_then)
    assert np.allclose(law.q_d_at(at, tau_s), q_then)
    a = 1.0 - math.exp(-5e-3 / tau_s)
    assert np.allclose(law.q_d_at(at + 5 * MS, tau_s), (1 - a) * q_then + a * -np.ones(3))


def test_a_mode_changes_torques_are_blended_part_by_part_and_nothing_else():
    rng = np.random.default_rng(1)

    def parts():
        v = {name: rng.standard_normal(3) for name in TORQUE_PARTS}
        return TorqueParts(
            **v,
            ddq=rng.standard_normal(3),
            x=rng.standard_normal(2),
            xdot=rng.standard_normal(2),
            dx=rng.standard_normal(2),
            f_task=rng.standard_normal(2),
            Gamma=None,
        )

    old, new = parts(), parts()
    before = {k: np.copy(getattr(new, k)) for k in ("tau", "tau_joint", "ddq", "x", "dx")}
    blend_torques(old, new, 0.25)
    for name in ("tau", "tau_joint"):
        assert np.allclose(getattr(new, name), 0.75 * getattr(old, name) + 0.25 * before[name])
    for name in ("ddq", "x", "dx"):
        assert np.array_equal(getattr(new, name), before[name])


def test_the_old_law_of_a_mode_change_keeps_every_gain():
    g = gains(NEW, "consistent", damping=2e-4)
    old = law_of_mode(g, "conventional")
    assert old.mode == "conventional" and old.damping == g.damping
    for name in ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des", "weight"):
        assert np.array_equal(getattr(old, name), getattr(g, name))
