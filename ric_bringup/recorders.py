"""What records a run: its rosbag2 bag with the arm's transforms, and the live view."""

from __future__ import annotations

from pathlib import Path

from .config import node_params


def make_recorder(cfg: dict, folder: Path, record: dict, foxglove=None):
    """(recorder, live view or None) of a run: its rosbag2 bag in ``folder`` with the arm's
    and the crank's transforms (from the params file ``cfg``) and ``record`` as metadata;
    with ``foxglove`` (host, port), a Foxglove server fed the same. Both transports use it,
    so a ROS run and an in-process run record alike."""
    from .bag import BagRecorder, Fanout
    from .transforms import TransformRecorder, scene_from_params, tree_from_params

    sim = node_params(cfg, "ric_sim")
    urdf, _ = scene_from_params(sim)  # the URDF text, the probe included
    tree = tree_from_params(sim)
    recorder = TransformRecorder(BagRecorder(folder, {**record, "params": cfg}), tree)
    if foxglove is None:
        return recorder, None
    from .foxglove_view import FoxgloveView

    view = FoxgloveView(tree, urdf, *foxglove)
    return Fanout(recorder, view), view
