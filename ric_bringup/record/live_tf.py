"""The live transforms of a ``ric run``: the parameters of its state publisher node
(:mod:`ric_state_publisher`), which publishes /tf, /tf_static and /robot_description on
the run's ROS graph from the simulator's /joint_states.

What the tree holds: the arm's links from its URDF (the probe included, the frame its
F/T wrench is given in), ``world`` → the arm's root link (the simulator puts the arm's base
at the world's origin); in an environment of kind ``crank``, ``world`` → ``crank`` (its
centre, as the simulator has it) and ``crank`` → ``crank_handle`` (moving, from
``crank_joint``); in one of kind ``wall``, ``world`` → ``wall`` (on its surface, z along
its outward normal); the task's frame ``task`` (the crank's centre for the polar task,
else the world) and the controller's live target ``task`` → ``target`` (from
/ric_controller/task_state's targets).

In a namespace (``ric run --namespace left``) the node publishes /left/tf and
/left/tf_static (its topics are relative, as every node's of the run) and puts ``left/``
before every frame name (``frame_prefix``), so remapping them to /tf and /tf_static
(``-r /left/tf:=/tf``) joins several systems into one tree without a clash.
"""

from __future__ import annotations

import importlib.util
import math
import time

import numpy as np

import ric_msgs_py as contract

NODE = "ric_state_publisher"
CRANK, TASK, WALL = "crank", "task", "wall"
IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
WHY_NOT = (
    "no live /tf: tf2_msgs' type support is not installed in this environment "
    "(`make venv` builds it from interfaces/)"
)


def tf_available() -> bool:
    """Whether tf2_msgs' Python type support is installed (``make venv`` builds it)."""
    return importlib.util.find_spec("tf2_msgs") is not None


def frame_prefix(namespace: str) -> str:
    """``left/`` for the namespace ``/left``; "" for none."""
    ns = namespace.strip("/")
    return f"{ns}/" if ns else ""


def state_publisher_params(config, namespace: str = "", crank_centre=None) -> dict:
    """The state publisher's parameters for the run of the resolved configuration
    ``config`` (a :class:`ric_bringup.running.run_config.RunConfig`: the simulator's
    parameters decide the arm, the crank and the wall, as they decide the simulated world;
    the environment's kind, not its folder's name, decides which frames there are);
    ``crank_centre``: (x, y) of the crank as the simulator has it, if known (a live run
    sets it once the simulator is up, :func:`sync_crank`)."""
    from ric_sim.environment import environment_kind

    from .transforms import TF_RATE_HZ, scene_from_params

    sim = config.sim.as_dict()
    text, crank = scene_from_params(sim)
    task = config.controller["task"]
    params = {
        "use_sim_time": True,
        "robot_description": text,
        "publish_frequency": TF_RATE_HZ,
        "world_frame": contract.WORLD_FRAME,
        "frame_prefix": frame_prefix(namespace),
    }
    if crank is not None:  # (a params file cannot type an empty list: left out then)
        centre, radius, z = crank
        if crank_centre is not None:
            centre = crank_centre
        params["crank_circle"] = [float(centre[0]), float(centre[1]), float(z), float(radius)]
    # the task's frame: the crank's centre for the polar task, else the world
    task_parent = CRANK if task == "polar" and crank is not None else contract.WORLD_FRAME
    extra = [TASK, task_parent, *IDENTITY]
    if environment_kind(sim["environment"]) == "wall":
        extra += [WALL, contract.WORLD_FRAME, *wall_pose(sim["wall.point"], sim["wall.normal"])]
    params["extra_static"] = [repr(float(v)) if not isinstance(v, str) else v for v in extra]
    params["task_state_topic"] = contract.CONTROLLER_TOPICS["task_state"]
    return params


def wall_pose(point, normal) -> list[float]:
    """x, y, z, qx, qy, qz, qw of the wall's frame: origin ``point`` on its surface, z axis
    along its outward ``normal`` (the simulator's box is turned so)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    axis = np.cross([0.0, 0.0, 1.0], n)
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, n[2])
    axis = axis / s if s > 1e-12 else np.array([1.0, 0.0, 0.0])
    q = [*(axis * math.sin(angle / 2)), math.cos(angle / 2)]
    return [*map(float, point), *map(float, q)]


def _call(monitor, srv_type, name: str, request, timeout: float):
    client = monitor.node.create_client(srv_type, name)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f"{name} did not appear")
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            monitor.executor.spin_once(timeout_sec=0.01)
        if not future.done():
            raise RuntimeError(f"{name} did not answer")
        return future.result()
    finally:
        monitor.node.destroy_client(client)


def sync_crank(monitor, namespace: str = "", timeout: float = 10.0) -> bool:
    """Give the state publisher the crank centre the simulator uses (its ``crank.centre``,
    which it computes from its own kinematics when unset), so the ``crank`` and
    ``crank_handle`` frames are where the simulated crank is, not where this process's
    model puts it (pybullet's forward kinematics rounds to single precision, 1e-8 m).
    False when the run has no crank; RuntimeError when a node does not answer."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    ns = namespace.rstrip("/")
    got = _call(
        monitor,
        GetParameters,
        f"{ns}/{contract.SIM_NODE}/get_parameters",
        GetParameters.Request(names=["crank.centre", "crank.radius"]),
        timeout,
    )
    centre, radius = got.values
    if len(centre.double_array_value) != 2:
        return False
    mine = _call(
        monitor,
        GetParameters,
        f"{ns}/{NODE}/get_parameters",
        GetParameters.Request(names=["crank_circle"]),
        timeout,
    ).values[0]
    if len(mine.double_array_value) != 4:
        return False
    z = float(mine.double_array_value[2])
    value = ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY,
        double_array_value=[*map(float, centre.double_array_value), z, radius.double_value],
    )
    result = _call(
        monitor,
        SetParameters,
        f"{ns}/{NODE}/set_parameters",
        SetParameters.Request(parameters=[Parameter(name="crank_circle", value=value)]),
        timeout,
    )
    if not result.results[0].successful:
        raise RuntimeError(f"{NODE} refused the crank: {result.results[0].reason}")
    return True
