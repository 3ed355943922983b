"""Ask the kernel to keep the CPUs out of deep idle states while a run lasts.

A control loop in lockstep sleeps for a fraction of every step while the other node
works. On this kind of virtual machine a sleeping CPU halts, and the code that runs after
it wakes runs on cold caches: the same physics step takes twice as long after a 0.5 ms
sleep as in a tight loop. Holding a PM QoS CPU latency request of 0 µs (the kernel's
``/dev/cpu_dma_latency``, as real-time control setups do) makes idle CPUs poll instead.
The request lasts while the file stays open and is dropped by the kernel when it closes,
also when the process dies. It needs write access to the device (root, usually); without
it the run goes on at the normal pace.
"""

from __future__ import annotations

import os
import struct

DEVICE = "/dev/cpu_dma_latency"


class LowLatencyIdle:
    """Context manager: ``with LowLatencyIdle() as hold: ...``; ``hold.active`` says
    whether the request is in force, ``hold.reason`` why not."""

    def __init__(self, enabled: bool = True, device: str = DEVICE) -> None:
        self.enabled, self.device = enabled, device
        self.active = False
        self.reason = "" if enabled else "turned off"
        self._fd = None

    def __enter__(self) -> LowLatencyIdle:
        if not self.enabled:
            return self
        try:
            self._fd = os.open(self.device, os.O_WRONLY)
            os.write(self._fd, struct.pack("i", 0))
            self.active = True
        except OSError as exc:
            self.reason = f"{self.device}: {exc.strerror or exc}"
            self.close()
        return self

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self.active = False

    def __exit__(self, *exc) -> None:
        self.close()
