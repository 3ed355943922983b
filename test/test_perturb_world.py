"""Perturbations the simulator applies and the controller does not know (``perturb.*`` of
ric_sim): the simulated arm is the perturbed one — its M and h, as pybullet computes them,
are those of the perturbed URDF — while the controller's model, built from the same params
file, stays the nominal arm. Both transports build the world from the same params
(:func:`ric_sim.node_params.world_from_params`), so the world of the in-process runner's build is
the world of a ROS run."""

from __future__ import annotations

import tempfile

import numpy as np
import pytest
from conftest import PLANAR_URDF

from ric_bringup.analysis.run_metrics import run
from ric_bringup.running.inproc import build
from ric_controller.model import RobotModel
from ric_msgs_py.params import ParameterConfigError
from ric_sim.perturb import perturbed_urdf, sample

Q = np.deg2rad([90.0, 30.0, -110.0, -40.0])
DQ = np.array([0.3, -0.5, 0.8, 0.1])
SEED = 5
# one perturbation at a time: its own parameter on, the others off
KINDS = {
    "mass": {"perturb.mass_rel": 0.2, "perturb.inertia_rel": 0.0},
    "inertia": {"perturb.mass_rel": 0.0, "perturb.inertia_rel": 0.2},
    "com": {"perturb.mass_rel": 0.0, "perturb.inertia_rel": 0.0, "perturb.com_shift_m": 0.01},
}


def _cfg(sim: dict) -> dict:
    return {"ric_sim": {"ros__parameters": dict(sim)}}


def _world_terms(world) -> tuple[np.ndarray, np.ndarray]:
    """The simulated arm's M (m, m) and h (m,) at (Q, DQ), as pybullet computes them
    (friction excluded: the world applies it explicitly)."""
    c, arm = world.client, world.arm
    M = np.array(c.calculateMassMatrix(arm, Q.tolist()))
    h = np.array(c.calculateInverseDynamics(arm, Q.tolist(), DQ.tolist(), [0.0] * len(Q)))
    return M, h


def _model(text: str) -> RobotModel:
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(text)
    return RobotModel(f.name, "ee", friction=0.0)


def _built(sim: dict):
    """(world M, world h, the controller's model terms, the world's perturbation,
    world friction, the controller model's friction) of a params file's build."""
    s, _, ctl, _ = build(_cfg(sim))
    try:
        M, h = _world_terms(s.world)
        return (
            M,
            h,
            ctl.model.evaluate(Q, np.zeros(4)),
            s.world.perturbation,
            s.world.friction.copy(),
            ctl.model.friction.copy(),
        )
    finally:
        s.world.close()


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_perturbation_changes_the_simulated_arm_and_not_the_controllers_model(kind):
    sim = {"perturb.seed": SEED, **KINDS[kind]}
    M, h, ctl_terms, p, _, _ = _built(sim)
    text = PLANAR_URDF.read_text()
    drawn = sample(
        text,
        SEED,
        sim["perturb.mass_rel"],
        sim["perturb.inertia_rel"],
        sim.get("perturb.com_shift_m", 0.0),
    )
    assert p == drawn
    perturbed = _model(perturbed_urdf(text, drawn)).evaluate(Q, DQ)
    nominal = _model(text).evaluate(Q, DQ)
    # the simulated arm is the perturbed URDF's (pybullet and Pinocchio agree to ~1e-7)
    np.testing.assert_allclose(M, perturbed.M, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(h, perturbed.h, rtol=1e-6, atol=1e-9)
    # ... which is not the nominal arm
    assert np.abs(M - nominal.M).max() > 1e-3
    # the controller's model is the nominal arm, exactly
    np.testing.assert_array_equal(ctl_terms.M, _model(text).evaluate(Q, np.zeros(4)).M)


def test_a_seed_of_0_is_the_nominal_world_exactly():
    M0, h0, _, p0, _, _ = _built({})
    M, h, _, p, _, _ = _built(
        {
            "perturb.seed": 0,
            "perturb.mass_rel": 0.5,
            "perturb.inertia_rel": 0.5,
            "perturb.com_shift_m": 0.05,
        }
    )
    assert p is None and p0 is None
    np.testing.assert_array_equal(M, M0)
    np.testing.assert_array_equal(h, h0)
    nominal = _model(PLANAR_URDF.read_text()).evaluate(Q, DQ)
    np.testing.assert_allclose(M, nominal.M, rtol=1e-6, atol=1e-9)


def test_the_same_seed_gives_the_same_world_and_another_seed_another():
    sim = {"perturb.seed": 11, "perturb.com_shift_m": 0.01}
    a, b = _built(sim), _built(sim)
    c = _built({**sim, "perturb.seed": 12})
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert np.abs(a[0] - c[0]).max() > 1e-4


def test_friction_scale_changes_the_simulated_friction_and_not_the_controllers():
    _, _, _, _, f_sim, f_ctl = _built({"perturb.friction_scale": 1.5})
    np.testing.assert_array_equal(f_sim, np.full(4, 15.0))
    np.testing.assert_array_equal(f_ctl, np.full(4, 10.0))
    _, _, _, _, f_nominal, _ = _built({})
    np.testing.assert_array_equal(f_nominal, f_ctl)


@pytest.mark.parametrize(
    "sim, words",
    [
        ({"perturb.seed": -1}, "'perturb.seed': must be in"),
        ({"perturb.mass_rel": 1.5}, "'perturb.mass_rel': must be in"),
        ({"perturb.friction_scale": -0.5}, "'perturb.friction_scale': must be in"),
        ({"perturb.seed": 1.0}, "'perturb.seed': wrong type"),
    ],
)
def test_a_bad_perturbation_is_refused_naming_its_parameter(sim, words):
    with pytest.raises(ParameterConfigError, match=words):
        build(_cfg(sim))


METRICS = (
    "crank_tracking_max_deg",
    "crank_tracking_rms_deg",
    "joint_excursion_deg",
    "peak_torque_nm",
)


def _numbers(tmp_path, name: str, sim: dict | None) -> dict:
    m = run(
        out=tmp_path / name,
        transport="inproc",
        mode="ric",
        duration=1.0,
        params={"ric_sim": sim} if sim else None,
    )
    return {k: m[k] for k in METRICS}


def test_a_lockstep_run_with_a_perturbation_differs_from_the_nominal_and_repeats(tmp_path):
    nominal = _numbers(tmp_path, "nominal", None)
    sim = {"perturb.seed": 3, "perturb.com_shift_m": 0.01, "perturb.friction_scale": 1.3}
    once = _numbers(tmp_path, "once", sim)
    twice = _numbers(tmp_path, "twice", sim)
    assert once == twice
    assert once["crank_tracking_max_deg"] != nominal["crank_tracking_max_deg"]
    assert once["joint_excursion_deg"] != nominal["joint_excursion_deg"]


@pytest.mark.parametrize(
    "field, value",
    [
        ("perturb_seed", -3),
        ("perturb_seed", 2.0),
        ("perturb_mass_rel", 1.0),
        ("perturb_inertia_rel", float("nan")),
        ("perturb_com_shift_m", -0.01),
        ("friction_scale", float("inf")),
    ],
)
def test_the_world_refuses_a_bad_perturbation_naming_its_field(field, value):
    """The world's own checks, for a caller that builds a WorldConfig without the node."""
    from ric_sim.world import CrankWorld, WorldConfig

    with pytest.raises(ValueError, match=f"world parameter {field}: "):
        CrankWorld(WorldConfig(urdf_path=str(PLANAR_URDF), **{field: value}))


def test_initial_posture_noise_moves_the_start_along_the_self_motion_only():
    sim = {
        "perturb.seed": 3,
        "perturb.mass_rel": 0.0,
        "perturb.inertia_rel": 0.0,
        "perturb.initial_posture_std_deg": 5.0,
    }
    s0, _, _, _ = build(_cfg({}))
    s, _, ctl, ctl_p = build(_cfg(sim))
    s2, _, _, _ = build(_cfg(sim))
    try:
        q_nominal, q = s0.world.state().q, s.world.state().q
        # the arm starts elsewhere, by a few degrees ...
        assert 0.5 < np.rad2deg(np.abs(q - q_nominal)).max() < 20.0
        # ... with its end-effector (so the crank's handle) where the nominal start puts it
        np.testing.assert_allclose(s.world.ee_position(), s0.world.ee_position(), atol=1e-10)
        np.testing.assert_array_equal(s.world.crank_centre, s0.world.crank_centre)
        # the same draw twice; and the controller's desired posture is still the nominal one
        np.testing.assert_array_equal(s2.world.state().q, q)
        np.testing.assert_allclose(ctl.q0, q_nominal, atol=1e-12)
        # a reset goes back to the perturbed start, not the nominal one
        s.world.step(np.ones(4), 20)
        np.testing.assert_array_equal(s.world.reset().q, q)
    finally:
        for x in (s0, s, s2):
            x.world.close()


def test_initial_posture_noise_without_a_seed_is_refused():
    with pytest.raises(
        ParameterConfigError,
        match="'perturb.initial_posture_std_deg': is drawn from the perturbation seed",
    ):
        build(_cfg({"perturb.initial_posture_std_deg": 2.0}))


def test_a_lockstep_run_from_a_noisy_posture_differs_and_repeats(tmp_path):
    sim = {
        "perturb.seed": 3,
        "perturb.mass_rel": 0.0,
        "perturb.inertia_rel": 0.0,
        "perturb.initial_posture_std_deg": 3.0,
    }
    nominal = _numbers(tmp_path, "nominal", None)
    once, twice = _numbers(tmp_path, "once", sim), _numbers(tmp_path, "twice", sim)
    assert once == twice
    assert once["joint_excursion_deg"] != nominal["joint_excursion_deg"]


def test_a_perturbed_ros_run_is_the_perturbed_inproc_run(tmp_path):
    """Both transports build the world from the same params: over ROS (the simulator
    node's params file) the perturbed run gives the in-process run's numbers."""
    sim = {
        "perturb.seed": 3,
        "perturb.com_shift_m": 0.01,
        "perturb.friction_scale": 1.3,
        "perturb.initial_posture_std_deg": 3.0,
    }
    kwargs = {"mode": "ric", "duration": 0.5, "params": {"ric_sim": sim}}
    ros = run(out=tmp_path / "ros", transport="ros", **kwargs)
    inproc = run(out=tmp_path / "inproc", transport="inproc", **kwargs)
    assert ros["parameters"]["ric_sim"]["perturb.seed"] == 3
    assert {k: ros[k] for k in METRICS} == {k: inproc[k] for k in METRICS}
    nominal = run(out=tmp_path / "nominal", transport="inproc", mode="ric", duration=0.5)
    assert inproc["joint_excursion_deg"] != nominal["joint_excursion_deg"]
