"""The stability margin along the path (ric_bringup.analysis.margin) against known answers, the
verdict it gives a run, and its two methods against each other. In-process, short."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ric_bringup.analysis import margin as mg
from ric_bringup.analysis import margin_fit as fit
from ric_bringup.running.scenarios import prepare_config


def _cfg(scenario: str, params: dict | None = None, mode: str | None = None) -> dict:
    return prepare_config(None, mode, True, params, scenario)


# -- the envelope fit on signals whose answer is known by construction --------------------
def test_decay_factor_of_a_known_exponential():
    """A ring decaying at 5/s under a faster one at 60/s, sampled at 1 kHz: the fit finds
    the slow one (what dominates at the end)."""
    t = np.arange(1000) * 1e-3
    x = np.exp(-5 * t) * np.sin(2 * np.pi * 7 * t) + 30 * np.exp(-60 * t) * np.sin(90 * t)
    rho = fit.decay_factor(x[:, None], 10)
    assert math.log(rho) * 1000 == pytest.approx(-5.0, rel=0.03)


def test_decay_factor_stops_at_a_noisy_floor():
    """A decay at 30/s into a noisy floor 1e4 below its start: the floor is not fitted."""
    rng = np.random.default_rng(1)
    t = np.arange(1000) * 1e-3
    x = np.exp(-30 * t) + 1e-4 * rng.normal(size=t.size)
    rho = fit.decay_factor(x[:, None], 10)
    assert math.log(rho) * 1000 == pytest.approx(-30.0, rel=0.05)


def test_decay_factor_stops_at_a_smooth_creep_far_below():
    """A decay at 30/s onto a steady value 1e-4 below its start (the crank's handle
    creeping under load): the creep is no mode; a slow mode, smooth and holding a good
    part of the start, is one."""
    t = np.arange(1000) * 1e-3
    creep = np.exp(-30 * t) + 1e-4
    assert math.log(fit.decay_factor(creep[:, None], 10)) * 1000 == pytest.approx(-30, rel=0.05)
    slow = np.exp(-30 * t) + 0.05 * np.exp(-0.8 * t)
    assert math.log(fit.decay_factor(slow[:, None], 10)) * 1000 == pytest.approx(-0.8, abs=0.2)


def test_identified_radius_of_a_known_map():
    """A 3-state linear map with eigenvalues 0.97, 0.9 ± 0.1j, an unknown equilibrium."""
    rng = np.random.default_rng(2)
    T = rng.normal(size=(3, 3))
    D = np.array([[0.97, 0, 0], [0, 0.9, 0.1], [0, -0.1, 0.9]])
    A = T @ D @ np.linalg.inv(T)
    x = [rng.normal(size=3)]
    for _ in range(300):
        x.append(A @ x[-1])
    x = np.array(x) + np.array([1.0, -2.0, 3.0])  # the equilibrium the differences remove
    assert fit.identified_radius(x) == pytest.approx(0.97, abs=1e-6)


# -- known answers of the real loop ------------------------------------------------------
@pytest.mark.parametrize("B", [200.0, 400.0])
def test_consistent_free_space_loop_is_its_target_impedance(B):
    """iiwa_circle with the dynamically consistent projection, in free space: the task
    loop is the target impedance M_e ẍ + B_e ẋ + K_e x = 0 exactly (docs/scenarios.md),
    so with B_e raised the slowest pole is the slow root of M s² + B s + K (M_e 2 kg,
    K_e 1000 N/m), far slower than the orientation's and the null space's. Tolerance 2 %
    for the envelope's decay: the sampling (1 kHz) shifts a pole of a few 1/s by far
    less, and the fit's span of a second resolves it to a few tenths of a percent. The
    identified map's radius within 0.5/s (5e-4 per step): an eigenvalue this near 1 moves
    by that much with the map's small errors (the kick's few steps of nonlinearity)."""
    cfg = _cfg(
        "iiwa_circle",
        {"ric_controller": {"B_e": [B, B, B, 2.0, 2.0, 2.0]}},
        mode="consistent",
    )
    slow = max(np.roots([2.0, B, 1000.0]).real)
    m = mg.planned_margin(cfg, 0.3, at_s=[0.0, 0.25])
    for p in m.postures:
        assert p.sigma_per_s == pytest.approx(slow, rel=0.02)
        assert math.log(p.rho_identified) * m.rate_hz == pytest.approx(slow, abs=0.5)
    assert m.stable


def test_unfiltered_force_loop_is_unstable():
    """The paper's crank with the force unfiltered (force_filter_tau_s 0) and measured
    one sample late: its feed-forward gain (I − ΛM_e⁻¹) has eigenvalues of about 5 to 90,
    so a deviation grows by at least that per step: every posture diverges."""
    cfg = _cfg("paper", {"ric_controller": {"force_filter_tau_s": 0.0}})
    m = mg.planned_margin(cfg, 1.0, at_s=[0.0, 0.5, 0.9])
    assert not m.stable
    for p in m.postures:
        assert p.diverged and not p.stable
        assert p.rho > 2.0  # a lower bound: the growth past the bound within the steps


@pytest.fixture(scope="module")
def paper_margin():
    return mg.planned_margin(_cfg("paper"), 3.0, at_s=[0.0, 0.55, 1.1, 1.9, 2.9])


def test_paper_loop_is_stable_everywhere(paper_margin):
    """The paper's run: stable at rest and along the turn, by a wide margin (the slowest
    mode near the force filter's pole, −1/0.05 s = −20/s)."""
    assert paper_margin.stable
    for p in paper_margin.postures:
        assert -60.0 < p.sigma_per_s < -10.0


def test_the_two_methods_agree(paper_margin):
    """The envelope's decay and the spectral radius of the one-step map identified from
    the same parked run, where both are defined (the map needs a span above the
    crank's solver floor): within 10 % of σ. What separates them is the envelope's
    beat between the slowest modes (the loop's and the force filter's, both near
    −20/s), which a line fit over a finite span reads and the eigenvalues do not."""
    both = [p for p in paper_margin.postures if math.isfinite(p.rho_identified)]
    assert len(both) >= 3
    for p in both:
        identified = math.log(p.rho_identified) * paper_margin.rate_hz
        assert p.sigma_per_s == pytest.approx(identified, rel=0.10)


def test_unstable_while_turning_stable_at_rest():
    """A 10 ms force filter: the loop decays parked at rest and diverges parked at the
    turn's postures near 0.85 s (the arm folded, Λ largest)."""
    cfg = _cfg("paper", {"ric_controller": {"force_filter_tau_s": 0.01}})
    m = mg.planned_margin(cfg, 3.0, at_s=[0.0, 0.85, 2.9])
    rest0, turning, rest1 = m.postures
    assert rest0.stable and rest1.stable
    assert turning.diverged and not turning.stable
    assert not m.stable and m.weakest is turning


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="duration"):
        mg.planned_margin(_cfg("paper"), 0.0)
    with pytest.raises(ValueError, match="postures"):
        mg.planned_margin(_cfg("paper"), 1.0, postures=0)


# -- the verdict of runs ---------------------------------------------------------------
def _run(tmp_path, name: str, params: dict, duration: float, postures: int = 4) -> dict:
    from ric_bringup.analysis.run_metrics import run

    return run(
        scenario="paper",
        params=params,
        duration=duration,
        out=tmp_path / name,
        transport="inproc",
        margin_postures=postures,
    )


def test_a_turn_that_touches_the_limit_is_stable(tmp_path):
    """A turn in 1 s: its torque touches the 100 Nm limit in more than 1 % of the steps
    (the signal rule's false alarm), the loop is stable at every posture."""
    m = _run(tmp_path, "t_f_1", {"ric_controller": {"trajectory.t_f": 1.0}}, 2.0)
    assert m["torque_saturation_fraction"] > 0.01
    assert m["stable_signals"] is False
    assert m["stable"] is True and m["stable_by"] == "margin"
    assert m["margin_weakest_per_s"] > 5.0
    assert (tmp_path / "t_f_1" / "margin.json").is_file()


def test_a_burst_that_dies_out_is_stable(tmp_path):
    """The crank held back by friction 0.5 Nms/rad, inertia 0.01 kg m²: a ripple burst
    during the turn grows by more than 2x and dies out (the signal rule's false alarm)."""
    m = _run(tmp_path, "friction", {"ric_sim": {"crank.friction": 0.5, "crank.inertia": 0.01}}, 3.0)
    assert m["torque_ripple_growth"] > 2.0
    assert m["stable_signals"] is False
    assert m["stable"] is True


def test_a_run_unstable_at_one_posture_is_not_stable(tmp_path):
    """The 10 ms force filter: its run reaches the end (the turn carries it through the
    unstable postures), and is not stable. The guard off: it would hold the arm at 0.82 s
    (test_guard.py), and the run would not be carried through."""
    ctl = {"force_filter_tau_s": 0.01, "guard.enabled": False}
    m = _run(tmp_path, "filter10", {"ric_controller": ctl}, 3.0, 8)
    assert m["crank_angle_final_deg"] == pytest.approx(360.0, abs=1.0)
    assert m["stable"] is False
    assert any("not stable at t =" in p for p in m["stability_problems"])
    assert 0.7 < m["margin_weakest_t_s"] < 1.8


def test_without_a_margin_the_signals_decide(tmp_path):
    m = _run(tmp_path, "plain", {}, 0.3, postures=0)
    assert m["stable_by"] == "signals" and m["stable"] is m["stable_signals"] is True
    assert not (tmp_path / "plain" / "margin.json").exists()


# -- studies and tunes ---------------------------------------------------------------------
def test_a_study_with_margin_has_its_columns(tmp_path):
    from ric_bringup.studies.runners import inproc_runner
    from ric_bringup.studies.spec import load_spec, settings_of

    path = tmp_path / "s.yaml"
    path.write_text(
        "scenario: paper\nduration: 0.3\nmargin: 2\ngrid:\n  ric_controller.mode: [ric]\n"
    )
    spec = load_spec(path)
    settings = settings_of(spec)
    assert settings["margin"] == 2
    row = inproc_runner(
        {"inputs": {"ric_controller.mode": "ric"}, "run_id": "r0"}, settings, str(tmp_path)
    )
    assert row["stable_by"] == "margin" and row["stable"] is True
    assert row["margin_weakest_per_s"] > 10.0 and 0.0 <= row["margin_weakest_t_s"] <= 0.3
    path.write_text("scenario: paper\nmargin: -1\n")
    with pytest.raises(ValueError, match="margin must be a whole number"):
        load_spec(path)


def test_a_tune_refuses_a_bad_margin(tmp_path):
    from ric_bringup.studies.tune import load_tune

    path = tmp_path / "t.yaml"
    path.write_text(
        "minimise: crank_tracking_max_deg\nmargin: 1.5\n"
        "space:\n  ric_controller.force_filter_tau_s: {uniform: [0.02, 0.1]}\n"
    )
    with pytest.raises(ValueError, match="margin must be a whole number"):
        load_tune(path)


def test_a_snapshot_of_the_crank_restores_its_run():
    """The postures' states are snapshots (pybullet saveState/restoreState and copies of
    the cores) taken during one planned run: restored, the crank's closed chain goes on
    as the run went on from there (the same states, to rounding)."""
    from ric_bringup.analysis import margin_replay as replay
    from ric_bringup.running.inproc import build
    from ric_sim.ft_output import ft_output

    sim, sim_p, ctl, _ = build(_cfg("paper"))
    try:
        ft, frame = ft_output(sim_p), sim.world.wrench_frame
        replay._loop(sim, ctl, ft, frame, 700, on_state=lambda s, c: None)
        snap = replay._snapshot(sim, ctl)
        replay._loop(sim, ctl, ft, frame, 200, on_state=lambda s, c: None)
        after = sim.state
        ctl2 = replay._restore(sim, snap)
        assert sim.k == 700
        replay._loop(sim, ctl2, ft, frame, 200, on_state=lambda s, c: None)
        assert sim.k == 900
        np.testing.assert_allclose(sim.state.q, after.q, atol=1e-9)
        np.testing.assert_allclose(sim.state.dq, after.dq, atol=1e-7)
        assert sim.state.crank_angle == pytest.approx(after.crank_angle, abs=1e-9)
    finally:
        sim.world.close()


def test_ric_on_the_iiwa_against_the_continuous_linearisation():
    """iiwa_circle under the paper's projection: the wrist's lightly damped pair (about
    42 rad/s) loses its damping along the circle (the friction the law leaves, fed through
    the static projection's leak: docs/scenarios.md) and crosses zero near 1.8 s. The
    margin against the eigenvalues of the continuous closed loop linearised at each
    posture (the controller's model as the arm, the target held there, central
    differences: an independent computation with no sampling): within 0.75/s, the shift
    the sampled loop's one-step hold makes at 42 rad/s (a phase lag of ω·dt = 0.04 rad on
    a pair damped at a few 1/s), and the same sign where it is unstable."""
    import pinocchio as pin

    from ric_bringup.config import node_params
    from ric_bringup.running.scenarios import load_run_config
    from ric_controller.core import gains_from, make_task
    from ric_controller.law import ControlState, Target, compute_torque
    from ric_controller.node_params import controller_params, model_from_params, shared_params

    m = mg.planned_margin(_cfg("iiwa_circle", mode="ric"), 2.8, at_s=[1.36, 1.82, 2.73])
    p = {s.name: s.default for s in (*shared_params(), *controller_params(7))}
    p.update(node_params(load_run_config(scenario="iiwa_circle"), "ric_controller"))
    model = model_from_params(p)
    task, gains = make_task(model, p), gains_from({**p, "mode": "ric"})
    q_d = np.deg2rad(p["initial_joint_angles_deg"])

    def abscissa(q0):
        t0 = model.evaluate(q0, np.zeros(7))
        target = Target(
            np.concatenate((t0.p, pin.log3(t0.R))),
            np.zeros(6),
            np.zeros(6),
            q_d,
            np.zeros(7),
            np.zeros(7),
        )

        def ddq(q, dq):
            tau = compute_torque(ControlState(q, dq, np.zeros(6)), target, gains, model, task).tau
            terms = model.evaluate(q, dq)
            return np.linalg.solve(terms.M, tau - terms.h)

        A = np.zeros((14, 14))
        A[:7, 7:] = np.eye(7)
        for i in range(14):
            d = np.zeros(14)
            d[i] = 1e-6
            A[7:, i] = (ddq(q0 + d[:7], d[7:]) - ddq(q0 - d[:7], -d[7:])) / 2e-6
        return float(np.linalg.eigvals(A).real.max())

    found = []
    for post in m.postures:
        s = abscissa(np.deg2rad(post.q_deg))
        found.append((post.sigma_per_s, s))
        assert post.sigma_per_s == pytest.approx(s, abs=0.75)
    assert found[1][0] > 0 and found[1][1] > 0  # unstable near 1.8 s, both ways
    assert not m.stable and m.weakest is m.postures[1]
