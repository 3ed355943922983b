"""The live /tf and /tf_static of a running ``ric run``, read as a ROS user's tools read
them (a subscription and the graph API): their type and its hash, /tf_static's
durability, and the transforms chained into the end-effector's pose and the crank handle's
position, against the controller's model (Pinocchio) and the simulator (pybullet)."""

from __future__ import annotations

import numpy as np
import pytest

import ric_msgs_py as contract
from ric_bringup.analysis.run_metrics import run
from ric_bringup.config import node_params
from ric_bringup.record.live_tf import tf_available
from ric_bringup.running.orchestrator import prepare_config
from ric_bringup.running.run_config import resolve


@pytest.fixture(autouse=True)
def _tf2_msgs_built():
    """make venv builds tf2_msgs (interfaces/build.sh): without it these tests fail, they
    are not skipped, so that an install that lost it cannot pass."""
    assert tf_available(), "tf2_msgs is not installed: make venv builds it (interfaces/build.sh)"


# Jazzy's tf2_msgs/msg/TFMessage: what any ROS 2 Jazzy node expects on /tf
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def _transforms(msgs):
    """(parent, child, translation (3,), quaternion (4,) x, y, z, w) of TransformStamped."""
    from ric_state_publisher.core import Transform

    out = []
    for ts in msgs:
        t, r = ts.transform.translation, ts.transform.rotation
        out.append(
            Transform(
                ts.header.frame_id,
                ts.child_frame_id,
                np.array([t.x, t.y, t.z]),
                np.array([r.x, r.y, r.z, r.w]),
            )
        )
    return out


def _listen(system, got):
    """Subscribe the run's monitor node (spun by the run) to /tf, /tf_static and
    /joint_states; the graph's view of /tf and /tf_static is taken while the run goes on."""
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage

    from ric_state_publisher.node import TF_QOS, TF_STATIC_QOS

    node = system.monitor.node
    got["node"] = node
    tf = node.create_subscription(TFMessage, "/tf", got["tf"].append, TF_QOS)
    static = node.create_subscription(TFMessage, "/tf_static", got["static"].append, TF_STATIC_QOS)
    states = node.create_subscription(
        JointState, "/joint_states", got["states"].append, contract.RECORD_QOS
    )
    task = node.create_subscription(
        JointState,
        contract.CONTROLLER_TOPICS["task_state"],
        got["task"].append,
        contract.RECORD_QOS,
    )
    from geometry_msgs.msg import WrenchStamped

    for topic in (contract.WRENCH, contract.CONTROLLER_TOPICS["force"]):
        node.create_subscription(
            WrenchStamped,
            topic,
            lambda m, t=topic: got["wrench_frames"].add((t, m.header.frame_id)),
            10,
        )
    # called before t = 0 (the simulator holds): the run starts once this listener is
    # matched to the state publisher, the simulator and the controller, so that a short run
    # on a loaded machine is not over before it hears them (it once heard no /tf of a 0.6 s
    # run, and once 3 of its task states)
    import time

    end = time.monotonic() + 30.0
    while any(s.get_publisher_count() < 1 for s in (tf, static, states, task)):
        if time.monotonic() > end:
            raise AssertionError(
                "the listener matched no publisher of /tf, /joint_states or the task state"
            )
        time.sleep(0.02)


def _graph(got):
    node = got["node"]
    for topic in ("/tf", "/tf_static"):
        known = got["info"].get(topic)
        # a publisher's node name arrives after the publisher itself: ask again until then
        if not known or any(i.node_name == "_NODE_NAME_UNKNOWN_" for i in known):
            got["info"][topic] = node.get_publishers_info_by_topic(topic)


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.parametrize("scenario", ["paper", "iiwa_circle", "panda_circle"])
def test_live_tf_chains_to_the_models_end_effector_and_the_simulators_crank(scenario, tmp_path):
    import pinocchio as pin

    from ric_msgs_py import robot
    from ric_state_publisher.core import chain, quat_rotate

    got = {"tf": [], "static": [], "states": [], "task": [], "wrench_frames": set(), "info": {}}
    m = run(
        scenario=scenario,
        duration=0.6,
        out=tmp_path,
        on_ready=lambda s: _listen(s, got),
        progress=lambda *a: _graph(got),
    )
    assert m["healthy"], m["health_problems"]

    # the graph: both topics of Jazzy's TFMessage, by the state publisher; static latched
    for topic in ("/tf", "/tf_static"):
        (info,) = got["info"][topic]
        assert info.node_name == "ric_state_publisher"
        assert info.topic_type == TF_TYPE
        assert str(info.topic_type_hash) == TF_HASH
    from rclpy.qos import DurabilityPolicy

    assert got["info"]["/tf_static"][0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL

    cfg = prepare_config(None, None, True, None, scenario)
    sim = node_params(cfg, contract.SIM_NODE)
    shared = {s.name: s.default for s in robot.SHARED_PARAMS}
    text = robot.robot_text({**shared, **{k: v for k, v in sim.items() if k in shared}})
    ee = sim.get("ee_link", "ee")
    model = pin.buildModelFromXML(text)
    data = model.createData()

    # the last one: sent again once the simulator's crank centre was known
    fixed = _transforms(got["static"][-1].transforms)
    states = {_stamp(s): s for s in got["states"]}
    # the arm's (and crank's) transforms; the target comes in messages of its own
    # (only transforms of states this listener heard, matched before t = 0)
    joint_msgs = [
        m
        for m in got["tf"]
        if m.transforms[0].child_frame_id != "target" and _stamp(m.transforms[0]) in states
    ]
    assert len(joint_msgs) >= 10  # 0.6 s of states at 50 transforms a second
    worst_ee = worst_handle = worst_pybullet = 0.0
    world = None
    if sim.get("environment", "crank") == "crank":
        from ric_sim.node_params import world_from_params

        world = world_from_params({**shared, **{s.name: s.default for s in _sim_specs()}, **sim})
    try:
        for msg in joint_msgs:
            stamp = _stamp(msg.transforms[0])
            state = states[stamp]
            q = pin.neutral(model)
            for name, value in zip(state.name, state.position):
                if model.existJointName(name):
                    jid = model.getJointId(name)
                    q[model.joints[jid].idx_q] = value
            pin.framesForwardKinematics(model, data, q)
            placement = data.oMf[model.getFrameId(ee)]
            tree = fixed + _transforms(msg.transforms)
            p, quat = chain(tree, ee, contract.WORLD_FRAME)
            worst_ee = max(worst_ee, float(np.abs(p - placement.translation).max()))
            # orientation: the chained rotation turns each axis as the model's does
            for k in range(3):
                axis = np.eye(3)[k]
                worst_ee = max(
                    worst_ee,
                    float(np.abs(quat_rotate(quat, axis) - placement.rotation[:, k]).max()),
                )
            if world is not None:
                angle = state.position[list(state.name).index(contract.CRANK_JOINT)]
                h, _ = chain(tree, "crank_handle", contract.WORLD_FRAME)
                # the simulator's crank: the centre it loaded the crank at, its radius, and
                # the crank joint's angle (the handle's polar angle about the centre)
                centre = np.array(world.client.getBasePositionAndOrientation(world.crank)[0])
                radius = float(sim["crank.radius"])
                handle = centre + radius * np.array([np.cos(angle), np.sin(angle), 0.0])
                worst_handle = max(worst_handle, float(np.abs(h - handle).max()))
                # pybullet's own link state of the handle: it reports link positions
                # rounded to single precision (a crank at the origin reports its handle
                # 6e-9 m off 0.15 m, float32(0.15); angles 1e-7 rad off), so it agrees to
                # that precision only
                world.client.resetJointState(world.crank, 0, angle, 0.0)
                worst_pybullet = max(
                    worst_pybullet, float(np.abs(h - world.handle_position()).max())
                )
    finally:
        if world is not None:
            world.close()
    print(f"{scenario}: {len(joint_msgs)} /tf messages, end-effector within {worst_ee:.2e}, "
          f"crank handle within {worst_handle:.2e} (pybullet's link state "
          f"{worst_pybullet:.2e})")  # fmt: skip
    assert worst_ee < 1e-9
    assert worst_handle < 1e-9
    assert worst_pybullet < 1e-7

    # the controller's live target: task -> target where the task state's targets put it
    tasks = {_stamp(t): t for t in got["task"]}
    targets = [
        m
        for m in got["tf"]
        if m.transforms[0].child_frame_id == "target" and _stamp(m.transforms[0]) in tasks
    ]
    assert len(targets) >= 10
    worst_target = 0.0
    for msg in targets:
        x_d = dict(
            zip(tasks[_stamp(msg.transforms[0])].name, tasks[_stamp(msg.transforms[0])].position)
        )
        p, _ = chain(fixed + _transforms(msg.transforms), "target", contract.WORLD_FRAME)
        if "phi_d" in x_d:  # polar: about the crank's centre
            c = _transforms(
                [t for t in got["static"][-1].transforms if t.child_frame_id == "crank"]
            )[0]
            want = c.translation + x_d["r_d"] * np.array(
                [np.cos(x_d["phi_d"]), np.sin(x_d["phi_d"]), 0]
            )
        else:
            want = np.array([x_d["x_d"], x_d["y_d"], x_d["z_d"]])
        worst_target = max(worst_target, float(np.abs(p - want).max()))
    assert worst_target < 1e-12
    # the animation draws the arm from the recorded /tf: where the model puts its joints
    from ric_bringup.analysis.metrics import Kinematics
    from ric_bringup.analysis.plots import load_run

    drawn = load_run(tmp_path)
    kin = Kinematics(drawn["ctl"], drawn["series"]["joint_names"])
    s = drawn["series"]
    rows = np.searchsorted(s["state_t"], drawn["tf"]["state_t"])
    assert np.allclose(s["state_t"][rows], drawn["tf"]["state_t"], atol=1e-12, rtol=0)
    # the base, every joint's origin, then ee
    every = kin.chain(s["q"][rows], kin.shared["ee_link"])
    drawn_points = drawn["tf"]["points"]  # the base, the joints to the tip, then ee
    n = drawn_points.shape[1] - 1  # (the model's joints are depth first: the path's first)
    want_points = np.concatenate([every[:, :n], every[:, -1:]], axis=1)
    assert drawn_points.shape == want_points.shape
    assert n - 1 == {"paper": 4, "iiwa_circle": 7, "panda_circle": 7}[scenario]  # the joints
    assert np.abs(drawn_points - want_points).max() < 1e-9
    # every wrench is stamped in a frame of the tree
    frames = {t.child for t in fixed} | {t.parent for t in fixed}
    frames |= {t.child for m in got["tf"] for t in _transforms(m.transforms)}
    assert {f for _, f in got["wrench_frames"]} <= frames, got["wrench_frames"]
    assert {t for t, _ in got["wrench_frames"]} == {
        contract.WRENCH,
        contract.CONTROLLER_TOPICS["force"],
    }


def _sim_specs():
    from ric_sim.node_params import SIM_PARAMS

    return SIM_PARAMS


def test_the_wall_frame_is_the_simulated_walls_surface():
    """``wall``: origin on the surface point, z along the outward normal, as the simulator
    turns its box (the box's centre lies half its thickness behind the surface)."""
    from ric_bringup.record.live_tf import state_publisher_params
    from ric_msgs_py import robot
    from ric_sim.node_params import SIM_PARAMS, world_from_params
    from ric_sim.world import WALL_HALF_EXTENTS
    from ric_state_publisher.core import quat_rotate

    cfg = prepare_config(None, None, True, None, "iiwa_wall")
    extra = state_publisher_params(resolve(cfg))["extra_static"]
    k = extra.index("wall")
    name, parent, *v = extra[k : k + 9]
    assert parent == "world"
    v = np.array([float(x) for x in v])
    sim = node_params(cfg, contract.SIM_NODE)
    shared = {s.name: s.default for s in robot.SHARED_PARAMS}
    world = world_from_params({**shared, **{s.name: s.default for s in SIM_PARAMS}, **sim})
    try:
        box_p, box_q = world.client.getBasePositionAndOrientation(world.wall)
        normal = quat_rotate(np.array(box_q), np.array([0.0, 0.0, 1.0]))
        surface = np.array(box_p) + WALL_HALF_EXTENTS[2] * normal
    finally:
        world.close()
    z_axis = quat_rotate(v[3:], np.array([0.0, 0.0, 1.0]))
    # pybullet keeps the box's pose in single precision (see the crank above)
    assert np.abs(z_axis - normal).max() < 1e-7
    assert np.abs(v[:3] - surface).max() < 1e-7
