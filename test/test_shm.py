"""Stale Fast DDS shared-memory files are found by their locks; live ones are kept."""

import fcntl
import os
from contextlib import contextmanager

from ric_bringup.running.shm import (
    owned_by,
    remove_groups,
    remove_stale_fastdds_files,
    stale_fastdds_files,
)


@contextmanager
def files_with_a_lock_held(folder, names, locked, how):
    """The files ``names`` made in ``folder`` (a byte each), and ``locked`` among them
    opened and held under ``fcntl.flock(how)`` by this process while the block runs (as
    a living Fast DDS process holds its lock files)."""
    for name in names:
        (folder / name).write_bytes(b"x")
    fd = os.open(folder / locked, os.O_RDONLY)
    fcntl.flock(fd, how)
    try:
        yield
    finally:
        os.close(fd)


def test_only_files_of_dead_owners_are_stale(tmp_path):
    names = (
        "fastrtps_aaaa",
        "fastrtps_aaaa_el",
        "fastrtps_bbbb",
        "fastrtps_bbbb_el",
        "fastrtps_port7777",
        "fastrtps_port7777_el",
        "sem.fastrtps_port7777_mutex",
        "fastrtps_port8888",
        "sem.fastrtps_port8888_mutex",
        "unrelated",
    )
    # a living owner holds its lock
    with files_with_a_lock_held(tmp_path, names, "fastrtps_bbbb_el", fcntl.LOCK_EX):
        stale = {p.name for p in stale_fastdds_files(tmp_path)}
        assert stale == {
            "fastrtps_aaaa",
            "fastrtps_aaaa_el",
            "fastrtps_port7777",
            "fastrtps_port7777_el",
            "sem.fastrtps_port7777_mutex",
            "fastrtps_port8888",
            "sem.fastrtps_port8888_mutex",
        }
        assert remove_stale_fastdds_files(tmp_path) == 7
        assert sorted(p.name for p in tmp_path.iterdir()) == [
            "fastrtps_bbbb",
            "fastrtps_bbbb_el",
            "unrelated",
        ]


def test_groups_are_owned_by_the_process_holding_their_lock_and_removed_once_free(tmp_path):
    names = (
        "fastrtps_cccc",
        "fastrtps_cccc_el",
        "fastrtps_port7001",
        "fastrtps_port7001_el",
        "sem.fastrtps_port7001_mutex",
        "fastrtps_nolock",
    )
    # a port's listener holds its lock shared
    with files_with_a_lock_held(tmp_path, names, "fastrtps_port7001_el", fcntl.LOCK_SH):
        assert owned_by([os.getpid()], tmp_path) == {"fastrtps_port7001"}
        assert owned_by([os.getpid() + 1_000_000], tmp_path) == set()
        # a group still locked is kept (another open file of this process holds the lock);
        # a port whose last listener has removed its lock file is removed
        removed = remove_groups(["fastrtps_cccc", "fastrtps_port7001", "fastrtps_nolock"], tmp_path)
        assert sorted(p.name for p in removed) == [
            "fastrtps_cccc",
            "fastrtps_cccc_el",
            "fastrtps_nolock",
            "fastrtps_nolock_el",
        ]
    removed = remove_groups(["fastrtps_port7001"], tmp_path)
    assert sorted(p.name for p in removed) == [
        "fastrtps_port7001",
        "fastrtps_port7001_el",
        "sem.fastrtps_port7001_mutex",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == []
