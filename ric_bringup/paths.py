"""Where the project's files are, independent of the working directory."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "config"
PLANAR_URDF = CONFIG_DIR / "robots" / "planar4.urdf"
DEFAULT_CONFIG = CONFIG_DIR / "crank_task.yaml"
SCENARIO_DIR = CONFIG_DIR / "scenarios"
