"""Fast DDS shared-memory files in /dev/shm whose owner process has died.

Fast DDS's shared-memory transport keeps, for every segment and port, a file and a
companion ``<name>_el`` on which the owning process holds an flock while it lives. A
process that is killed leaves both behind. A file whose ``_el`` lock can be taken belongs
to no living process and is removed; live processes' files are never touched.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

SHM_DIR = Path("/dev/shm")
MIN_AGE_S = 1.0  # a file younger than this may be between creation and locking


def stale_fastdds_files(shm_dir: Path = SHM_DIR, min_age_s: float = MIN_AGE_S) -> list[Path]:
    """Fast DDS files in ``shm_dir`` whose owner is gone."""
    stale: list[Path] = []
    now = time.time()
    for el in sorted(shm_dir.glob("fastrtps_*_el")):
        try:
            if now - el.stat().st_mtime < min_age_s:
                continue
            fd = os.open(el, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # held: its owner is alive
        finally:
            os.close(fd)  # closing drops a lock we may have taken
        base = el.with_name(el.name[: -len("_el")])
        stale += [p for p in (base, el) if p.exists()]
        if base.name.startswith("fastrtps_port"):
            mutex = shm_dir / f"sem.{base.name}_mutex"
            if mutex.exists():
                stale.append(mutex)
    return stale


def remove_stale_fastdds_files(shm_dir: Path = SHM_DIR, min_age_s: float = MIN_AGE_S) -> int:
    """Remove :func:`stale_fastdds_files`; the number of files removed."""
    n = 0
    for p in stale_fastdds_files(shm_dir, min_age_s):
        try:
            p.unlink()
            n += 1
        except FileNotFoundError:
            pass
    return n
