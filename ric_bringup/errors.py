"""Why a run did not complete: the errors `ric run` and its Python API raise."""

from __future__ import annotations

import signal
from pathlib import Path


class RunError(RuntimeError):
    """The run could not be completed; the message says why."""


class NodeCrashed(RunError):
    """A node process exited while the run needed it."""

    def __init__(self, node: str, returncode: int, log: Path, sim_time: float) -> None:
        how = (
            f"killed by {signal.Signals(-returncode).name}"
            if returncode < 0
            else f"exit status {returncode}"
        )
        super().__init__(
            f"{node} stopped unexpectedly ({how}) at t = {sim_time:.3f} s; its log: {log}"
        )
        self.node = node
        self.returncode = returncode


class Interrupted(RunError):
    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum
