"""The simulator's disturbance (ric_sim.disturbance) on a 2 kg cart sliding along x without
gravity in a bare pybullet client: its window of physics steps from start and duration,
and the impulse F T / m it gives the cart, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from ric_sim.bullet import bullet_client, load_urdf_text, pybullet
from ric_sim.disturbance import ZERO3, Disturbance
from ric_sim.world_config import ERR_CONFIG, WorldConfig

CART_MASS = 2.0
CART_URDF = f"""<robot name="slider">
  <link name="rail"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="rail"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="-10" upper="10" effort="0" velocity="100"/></joint>
  <link name="cart"><inertial><origin xyz="0 0 0"/><mass value="{CART_MASS}"/>
    <inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"""
DT = 0.001


@pytest.fixture
def cart():
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    c.setTimeStep(DT)  # no gravity: the push alone moves the cart
    body = load_urdf_text(c, CART_URDF, "ric-test-", useFixedBase=True)
    c.setJointMotorControl2(body, 0, pybullet.VELOCITY_CONTROL, force=0.0)  # free slide
    c.changeDynamics(body, 0, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
    yield c, body
    c.disconnect()


def config(**kwargs) -> WorldConfig:
    return WorldConfig("unused.urdf", time_step=DT, disturbance_link="cart", **kwargs)


def test_the_window_is_the_steps_of_start_and_duration(cart):
    c, body = cart
    d = Disturbance(
        c._client,
        body,
        {"cart": 0},
        config(
            disturbance_force=(3.0, 0.0, 0.0), disturbance_start=0.005, disturbance_duration=0.010
        ),
    )
    pushed = [k for k in range(30) if d.force_at(k) is not ZERO3]
    assert pushed == list(range(5, 15))
    np.testing.assert_array_equal(d.force_at(5), [3.0, 0.0, 0.0])


def test_the_push_gives_the_cart_the_impulse_of_its_force(cart):
    """3 N along the rail (and 5 N across it, which the rail takes) for 10 steps of 1 ms:
    the cart's velocity is F_x T / m = 0.015 m/s, nothing before the window."""
    c, body = cart
    d = Disturbance(
        c._client,
        body,
        {"cart": 0},
        config(
            disturbance_force=(3.0, 5.0, 0.0), disturbance_start=0.005, disturbance_duration=0.010
        ),
    )
    speeds = []
    for k in range(20):
        d.apply(k)
        c.stepSimulation()
        speeds.append(c.getJointState(body, 0)[1])
    assert speeds[4] == 0.0
    assert speeds[19] == pytest.approx(3.0 * 0.010 / CART_MASS, rel=1e-9)
    assert speeds[19] == speeds[14]  # and nothing after it


def test_a_link_the_arm_lacks_is_refused_naming_the_links(cart):
    c, body = cart
    with pytest.raises(ValueError) as exc:
        Disturbance(c._client, body, {"cart": 0}, WorldConfig("x.urdf", disturbance_link="wheel"))
    assert str(exc.value) == ERR_CONFIG.format(
        name="disturbance_link", reason="the URDF has no movable link 'wheel'; links: ['cart']"
    )
