"""DDS behaviour the control loop relies on, with the environment every ric process gets."""

import os
import signal
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

from ric_msgs_py.dds import PROFILE, PROFILE_ENV
from ric_sim.node_params import SIM_PARAMS

PEER = str(Path(__file__).with_name("dds_peer.py"))
N = 3000
LOCKSTEP_DEADLINE_S = next(s.default for s in SIM_PARAMS if s.name == "deadline_s")


def test_every_process_gets_the_projects_fast_dds_profile():
    assert os.environ[PROFILE_ENV] == str(PROFILE) and PROFILE.is_file()


def heartbeat_period_s() -> float:
    """The default writer heartbeat period the project's profile sets [s]."""
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ElementTree.parse(PROFILE).getroot()
    writer = root.find("f:data_writer[@is_default_profile='true']", ns)
    hb = writer.find("f:times/f:heartbeatPeriod", ns)
    return int(hb.find("f:sec", ns).text) + int(hb.find("f:nanosec", ns).text) * 1e-9


def test_the_profiles_heartbeat_repairs_well_within_the_lockstep_deadline():
    """A reader that missed a sample asks for it when the next heartbeat comes: the period
    bounds the repair (Fast DDS's default, 3 s, is longer than the deadline). How long a
    repair takes on this machine is a speed, not a property: ``ric bench`` territory."""
    assert heartbeat_period_s() <= LOCKSTEP_DEADLINE_S / 10


def test_samples_a_stalled_reader_missed_are_repaired():
    """A reader stopped while a writer sends a burst loses samples at the transport (its
    shared-memory queue is full); RELIABLE repairs every one of them once it resumes."""
    procs = []
    try:
        sub = subprocess.Popen(
            [sys.executable, PEER, "sub", str(N)], stdout=subprocess.PIPE, text=True
        )
        procs.append(sub)
        assert sub.stdout.readline().strip() == "ready"
        pub = subprocess.Popen(
            [sys.executable, PEER, "pub", str(N)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        procs.append(pub)
        assert pub.stdout.readline().strip() == "matched"
        pub.stdin.write("one\n")
        pub.stdin.flush()
        assert sub.stdout.readline().strip() == "first"  # matched on both sides
        os.kill(sub.pid, signal.SIGSTOP)
        pub.stdin.write("go\n")
        pub.stdin.flush()
        assert pub.stdout.readline().strip() == "sent"
        os.kill(sub.pid, signal.SIGCONT)
        _, count, _ = sub.stdout.readline().split()
        assert int(count) == N + 1, "samples lost for good"
    finally:
        for p in procs:
            try:
                os.kill(p.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
            p.kill()
            p.wait()
