"""Orchestration of the RIC experiment: ``run`` starts the nodes, collects and measures.

from ric_bringup import run
metrics = run(mode="ric", lockstep=True)
"""


def run(*args, **kwargs):
    """See :func:`ric_bringup.analysis.run_metrics.run`."""
    from .analysis.run_metrics import run as _run

    return _run(*args, **kwargs)
