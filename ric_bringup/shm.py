"""Fast DDS shared-memory files in /dev/shm that no living process uses any more.

Fast DDS's shared-memory transport keeps segment and port files in /dev/shm (with a
companion ``<name>_el`` lock file and, for ports, a ``sem.<name>_mutex`` semaphore). A
process that is killed leaves them behind. A file is stale when no process maps it
(``/proc/*/maps``) and, where it has a lock file, nobody holds that lock; only such files
are removed, so the files of runs still going on are never touched.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

SHM_DIR = Path("/dev/shm")
MIN_AGE_S = 0.0
RECHECK_S = 0.2  # a file found stale twice this far apart is not one being created


def _mapped_paths() -> set[str]:
    """/dev/shm files mapped by any process but this one. Fast DDS keeps the segments of
    peers mapped after its own participants are gone, so this process's mappings say
    nothing; its live segments are still protected by the locks it holds."""
    paths: set[str] = set()
    me = str(os.getpid())
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or d.name == me:
            continue
        try:
            with open(d / "maps") as f:
                for line in f:
                    if "/dev/shm/" in line:
                        paths.add(line.split(None, 5)[-1].strip().removesuffix(" (deleted)"))
        except OSError:
            continue
    return paths


def _lock_held(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)  # closing drops a lock we may have taken


def stale_fastdds_files(shm_dir: Path = SHM_DIR, min_age_s: float = MIN_AGE_S) -> list[Path]:
    """Fast DDS files in ``shm_dir`` that no living process maps or locks."""
    mapped = _mapped_paths()
    now = time.time()
    groups: dict[str, list[Path]] = {}
    for p in shm_dir.iterdir():
        name = p.name
        if name.startswith("sem.fastrtps_") and name.endswith("_mutex"):
            base = name[len("sem.") : -len("_mutex")]
        elif name.startswith("fastrtps_"):
            base = name.removesuffix("_el")
        else:
            continue
        groups.setdefault(base, []).append(p)
    stale: list[Path] = []
    for base, files in groups.items():
        try:
            if any(now - f.stat().st_mtime < min_age_s for f in files):
                continue
        except FileNotFoundError:
            continue
        if any(str(f) in mapped for f in files):
            continue
        el = shm_dir / f"{base}_el"
        if el.exists() and _lock_held(el):
            continue
        stale += files
    return sorted(stale)


def remove_stale_fastdds_files(shm_dir: Path = SHM_DIR, min_age_s: float = MIN_AGE_S) -> int:
    """Remove the files that :func:`stale_fastdds_files` finds twice, ``RECHECK_S`` apart
    (a process may be between creating a file and mapping or locking it); the number of
    files removed."""
    first = stale_fastdds_files(shm_dir, min_age_s)
    if not first:
        return 0
    time.sleep(RECHECK_S)
    again = set(stale_fastdds_files(shm_dir, min_age_s))
    n = 0
    for p in (p for p in first if p in again):
        try:
            p.unlink()
            n += 1
        except FileNotFoundError:
            pass
    return n
