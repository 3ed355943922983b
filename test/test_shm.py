"""Stale Fast DDS shared-memory files are found by their locks; live ones are kept."""

import fcntl
import os

from ric_bringup.running.shm import (
    owned_by,
    remove_groups,
    remove_stale_fastdds_files,
    stale_fastdds_files,
)


def test_only_files_of_dead_owners_are_stale(tmp_path):
    for name in (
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
    ):
        (tmp_path / name).write_bytes(b"x")
    live = os.open(tmp_path / "fastrtps_bbbb_el", os.O_RDONLY)
    fcntl.flock(live, fcntl.LOCK_EX)  # a living owner holds its lock
    try:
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
    finally:
        os.close(live)


def test_groups_are_owned_by_the_process_holding_their_lock_and_removed_once_free(tmp_path):
    for name in (
        "fastrtps_cccc",
        "fastrtps_cccc_el",
        "fastrtps_port7001",
        "fastrtps_port7001_el",
        "sem.fastrtps_port7001_mutex",
        "fastrtps_nolock",
    ):
        (tmp_path / name).write_bytes(b"x")
    held = os.open(tmp_path / "fastrtps_port7001_el", os.O_RDONLY)
    fcntl.flock(held, fcntl.LOCK_SH)  # a port's listener holds its lock shared
    try:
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
    finally:
        os.close(held)
    removed = remove_groups(["fastrtps_port7001"], tmp_path)
    assert sorted(p.name for p in removed) == [
        "fastrtps_port7001",
        "fastrtps_port7001_el",
        "sem.fastrtps_port7001_mutex",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == []
