"""Fast DDS shared-memory files in /dev/shm that no living process uses any more.

Fast DDS's shared-memory transport keeps segment and port files in /dev/shm (with a
companion ``<name>_el`` lock file and, for ports, a ``sem.<name>_mutex`` semaphore). A
process that is killed leaves its own behind, and the port files of its peers too: a
port is removed by the last process that closes it, counted in the port itself, and a
killed process never closes. The orchestrator notes which groups its node processes own
(:func:`owned_by`: the ``_el`` locks they hold, in /proc/locks) and, once they are gone,
removes those (:func:`remove_groups`). A sweep of the whole folder
(:func:`remove_stale_fastdds_files`) finds groups no process maps or locks.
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
        base = _base_of(p.name)
        if base is not None:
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


def _base_of(name: str) -> str | None:
    """The group a Fast DDS file belongs to (a segment or a port, named without suffix), or
    None for a file that is not Fast DDS's."""
    if name.startswith("sem.fastrtps_") and name.endswith("_mutex"):
        return name[len("sem.") : -len("_mutex")]
    if name.startswith("fastrtps_"):
        return name.removesuffix("_el")
    return None


def lock_holders(shm_dir: Path = SHM_DIR) -> dict[int, set[str]]:
    """{pid: groups whose ``<group>_el`` lock file that process holds} (from /proc/locks).

    Fast DDS names a segment ``fastrtps_<random id>`` and a port ``fastrtps_port<number>``
    (the port numbers of different domains can be the same), so a file's name says nothing
    of its owner. The owner is the process holding the flock on the group's ``_el`` file:
    a segment's creator, a port's listeners, for as long as they live."""
    try:
        dev = os.stat(shm_dir).st_dev
    except OSError:
        return {}
    by_inode: dict[int, str] = {}
    for p in shm_dir.glob("fastrtps_*_el"):
        try:
            st = p.stat()
        except OSError:
            continue
        if st.st_dev == dev:
            by_inode[st.st_ino] = p.name.removesuffix("_el")
    holders: dict[int, set[str]] = {}
    dev_id = f"{os.major(dev):02x}:{os.minor(dev):02x}:"
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return {}
    for line in lines:
        f = line.split()
        # "1: FLOCK  ADVISORY  WRITE 9104 00:1c:135698 0 EOF"; "1: -> FLOCK ..." waits for it
        if len(f) < 6 or f[1] != "FLOCK" or not f[5].startswith(dev_id):
            continue
        try:
            pid, inode = int(f[4]), int(f[5].rsplit(":", 1)[1])
        except ValueError:
            continue
        if inode in by_inode:
            holders.setdefault(pid, set()).add(by_inode[inode])
    return holders


def owned_by(pids, shm_dir: Path = SHM_DIR) -> set[str]:
    """The Fast DDS groups (segments, ports) the living processes ``pids`` own now."""
    held = lock_holders(shm_dir)
    return set().union(*(held.get(pid, set()) for pid in pids))


def group_files(base: str, shm_dir: Path = SHM_DIR) -> list[Path]:
    """The files of one group: the segment or port, its ``_el`` lock, a port's semaphore."""
    return [shm_dir / base, shm_dir / f"{base}_el", shm_dir / f"sem.{base}_mutex"]


def remove_groups(bases, shm_dir: Path = SHM_DIR) -> list[Path]:
    """Remove the files of each group in ``bases`` (groups a process was seen to own) whose
    owners are all gone; the files removed.

    A group is removed while this process holds its ``_el`` lock: taking it proves no
    process owns the group (not a process of another run that has taken over a port
    number meanwhile, not one of this process's own participants), and holding it keeps
    any from taking it until the files are gone (Fast DDS checks, once it has the lock,
    that the file is still there, and makes a new one if not)."""
    removed: list[Path] = []
    for base in sorted(set(bases)):
        if not any(p.exists() for p in group_files(base, shm_dir)):
            continue
        el = shm_dir / f"{base}_el"
        # A port's last listener removes the lock file as it goes, but not the port when a
        # killed writer still counts in it: the lock file is made again to be taken.
        try:
            fd = os.open(el, os.O_RDONLY | os.O_CREAT, 0o644)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # a living process owns it
            for p in group_files(base, shm_dir):
                if p == el:
                    continue
                try:
                    p.unlink()
                    removed.append(p)
                except FileNotFoundError:
                    pass
            el.unlink()
            removed.append(el)
        except FileNotFoundError:
            pass
        finally:
            os.close(fd)
    return removed
