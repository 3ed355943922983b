"""The idle-state request: written while held, released on close, refused cleanly."""

import os
import struct

from ric_bringup.running.lowlatency import LowLatencyIdle


def test_holds_a_zero_latency_request_while_open(tmp_path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    with LowLatencyIdle(device=str(device)) as hold:
        assert hold.active and hold.reason == ""
        assert struct.unpack("i", device.read_bytes()) == (0,)
        fd = hold._fd
        os.fstat(fd)  # open while held
    assert not hold.active and hold._fd is None


def test_without_access_the_run_goes_on_and_says_why(tmp_path):
    with LowLatencyIdle(device=str(tmp_path / "missing")) as hold:
        assert not hold.active
        assert "missing" in hold.reason and "No such file" in hold.reason


def test_turned_off():
    with LowLatencyIdle(enabled=False) as hold:
        assert not hold.active and hold.reason == "turned off"
