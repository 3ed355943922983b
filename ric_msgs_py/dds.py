"""The project's Fast DDS profile (config/dds/fastdds_profile.xml) and how a process gets
it: Fast DDS reads the file named by FASTRTPS_DEFAULT_PROFILES_FILE when the process's
first participant is created. A file the user names there instead is left alone."""

from __future__ import annotations

from pathlib import Path

PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
PROFILE = Path(__file__).resolve().parents[1] / "config" / "dds" / "fastdds_profile.xml"


def use_project_profile(env) -> None:
    """Name the project's profile in ``env`` (a dict or os.environ) unless one is named."""
    env.setdefault(PROFILE_ENV, str(PROFILE))
