"""Several `ric run` processes at a time (for `ric compare` and `ric sweep`)."""

from __future__ import annotations

import subprocess
import time


def run_jobs(jobs: list[tuple[str, list[str]]], parallel: int, progress=print) -> dict:
    """Run (name, command) jobs, ``parallel`` at a time; {name: return code}. On the first
    failure the others are stopped and RuntimeError names the failed job."""
    pending, running, codes = list(jobs), {}, {}
    while pending or running:
        while pending and len(running) < parallel:
            name, cmd = pending.pop(0)
            progress(f"  started {name}")
            running[name] = subprocess.Popen(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
            )
        for name, p in list(running.items()):
            if p.poll() is None:
                continue
            log = p.stdout.read()
            del running[name]
            codes[name] = p.returncode
            if p.returncode != 0:
                for q in running.values():
                    q.terminate()
                raise RuntimeError(f"{name} failed ({p.returncode}):\n{log}")
            progress(f"  done {name} ({len(codes)}/{len(jobs)})")
        time.sleep(0.1)
    return codes
