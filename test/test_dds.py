"""DDS behaviour the control loop relies on, with the environment every ric process gets."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from ric_msgs_py.dds import PROFILE, PROFILE_ENV
from ric_sim.node import SIM_PARAMS

PEER = str(Path(__file__).with_name("dds_peer.py"))
N = 3000
LOCKSTEP_DEADLINE_S = next(s.default for s in SIM_PARAMS if s.name == "deadline_s")


def test_every_process_gets_the_projects_fast_dds_profile():
    assert os.environ[PROFILE_ENV] == str(PROFILE) and PROFILE.is_file()


def test_samples_a_stalled_reader_missed_are_repaired_within_the_lockstep_deadline():
    """A reader stopped while a writer sends a burst loses samples at the transport (its
    shared-memory queue is full); RELIABLE repairs them once the reader hears a heartbeat.
    With Fast DDS's default heartbeat (3 s) that took 3.2 s here, more than the lockstep
    deadline; the project's profile must bring it within."""
    procs = []
    try:
        sub = subprocess.Popen([sys.executable, PEER, "sub", str(N)], stdout=subprocess.PIPE,
                               text=True)
        procs.append(sub)
        assert sub.stdout.readline().strip() == "ready"
        pub = subprocess.Popen([sys.executable, PEER, "pub", str(N)], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, text=True)
        procs.append(pub)
        assert pub.stdout.readline().strip() == "matched"
        time.sleep(0.5)  # matched on both sides
        os.kill(sub.pid, signal.SIGSTOP)
        pub.stdin.write("go\n")
        pub.stdin.flush()
        assert pub.stdout.readline().strip() == "sent"
        resumed = time.monotonic()
        os.kill(sub.pid, signal.SIGCONT)
        _, count, at = sub.stdout.readline().split()
        assert int(count) == N, "samples lost for good"
        assert float(at) - resumed < LOCKSTEP_DEADLINE_S
    finally:
        for p in procs:
            try:
                os.kill(p.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
            p.kill()
            p.wait()
