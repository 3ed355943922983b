"""Several `ric run` processes at a time (for `ric compare`)."""

from __future__ import annotations

import subprocess
import tempfile
import time


def run_jobs(
    jobs: list[tuple[str, list[str]]], parallel: int, progress=print
) -> dict[str, tuple[int, str]]:
    """Run (name, command) jobs, ``parallel`` at a time, every one to its end (one job's
    failure says nothing about the others' results); {name: (return code, its output:
    stdout and stderr together)}. However this ends (Ctrl-C, an error), no job is left
    running: the running ones are terminated, then killed after 10 s."""
    pending, running, results = list(jobs), {}, {}
    logs = {}  # a file each, not a pipe: a pipe nobody reads fills and stalls its writer
    try:
        while pending or running:
            while pending and len(running) < parallel:
                name, cmd = pending.pop(0)
                progress(f"  started {name}")
                logs[name] = tempfile.TemporaryFile("w+")
                running[name] = subprocess.Popen(
                    cmd, stdout=logs[name], stderr=subprocess.STDOUT, text=True
                )
            for name, p in list(running.items()):
                if p.poll() is None:
                    continue
                del running[name]
                logs[name].seek(0)
                results[name] = (p.returncode, logs[name].read())
                what = "done" if p.returncode == 0 else f"ended with exit code {p.returncode}"
                progress(f"  {what}: {name} ({len(results)}/{len(jobs)})")
            time.sleep(0.1)
    finally:
        for p in running.values():
            p.terminate()
        for p in running.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    return results
