"""Orchestration of the RIC experiment: ``run`` starts the nodes, collects and measures.

from ric_bringup import run
metrics = run(mode="ric", lockstep=True)
"""


def run(*args, **kwargs):
    """See :func:`ric_bringup.running.orchestrator.run`."""
    from .running.orchestrator import run as _run

    return _run(*args, **kwargs)
