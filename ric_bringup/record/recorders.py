"""What records a run: its rosbag2 bag with the arm's transforms, and the live view."""

from __future__ import annotations

from pathlib import Path


def make_recorder(
    cfg: dict,
    config,
    folder: Path,
    record: dict,
    foxglove=None,
    live_tf: bool = False,
    namespace: str = "",
    crank_centre=None,
):
    """(recorder, live view or None) of a run: its rosbag2 bag in ``folder`` with ``record``
    and the params file ``cfg`` as metadata; with ``foxglove`` (host, port), a Foxglove
    server fed the same. Both transports use it, so a ROS run and an in-process run record
    alike. ``config``: the run's resolved configuration
    (:class:`ric_bringup.running.run_config.RunConfig`), which places the arm, the crank
    and the wall; None for a params file its nodes will refuse (they say why as they
    start): then the bag alone, no transforms and no view.

    Transforms: with ``live_tf`` (a ROS run whose state publisher runs) the run's monitor
    records the live /tf and /tf_static like any other topic; otherwise they are made here
    by the state publisher's own code from the states written (its parameters as
    :func:`~ric_bringup.record.live_tf.state_publisher_params` gives them, the crank at
    ``crank_centre`` (x, y) where the simulator has it). Either way the bag and the view get
    the same /tf: one source."""
    from ric_state_publisher.core import frames_from_values

    from .bag import BagRecorder, Fanout
    from .live_tf import state_publisher_params
    from .transforms import TransformRecorder, scene_from_params, tree_from_params

    bag = BagRecorder(folder, {**record, "params": cfg})
    if config is None:
        return bag, None
    sim = config.sim.as_dict()
    view = None
    sinks = bag
    if foxglove is not None:
        from .foxglove_view import FoxgloveView

        urdf, _ = scene_from_params(sim)  # the URDF text, the probe included
        view = FoxgloveView(tree_from_params(sim), urdf, *foxglove, frame_prefix=_prefix(namespace))
        sinks = Fanout(bag, view)
    if live_tf:
        return sinks, view
    params = state_publisher_params(config, namespace, crank_centre)
    return TransformRecorder(sinks, frames_from_values(params)), view


def _prefix(namespace: str) -> str:
    from .live_tf import frame_prefix

    return frame_prefix(namespace)
