"""The machine-stall probe of ``ric bench realtime``: it sees a stall of its own process
and reports it when told to stop."""

import json
import os
import signal
import subprocess
import sys
import time


def test_a_stall_is_seen_and_a_signal_ends_the_probe_with_its_report():
    p = subprocess.Popen(
        [sys.executable, "-m", "ric_lab.bench.stallprobe", "-1", "60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # its loop has started (on a loaded machine the start-up alone can take seconds)
        assert p.stderr.readline().strip() == "probing"
        time.sleep(0.2)
        stopped_at = time.monotonic()
        os.kill(p.pid, signal.SIGSTOP)  # a stall of 0.3 s that nothing in it could avoid
        time.sleep(0.3)
        os.kill(p.pid, signal.SIGCONT)
        time.sleep(0.2)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0
    r = json.loads(out)
    assert r["duration_s"] < 30  # ended by the signal, not by its duration
    assert r["stalls_over_1ms"] >= 1
    assert 250 <= r["longest_ms"] <= r["total_ms"]
    # listed one by one, on the monotonic clock this process shares
    assert len(r["stalls"]) == r["stalls_over_1ms"]
    start, length = max(r["stalls"], key=lambda s: s[1])
    assert length == r["longest_ms"] and abs(start - stopped_at) < 0.1
