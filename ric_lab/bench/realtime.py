"""`ric bench realtime`: the 1 kHz realtime loop on the wall clock, set against the
machine's own stalls (probes above the nodes' priority), and its timeline figure."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .loop import _light_run, _schedule_params


def plot_realtime(timing: dict, stalls: list[dict], period_us: float, path: Path) -> Path:
    """The realtime run over time: each answered state's latency (state published →
    command at the simulator), the deadline (one period), each missed deadline, and the
    machine's own stalls as the probes saw them; below, the latencies' histogram.

    ``timing``: arrays of the simulator's ``timing_log``; ``stalls``: the probes' reports
    (:mod:`ric_lab.bench.stallprobe`, with their ``stalls`` list); times on the monotonic
    clock [s]."""
    from ric_bringup.analysis.figures import headless as _mpl
    from ric_bringup.analysis.figures import save as _save

    sent, lat = np.asarray(timing["sent_s"]), np.asarray(timing["latency_us"])
    missed = np.asarray(timing["missed_s"])
    ok = np.isfinite(sent) & np.isfinite(lat) & (lat > 0)
    sent, lat = sent[ok], lat[ok]
    t0 = sent[0] if sent.size else 0.0
    t1 = sent[-1] if sent.size else 1.0
    fig, (ax, hist) = _mpl().subplots(
        2, 1, figsize=(10, 7.5), gridspec_kw={"height_ratios": [2.2, 1]}
    )
    shades = ("tab:purple", "tab:green", "tab:brown", "tab:olive")
    for probe, color in zip(stalls, shades):
        spans = [
            (a, b) for a, b in _stall_spans(probe) if b >= t0 and a <= t1
        ]  # the run's own, not start-up's
        where = f"CPU {probe['cpu']}" if probe.get("cpu", -1) >= 0 else "any CPU"
        for k, (a, b) in enumerate(spans):
            ax.axvspan(
                a - t0,
                b - t0,
                color=color,
                alpha=0.25,
                lw=0,
                label=f"machine stall > 1 ms on {where} ({len(spans)})" if k == 0 else None,
            )
    ax.plot(
        sent - t0,
        lat,
        ".",
        ms=2,
        color="tab:blue",
        label=f"latency of each answered state ({lat.size})",
    )
    ax.axhline(period_us, color="k", lw=1, ls="--", label=f"deadline: one period, {period_us:g} µs")
    if missed.size:
        top = max(float(lat.max()) if lat.size else period_us, period_us) * 1.6
        ax.plot(
            missed - t0,
            np.full(missed.size, top),
            "|",
            color="tab:red",
            ms=10,
            label=f"missed deadline ({missed.size})",
        )
    ax.set_yscale("log")
    ax.set_xlim(0, max(t1 - t0, 1e-3))
    ax.set_xlabel("wall-clock time since the first timed state [s]")
    ax.set_ylabel("state → command at the simulator [µs]")
    ax.set_title(
        "Realtime run: latency of every answered state, misses and the machine's own stalls",
        fontsize=10,
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    if lat.size:
        bins = np.logspace(np.log10(max(lat.min(), 1.0)), np.log10(lat.max() * 1.01), 80)
        hist.hist(lat, bins=bins, color="tab:blue")
        for q, ls in ((50, "-"), (99, ":")):
            v = np.percentile(lat, q)
            hist.axvline(v, color="k", ls=ls, lw=1, label=f"p{q} {v:.0f} µs")
    hist.axvline(period_us, color="k", lw=1, ls="--")
    hist.set_xscale("log")
    hist.set_yscale("log")
    hist.set_xlabel("state → command at the simulator [µs]")
    hist.set_ylabel("states")
    hist.grid(alpha=0.3, which="both")
    if lat.size:
        hist.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)


def bench_wakeup(
    n: int = 5000, period_s: float = 0.0005, rt_priority: int = 50, low_latency: bool = True
) -> dict:
    """How late this machine wakes a thread that sleeps ``period_s`` (what cyclictest
    measures), under the same idle-state request and scheduling as the realtime run: the
    floor under any realtime figure of the nodes. Overshoot in µs."""
    import os

    from ric_bringup.running.lowlatency import LowLatencyIdle

    from .stallprobe import sched_fifo

    fifo = sched_fifo(rt_priority)
    late = np.empty(n)
    try:
        with LowLatencyIdle(low_latency):
            clock = time.perf_counter
            for i in range(n):
                t0 = clock()
                time.sleep(period_s)
                late[i] = (clock() - t0 - period_s) * 1e6
    finally:
        if fifo:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return {
        "period_us": period_s * 1e6,
        "samples": n,
        "sched_fifo": fifo,
        "p50": float(np.percentile(late, 50)),
        "p99": float(np.percentile(late, 99)),
        "max": float(late.max()),
        "over_1ms": int((late > 1000).sum()),
    }


def _merged(spans) -> np.ndarray:
    """(k, 2) start/end pairs, sorted, overlapping ones joined."""
    out: list[list[float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return np.array(out, dtype=float).reshape(-1, 2)


def _stall_spans(probe: dict) -> list[tuple[float, float]]:
    """A probe's stalls as (start, end) on the monotonic clock [s]."""
    return [(a, a + ms * 1e-3) for a, ms in probe.get("stalls", [])]


def machine_stopped_ms(probes: list[dict]) -> float | None:
    """Time [ms] during which every probe was stalled at once: all the CPUs probed stopped
    together, i.e. the whole machine did (a virtual machine paused by its host, say), not
    one CPU busy with something else. None with fewer than two probes."""
    if len(probes) < 2:
        return None
    common = _merged(_stall_spans(probes[0]))
    for probe in probes[1:]:
        other = _merged(_stall_spans(probe))
        both, i, j = [], 0, 0
        while i < len(common) and j < len(other):  # intersection of two sorted span lists
            a, b = max(common[i, 0], other[j, 0]), min(common[i, 1], other[j, 1])
            if a < b:
                both.append((a, b))
            if common[i, 1] < other[j, 1]:
                i += 1
            else:
                j += 1
        common = np.array(both, dtype=float).reshape(-1, 2)
    return float((common[:, 1] - common[:, 0]).sum() * 1e3)


def away_from_stalls(
    timing: dict, probes: list[dict], before_s: float = 0.001, after_s: float = 0.010
) -> dict:
    """The realtime figures of the states published away from the machine's stalls:
    outside [start − ``before_s``, end + ``after_s``] of every stall any probe saw (a
    stall holds up the answers of the states just before it and, on caches it left
    cold, of the next few).

    ``timing``: the simulator's ``timing_log`` arrays (``sent_s``, ``latency_us``,
    ``missed_s``); ``probes``: :mod:`ric_lab.bench.stallprobe` reports. Returns the count
    of states kept and left out, their latency p50/p99/max [µs] (NaN if none kept), and
    the missed deadlines outside the windows and in all."""
    spans = _merged([(a - before_s, b + after_s) for p in probes for a, b in _stall_spans(p)])

    def near(t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if not len(spans):
            return np.zeros(t.shape, dtype=bool)
        k = np.searchsorted(spans[:, 0], t, side="right") - 1
        return (k >= 0) & (t <= spans[np.maximum(k, 0), 1])

    sent = np.asarray(timing["sent_s"], dtype=float)
    latency = np.asarray(timing["latency_us"], dtype=float)
    kept = latency[~near(sent)]
    missed = np.asarray(timing["missed_s"], dtype=float)
    nan = float("nan")
    return {
        "before_ms": before_s * 1e3,
        "after_ms": after_s * 1e3,
        "states": int(kept.size),
        "left_out": int(sent.size - kept.size),
        "latency_us": {
            "p50": float(np.percentile(kept, 50)) if kept.size else nan,
            "p99": float(np.percentile(kept, 99)) if kept.size else nan,
            "max": float(kept.max()) if kept.size else nan,
        },
        "missed_deadlines": int((~near(missed)).sum()),
        "missed_in_all": int(missed.size),
    }


class _StallProbes:
    """:mod:`ric_lab.bench.stallprobe` on each of ``cpus`` while the block runs;
    ``results``: what each saw."""

    def __init__(self, cpus, rt_priority: int) -> None:
        self.cpus, self.rt_priority, self.results = cpus, rt_priority, []

    def __enter__(self):
        import subprocess
        import sys

        self.procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "ric_lab.bench.stallprobe",
                    str(c),
                    "3600",
                    str(self.rt_priority),
                ],
                stdout=subprocess.PIPE,
                text=True,
            )
            for c in self.cpus
        ]
        return self

    def __exit__(self, *exc) -> None:
        import signal

        for p in self.procs:
            p.send_signal(signal.SIGINT)
        for p in self.procs:
            out, _ = p.communicate(timeout=10)
            if p.returncode == 0 and out.strip():
                self.results.append(json.loads(out))


def bench_realtime(
    duration: float = 10.0,
    rate_hz: float = 1000.0,
    low_latency: bool = True,
    rt_priority: int = 50,
    pin: bool = True,
) -> dict:
    """``duration`` simulated seconds in realtime at ``rate_hz``: achieved rate, latency
    from state to command arrival at the simulator, missed deadlines, CPU and peak
    memory per process, and (``timing``) when each state went out, its latency and each
    miss, for :func:`plot_realtime`. ``rt_priority``: SCHED_FIFO priority of both nodes
    (0: none); ``pin``: each node on a CPU of its own."""
    from ric_bringup.running.orchestrator import _set, prepare_config

    schedule = _schedule_params(rt_priority, pin)
    cfg = prepare_config(mode="ric", lockstep=False, params=schedule)
    _set(cfg, "ric_sim", "rate_hz", rate_hz)
    wakeup = bench_wakeup(rt_priority=rt_priority, low_latency=low_latency)
    cpus = [v["cpu"] for v in schedule.values() if "cpu" in v] or [-1]
    with _StallProbes(cpus, min(99, max(60, rt_priority + 10))) as probes:
        r = _light_run(cfg, duration, low_latency, timing=True)
    sim, ctl = r["sim"], r["controller"]
    return {
        "timing": r["timing"],
        "machine_stopped_ms": machine_stopped_ms(probes.results),
        "away_from_stalls": (
            away_from_stalls(r["timing"], probes.results) if r["timing"] is not None else None
        ),
        "rate_hz": rate_hz,
        "duration_s": duration,
        "wall_time_s": r["wall_s"],
        "achieved_rate_hz": r["steps"] / r["wall_s"],
        "latency_us": {k: float(sim.get(f"latency_us_{k}", "nan")) for k in ("p50", "p99", "max")},
        "commands_answered": int(float(sim.get("latency_samples", 0))),
        "states_published": r["steps"],
        "missed_deadlines": int(sim.get("missed_deadlines", 0)),
        "missed_ticks": int(sim.get("missed_ticks", 0)),
        "watchdog_trips": int(sim.get("watchdog_trips", 0)),
        "skipped_late_states": int(ctl.get("skipped_late_states", 0)),
        "cpu_percent": {n: s["cpu_percent"] for n, s in r["stats"].items()},
        "peak_rss_mb": {n: s["peak_rss_mb"] for n, s in r["stats"].items()},
        "low_latency_idle": r["low_latency_idle"],
        "rt_priority": rt_priority,
        "cpus": {n: v["cpu"] for n, v in schedule.items() if "cpu" in v},
        "machine_wakeup_us": wakeup,
        "machine_stalls_during_run": probes.results,
    }
