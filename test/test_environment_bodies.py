"""The environments of the simulator's world (ric_sim.environment_bodies), each built from
its folder around the paper's arm in a bare pybullet client: every folder on disk adds the
bodies and constraints of its kind; the crank's geometry, angle and reset against hand
calculations; the wall's face against pybullet's distance query."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import PLANAR_URDF

from ric_sim import environment as folders
from ric_sim.arm import Arm
from ric_sim.bullet import GRAVITY, bullet_client, pybullet
from ric_sim.environment_bodies import (
    KINDS,
    CrankEnvironment,
    WallEnvironment,
    build_environment,
)
from ric_sim.world import WorldState
from ric_sim.world_config import ERR_CONFIG, WorldConfig

# What each kind adds to the arm's body: (bodies, constraints).
ADDS = {"crank": (1, 1), "free": (0, 0), "wall": (1, 0)}


@pytest.fixture
def client():
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    c.setGravity(*GRAVITY)  # as the world sets its client
    c.setTimeStep(WorldConfig.time_step)
    c.setPhysicsEngineParameter(numSolverIterations=WorldConfig.solver_iterations)
    yield c
    c.disconnect()


def built(client, name: str, **kwargs):
    cfg = WorldConfig(str(PLANAR_URDF), **kwargs)
    arm = Arm(client, cfg)
    return arm, build_environment(name, client, arm, cfg)


def test_every_kind_a_folder_may_name_has_its_class():
    assert set(KINDS) == set(folders.ENVIRONMENT_KINDS) == set(ADDS)


@pytest.mark.parametrize("name", folders.environment_names())
def test_every_environment_folder_adds_the_bodies_of_its_kind(client, name):
    kind = folders.load_environment(name).kind
    arm, env = built(client, name)
    assert isinstance(env, KINDS[kind]) and env.folder.name == name
    assert (client.getNumBodies() - 1, client.getNumConstraints()) == ADDS[kind]
    for _ in range(3):  # and it steps
        env.substep(0.0)
        client.stepSimulation()
    assert np.all(np.isfinite(arm.ee_position()))


def test_the_crank_starts_at_pi_and_its_handle_stays_on_its_circle(client):
    """Centre: the initial end-effector + (r, 0) (r = 0.12 m); the handle at
    centre + r (cos φ, sin φ) as the crank turns (φ read into a state); a reset puts φ
    back at the end-effector's polar angle."""
    r = 0.12
    arm, env = built(client, "crank", crank_radius=r)
    assert isinstance(env, CrankEnvironment)
    np.testing.assert_array_equal(env.crank_centre, arm.p_start[:2] + [r, 0.0])
    s = WorldState(0.0, arm.q0, arm.q0, arm.q0)
    env.measure(s)
    assert s.crank_angle == pytest.approx(math.pi, abs=1e-12) and s.crank_velocity == 0.0
    np.testing.assert_allclose(env.handle_position(), arm.ee_position(), atol=1e-12)
    for _ in range(800):
        env.substep(0.5)
        client.stepSimulation()
    env.measure(s)
    assert s.crank_angle > math.pi + math.radians(10) and s.crank_velocity > 0
    phi = s.crank_angle
    circle = env.crank_centre + r * np.array([math.cos(phi), math.sin(phi)])
    np.testing.assert_allclose(env.handle_position()[:2], circle, atol=1e-9)
    assert np.linalg.norm(arm.ee_position() - env.handle_position()) < 1e-4  # the chain holds
    arm.reset()
    env.reset()
    env.measure(s)
    assert s.crank_angle == pytest.approx(math.pi, abs=1e-12) and s.crank_velocity == 0.0


def test_a_crank_centre_off_the_radius_is_refused(client):
    with pytest.raises(ValueError) as exc:
        built(client, "crank", crank_centre=(0.0, 0.0))
    assert str(exc.value).startswith("world parameter crank_centre: the initial end-effector is")


def test_the_walls_face_passes_through_its_point_facing_its_normal(client):
    """A 10 mm ball 0.1 m out along a tilted normal (and 0.2 m along the face) is 0.09 m
    from the wall by pybullet's distance query; pushed behind the point it is inside."""
    point = np.array([0.9, 0.8, 0.1])
    n = np.array([-1.0, -1.0, 0.5]) / 1.5
    arm, env = built(client, "wall", wall_point=tuple(point), wall_normal=tuple(2 * n))
    assert isinstance(env, WallEnvironment)
    np.testing.assert_allclose(env.wall_normal, n, atol=1e-15)
    along = np.cross(n, [0.0, 0.0, 1.0])
    along /= np.linalg.norm(along)
    shape = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=0.01)
    for out, expected in ((0.1, 0.09), (-0.005, -0.015)):
        ball = client.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            basePosition=(point + out * n + 0.2 * along).tolist(),
        )
        client.performCollisionDetection()
        (closest,) = client.getClosestPoints(ball, env.wall, 1.0)
        assert closest[8] == pytest.approx(expected, abs=1e-6)


def test_an_environment_without_a_folder_is_refused_naming_the_parameter(client):
    arm = Arm(client, WorldConfig(str(PLANAR_URDF)))
    with pytest.raises(ValueError) as exc:
        build_environment("moon", client, arm, WorldConfig(str(PLANAR_URDF)))
    reason = str(exc.value).removeprefix(ERR_CONFIG.format(name="environment", reason=""))
    assert reason.startswith("environment folder ") and reason.endswith("no environment.yaml")


def test_a_crank_given_no_radius_or_inertia_is_the_one_its_folders_urdf_is(client):
    """The folder's crank.urdf loaded as it is (pybullet's handle offset and inertia)
    against the crank a world given neither builds, and one given both."""
    folder = folders.load_environment("crank")
    raw = client.loadURDF(folder.urdf, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    radius = np.linalg.norm(client.getLinkState(raw, 1, computeForwardKinematics=True)[4])
    inertia = client.getDynamicsInfo(raw, 0)[2]
    client.removeBody(raw)
    for given, expected in (((None, None), (radius, inertia[2])), ((0.2, 4e-3), (0.2, 4e-3))):
        c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        try:
            _, env = built(c, "crank", crank_radius=given[0], crank_inertia=given[1])
            assert isinstance(env, CrankEnvironment)
            handle = env.handle_position()[:2] - env.crank_centre
            # (single precision: how pybullet reports the raw file's handle offset)
            assert np.linalg.norm(handle) == pytest.approx(expected[0], abs=1e-7)
            assert c.getDynamicsInfo(env.crank, 0)[2] == pytest.approx((expected[1],) * 3)
        finally:
            c.disconnect()
