"""Silence C-level writes to stdout and stderr while pybullet loads and connects (it
prints its build time and argv there), so that the ``ric`` command's output and the
nodes' logs stay readable."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys

_libc = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet_stdout():
    streams = [s for s in (sys.stdout, sys.stderr) if _has_fd(s)]
    saved = []
    for s in streams:
        s.flush()
        saved.append((s.fileno(), os.dup(s.fileno())))
    try:
        with open(os.devnull, "w") as null:
            for fd, _ in saved:
                os.dup2(null.fileno(), fd)
        yield
    finally:
        _libc.fflush(None)  # C stdio buffers go to the silenced descriptors
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


def _has_fd(stream) -> bool:
    try:
        stream.fileno()
        return True
    except (AttributeError, OSError, ValueError):
        return False
