"""A probe of this machine's own stalls, run beside a realtime benchmark: a process kept
on one CPU, above the nodes' SCHED_FIFO priority, that sleeps 1 ms again and again and
counts how late it wakes. A stall it sees (a wake-up more than 1 ms late) stopped a
thread that nothing of the project could hold up: the machine itself (a virtual
machine's host, say) did not run it.

    python -m ric_lab.bench.stallprobe CPU DURATION_S [RT_PRIORITY]   # prints JSON

SIGINT or SIGTERM ends the probe early; it still prints what it saw. It writes
"probing" on stderr when its loop starts (a caller that stops it can wait for that).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time

PERIOD_S = 0.001
STALL_S = 0.001
MAX_LISTED = 10_000  # stalls listed one by one (all are counted)


def sched_fifo(rt_priority: int) -> bool:
    """The calling thread at SCHED_FIFO ``rt_priority`` if > 0 and the kernel allows it."""
    if rt_priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
    except OSError:
        return False
    return True


def probe(cpu: int, duration_s: float, rt_priority: int = 0, started=None) -> dict:
    """Sleep PERIOD_S for ``duration_s`` on CPU ``cpu`` (-1: any); wake-ups more than
    STALL_S late: count, longest and total [ms], and ``stalls``: [start, length] of each
    of the first MAX_LISTED, start on the monotonic clock [s] (every process shares it),
    length [ms]. ``started()`` is called once the loop is about to start."""
    if cpu >= 0:
        os.sched_setaffinity(0, {cpu})
    fifo = sched_fifo(rt_priority)
    stopped = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopped.append(True))
    stalls = []
    clock = time.monotonic
    start = clock()
    end = start + duration_s
    if started is not None:
        started()
    while (t0 := clock()) < end and not stopped:
        time.sleep(PERIOD_S)
        late = clock() - t0 - PERIOD_S
        if late > STALL_S:
            stalls.append((t0 + PERIOD_S, late))
    return {
        "cpu": cpu,
        "duration_s": clock() - start,
        "sched_fifo": fifo,
        "stalls_over_1ms": len(stalls),
        "longest_ms": 1e3 * max((late for _, late in stalls), default=0.0),
        "total_ms": 1e3 * sum(late for _, late in stalls),
        "stalls": [[t, 1e3 * late] for t, late in stalls[:MAX_LISTED]],
    }


if __name__ == "__main__":
    args = sys.argv[1:]
    print(
        json.dumps(
            probe(
                int(args[0]),
                float(args[1]),
                int(args[2]) if len(args) > 2 else 0,
                lambda: print("probing", file=sys.stderr, flush=True),
            )
        )
    )
