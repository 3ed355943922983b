"""Forward kinematics of a recorded run's arm from its joint states, through the
controller's model (:class:`ric_controller.model.RobotModel`): :class:`Kinematics`, and
the polylines that draw its tree (:func:`tree_polylines`)."""

from __future__ import annotations

import numpy as np


def shared_params(params: dict) -> dict:
    """The shared parameters (ric_msgs_py.robot.SHARED_PARAMS) a node's ``params`` hold,
    defaults where they do not."""
    from ric_msgs_py.robot import SHARED_PARAMS

    return {s.name: params.get(s.name, s.default) for s in SHARED_PARAMS}


class Kinematics:
    """Forward kinematics of the run's arm as both nodes load it (ric_msgs_py.robot's
    robot_text: the URDF, its probe), from recorded joint states by name, through the
    controller's model (:class:`ric_controller.model.RobotModel`, every movable joint of
    the URDF kept).

    Args:
        params: a node's parameters (the shared ones are read: urdf_path, ee_link, probe.*).
        joint_names: the names of the recorded /joint_states (controlled and held joints);
            every other joint of the URDF stays at 0 clipped into its limits.
    """

    def __init__(self, params: dict, joint_names: list[str]) -> None:
        from ric_controller.model import RobotModel
        from ric_msgs_py.robot import robot_text

        self.shared = shared_params(params)
        # friction and gravity do not enter the kinematics
        self.robot = RobotModel(
            robot_text(self.shared), ee_frame=self.shared["ee_link"], friction=0.0
        )
        self.model = self.robot.model
        index = {n: k for k, n in enumerate(self.robot.joint_names)}
        # (row index, model index) of each recorded joint the model has
        self._named = [(i, index[n]) for i, n in enumerate(joint_names) if n in index]
        # a joint nobody records: 0 clipped into its limits (as the simulator holds it)
        self._rest = np.clip(0.0, self.robot.lower_limits, self.robot.upper_limits)

    def angles(self, row: np.ndarray) -> np.ndarray:
        """The model's joint angles (m,) [rad] of one recorded row of positions (n,), by
        name; a joint the row does not name at its rest (0 clipped into its limits)."""
        q = self._rest.copy()
        for i, k in self._named:
            q[k] = row[i]
        return q

    def frames(self, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """(positions (K, 3) [m], rotations (K, 3, 3)) of the link ``frame`` in the world
        (the URDF root) at every row of the recorded positions ``q`` (K, n)."""
        if frame not in self.robot.link_names:
            raise ValueError(f"the URDF has no link {frame!r}")
        p, R = np.zeros((len(q), 3)), np.zeros((len(q), 3, 3))
        for k, row in enumerate(q):
            R[k], p[k] = self.robot.link_placement(self.angles(row), frame)
        return p, R

    def chain(self, q: np.ndarray, frame: str) -> np.ndarray:
        """The arm's points (K, n_joints + 2, 3) [m], world frame, at every row of ``q``
        (K, n): the base (the URDF root's origin), every joint's origin in the model's
        order, then the link ``frame``'s origin; :meth:`branches` says which points are
        joined."""
        robot = self.robot
        n = robot.m + 1  # the model's joints, the universe (the base) included
        out = np.zeros((len(q), n + 1, 3))
        for k, row in enumerate(q):
            out[k, 1:n] = robot.joint_origins(self.angles(row))
            _, out[k, -1] = robot.link_placement(self.angles(row), frame)
        return out

    def branches(self, frame: str) -> list[list[int]]:
        """The polylines that draw the tree of :meth:`chain`'s points (indices into them):
        from the base along each joint's first child, and a new polyline from a joint to
        each other child (another arm, a finger); ``frame`` hangs from its joint."""
        model = self.model
        ee = model.njoints
        parent = {j: int(model.parents[j]) for j in range(1, model.njoints)}
        parent[ee] = int(model.frames[model.getFrameId(frame)].parentJoint)
        return tree_polylines(parent)


def tree_polylines(parent: dict[int, int], root: int = 0) -> list[list[int]]:
    """Polylines covering every edge of the tree {node: its parent} once: each starts at
    the root or at a branching node and follows first children (in node order) down to a
    leaf. A chain is one polyline."""
    children: dict[int, list[int]] = {}
    for node in sorted(parent):
        children.setdefault(parent[node], []).append(node)
    lines, starts = [], [(root, c) for c in children.get(root, [])]
    while starts:
        a, b = starts.pop(0)
        line = [a, b]
        while children.get(line[-1]):
            first, *others = children[line[-1]]
            starts += [(line[-1], c) for c in others]
            line.append(first)
        lines.append(line)
    return lines
