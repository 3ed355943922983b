"""A node's ``/diagnostics`` status, built once and refilled for every report.

Both nodes report once a second on the CPU of their control path. Building a
``DiagnosticArray`` with a ``KeyValue`` object per value anew each time is most of a
report's cost, and on cold caches (code that runs once a second) a report built that way
took 1-2 ms: longer than the gap between two control steps at 1 kHz. The objects are
kept here and only their strings change; a new set of keys (a first rejection of a new
kind, say) builds the list of values again.
"""

from __future__ import annotations

from collections import deque

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR

# The level of a report comes from rates over its last WINDOW_REPORTS reports (5 s at
# 1 Hz), as diagnostic_updater's FrequencyStatus keeps its last window_size = 5 samples:
# a burst is seen for the window's length, then the level returns to OK. Thresholds
# (warn, error), a level when passed:
WINDOW_REPORTS = 5
REJECTED_PER_S = (1.0, 100.0)  # inputs a node refused, per second
MISSED_DEADLINE_SHARE = (0.05, 0.30)  # simulator: missed deadlines / steps
SKIPPED_STATE_SHARE = (0.05, 0.30)  # controller: skipped states / states taken
WATCHDOG_SHARE = (0.0, 0.01)  # simulator: steps braked by the watchdog / steps (and
# ERROR while it brakes)
NON_FINITE_PER_S = (0.0, 0.0)  # controller: torques not sent (NaN or inf), per second
# Realtime simulator: achieved / configured rate, a level when under (warn, error).
RATE_FRACTION = (0.8, 0.5)


class Window:
    """Counters' increase over the last ``size`` reports (one ``update`` per report):
    a few subtractions per report."""

    def __init__(self, size: int = WINDOW_REPORTS) -> None:
        self._past: deque = deque(maxlen=size + 1)

    def update(self, t: float, counts: tuple) -> tuple[float, tuple]:
        """Keep ``counts`` (of counters that only grow) at time ``t`` [s]; the seconds
        the window spans and each count's increase over it (0 s at the first update).
        A count that went back (a reset) starts the window again."""
        if self._past and any(a < b for a, b in zip(counts, self._past[-1][1])):
            self._past.clear()
        self._past.append((t, counts))
        t0, c0 = self._past[0]
        return t - t0, tuple(a - b for a, b in zip(counts, c0))


class Verdict:
    """The worst level of a report's checks, and a message naming each that is not OK."""

    def __init__(self) -> None:
        self.level = OK
        self.problems: list[str] = []

    def check(
        self, value: float, limits: tuple[float, float], text: str, below: bool = False
    ) -> None:
        """``value`` against ``limits`` (warn, error): above one (``below``: under it)
        raises the level to it; ``text`` describes the problem."""
        warn, error = limits
        level = (
            ERROR
            if (value < error if below else value > error)
            else WARN
            if (value < warn if below else value > warn)
            else OK
        )
        self.add(level, text)

    def add(self, level: int, text: str) -> None:
        if level != OK:
            self.level = max(self.level, level)
            self.problems.append(text)

    def message(self, ok: str) -> str:
        return "; ".join(self.problems) if self.problems else ok


class DiagnosticsReport:
    """One status (``name``, ``hardware_id``) in a reusable ``DiagnosticArray``."""

    def __init__(self, name: str, hardware_id: str) -> None:
        self._status = DiagnosticStatus(name=name, hardware_id=hardware_id)
        self.msg = DiagnosticArray(status=[self._status])
        self._keys: tuple[str, ...] = ()
        self._values: list[KeyValue] = []

    def fill(self, level: int, message: str, values: dict, stamp: Time) -> DiagnosticArray:
        """The array with this report's ``level`` (``OK``, ``WARN``, ...), ``message``,
        ``values`` (key → value, written with ``str``) and header ``stamp``; the same
        object every time, to be published before the next ``fill``."""
        keys = tuple(values)
        if keys != self._keys:
            self._values = [KeyValue(key=k) for k in keys]
            self._status.values = self._values
            self._keys = keys
        for kv, v in zip(self._values, values.values()):
            kv.value = str(v)
        self._status.level = level
        self._status.message = message
        self.msg.header.stamp = stamp
        return self.msg
