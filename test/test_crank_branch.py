"""A crank more than half a turn behind its target: φ is continuous from the previous
measurement (a crank does not jump), so the law reads a lag and drives the crank forward,
where the branch nearest φ_d would read a lead and wind it back."""

import math

import numpy as np
import pytest
from conftest import PLANAR_URDF
from helpers import paper_gains

from ric_controller.law import ControlState, Target, compute_torque
from ric_controller.model import RobotModel
from ric_controller.task import PolarTask

Q0 = np.deg2rad([90.0, 30.0, -110.0, -40.0])
LAG = math.radians(200.0)


@pytest.fixture(scope="module")
def model():
    return RobotModel(PLANAR_URDF, friction=10.0)


@pytest.mark.parametrize("mode", ["conventional", "ric", "consistent"])
def test_a_crank_200_deg_behind_is_driven_forward(model, mode):
    p0 = model.evaluate(Q0, np.zeros(4)).p
    task = PolarTask(p0[:2] + np.array([0.15, 0.0]))  # φ(Q0) = π
    gains = paper_gains(mode)
    state = ControlState(Q0, np.zeros(4), np.zeros(3))
    target = Target(
        np.array([math.pi + LAG, 0.15]), np.zeros(2), np.zeros(2), Q0, np.zeros(4), np.zeros(4)
    )
    terms = model.evaluate(Q0, np.zeros(4))
    J_phi = task.evaluate(terms.p, terms.J, terms.dJ_dq, np.zeros(4)).J[0]

    # the previous measurement was φ = π (the crank has not moved since)
    cont = compute_torque(state, target, gains, model, task, np.array([math.pi, 0.15]))
    assert cont.x[0] == pytest.approx(math.pi, abs=1e-12)
    assert cont.dx[0] == pytest.approx(-LAG, abs=1e-12)
    # at rest the crank's angular acceleration is J_φ θ̈: forward, toward the target
    assert J_phi @ cont.ddq > 0.0

    # the previous measurement on the next turn (φ = 3π, a turn later): the same posture
    # is a lead of 160°, taken from there, so the branch follows the history, not φ_d
    ahead = compute_torque(state, target, gains, model, task, np.array([3 * math.pi, 0.15]))
    assert ahead.dx[0] == pytest.approx(2 * math.pi - LAG, abs=1e-12)
    assert J_phi @ ahead.ddq < 0.0

    # with no history (a single state) the branch nearest φ_d, as documented
    alone = compute_torque(state, target, gains, model, task)
    assert alone.dx[0] == pytest.approx(2 * math.pi - LAG, abs=1e-12)
