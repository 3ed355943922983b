"""Why a run did not complete: the errors `ric run` and its Python API raise."""

from __future__ import annotations

import signal
from pathlib import Path


class RunError(RuntimeError):
    """The run could not be completed; the message says why."""


class SetupRefused(RunError):
    """The run's set-up was refused before anything started (a parameter one of the
    nodes would refuse: a posture outside the limits, a mesh not found, a law without a
    null space); ``ric run`` exits 2."""


class NodeCrashed(RunError):
    """A node process exited while the run needed it."""

    def __init__(self, node: str, returncode: int, log: Path, sim_time: float) -> None:
        how = (
            f"killed by {signal.Signals(-returncode).name}"
            if returncode < 0
            else f"exit status {returncode}"
        )
        said = last_line(log)
        super().__init__(
            f"{node} stopped unexpectedly ({how}) at t = {sim_time:.3f} s"
            + (f", its last line: {said}" if said else "")
            + f"; its log: {log}"
        )
        self.node = node
        self.returncode = returncode


def last_line(log: Path, tail_bytes: int = 4096) -> str:
    """The last non-empty line of a node's log (where a node that refused to start says
    why), at most 300 characters; "" when there is none or no log."""
    try:
        with open(log, "rb") as f:
            f.seek(0, 2)
            f.seek(max(0, f.tell() - tail_bytes))
            text = f.read().decode("utf-8", "replace")
    except OSError:
        return ""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1][:300] if lines else ""


class Interrupted(RunError):
    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum
