"""Stale Fast DDS shared-memory files are found by their locks; live ones are kept."""

import fcntl
import os

from ric_bringup.shm import remove_stale_fastdds_files, stale_fastdds_files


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
