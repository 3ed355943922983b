"""Model error: a perturbed URDF changes the arm's dynamics by exactly the perturbation, as
Pinocchio and pybullet both compute it, and leaves the kinematics alone."""

from __future__ import annotations

import tempfile

import numpy as np
import pytest
from conftest import PLANAR_URDF

from ric_controller.model import RobotModel
from ric_sim.perturb import Perturbation, massive_links, perturbed_urdf, sample

Q = np.deg2rad([90.0, 30.0, -110.0, -40.0])
DQ = np.array([0.3, -0.5, 0.8, 0.1])


def _model(text: str) -> RobotModel:
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(text)
    return RobotModel(f.name, "ee", friction=0.0)


def test_scaling_every_mass_and_inertia_by_k_scales_M_and_h_by_k():
    text = PLANAR_URDF.read_text()
    links = massive_links(text)
    assert links == ["link1", "link2", "link3", "link4"]
    k = 1.37
    p = Perturbation(mass_scale=dict.fromkeys(links, k), inertia_scale=dict.fromkeys(links, k))
    a, b = _model(text).evaluate(Q, DQ), _model(perturbed_urdf(text, p)).evaluate(Q, DQ)
    np.testing.assert_allclose(b.M, k * a.M, rtol=1e-12)
    np.testing.assert_allclose(b.h, k * a.h, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(b.p, a.p)  # kinematics untouched


def test_a_centre_of_mass_shift_moves_only_the_dynamics():
    text = PLANAR_URDF.read_text()
    p = Perturbation(com_shift={"link2": (0.01, 0.0, 0.0)})
    a, b = _model(text).evaluate(Q, DQ), _model(perturbed_urdf(text, p)).evaluate(Q, DQ)
    assert not np.allclose(a.M, b.M)
    np.testing.assert_array_equal(b.p, a.p)
    np.testing.assert_array_equal(b.J, a.J)


def test_the_simulator_sees_the_perturbation_and_pybullet_agrees_with_pinocchio():
    from ric_sim.world import CrankWorld, WorldConfig

    text = PLANAR_URDF.read_text()
    p = sample(text, seed=7, mass_rel=0.1, inertia_rel=0.1, com_shift_m=0.005)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(perturbed_urdf(text, p))
    world = CrankWorld(
        WorldConfig(f.name, ee_link="ee", q0=tuple(Q), friction=10.0, with_crank=False)
    )
    try:
        c, arm = world.client, world.arm
        M_bullet = np.array(c.calculateMassMatrix(arm, Q.tolist()))
    finally:
        world.close()
    nominal, perturbed = _model(text).evaluate(Q, DQ), _model(perturbed_urdf(text, p))
    np.testing.assert_allclose(M_bullet, perturbed.evaluate(Q, DQ).M, rtol=1e-6, atol=1e-9)
    assert np.abs(M_bullet - nominal.M).max() > 1e-4  # the controller's model is now wrong


def test_samples_are_reproducible_and_bounded():
    text = PLANAR_URDF.read_text()
    a, b = sample(text, 3, 0.1, 0.2), sample(text, 3, 0.1, 0.2)
    assert a == b and a != sample(text, 4, 0.1, 0.2)
    assert all(0.9 <= k <= 1.1 for k in a.mass_scale.values())
    assert all(0.8 <= k <= 1.2 for k in a.inertia_scale.values())
    with pytest.raises(ValueError, match="mass_scale"):
        Perturbation(mass_scale={"link1": 0.0})
    with pytest.raises(ValueError, match="does not have"):
        perturbed_urdf(text, Perturbation(mass_scale={"nope": 1.1}))
