"""Where benchmark figures go: the machine they were measured on, and bench/results.json."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np


def machine() -> dict:
    import os

    # the load average (1, 5, 15 min) when the figures were taken: other work on the
    # machine slows them down
    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "numpy": np.__version__,
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }


def write_results(section: str, rows, path: Path = Path("bench/results.json")) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(path.read_text()) if path.exists() else {}
    data[section] = {"machine": machine(), "when": time.strftime("%Y-%m-%dT%H:%M:%S"), "rows": rows}
    path.write_text(json.dumps(data, indent=2))
    return path


def _proc_stats(pid: int) -> dict:
    """CPU seconds (user + system) and peak RSS [MB] of a live process."""
    import os

    ticks = os.sysconf("SC_CLK_TCK")
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / ticks
    hwm = next(
        line
        for line in Path(f"/proc/{pid}/status").read_text().splitlines()
        if line.startswith("VmHWM")
    )
    return {"cpu_s": cpu, "peak_rss_mb": int(hwm.split()[1]) / 1024}
