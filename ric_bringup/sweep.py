"""`ric sweep`: how much the joint impedance of the weighted joints buys, and what it costs
the end-effector, for the paper's projection and the dynamically consistent one.

Each run scales the desired joint impedance of joints 1 and 4 (the joints the weighting
W favours): M_j* and K_j* by the factor, B_j* by its square root (so the joints' damping
ratio stays the same), and turns the crank once in lockstep through ``ric run``.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import yaml

from .jobs import run_jobs
from .paths import DEFAULT_CONFIG
from .orchestrator import load_config, node_params, prepare_config

PROJECTIONS = ("ric", "consistent")
DEFAULT_FACTORS = (1.0, 3.0, 10.0, 30.0, 50.0, 100.0)
WEIGHTED = (0, 3)  # joints 1 and 4
TRACKING_LIMIT_DEG = 10.0
CONSTRAINT_LIMIT_MM = 5.0  # end-effector off the crank circle by more: the chain broke


def scaled_gains(base: dict, factor: float) -> dict:
    """M_j*, B_j*, K_j* of ``base`` (controller parameters) with joints 1 and 4 scaled."""
    out = {}
    for name, scale in (("M_j_des", factor), ("K_j_des", factor),
                        ("B_j_des", math.sqrt(factor))):
        v = [float(x) for x in base[name]]
        for i in WEIGHTED:
            v[i] *= scale
        out[name] = v
    return out


def judge(m: dict) -> dict:
    """One sweep row from a run's metrics; stability from the recorded data."""
    exc = m["joint_excursion_deg"]
    finite = bool(m["finite"]) and all(math.isfinite(v) for v in (
        m["crank_tracking_max_deg"], m["radius_error_max_mm"]))
    stable = (finite and m["crank_tracking_max_deg"] < TRACKING_LIMIT_DEG
              and m["radius_error_max_mm"] < CONSTRAINT_LIMIT_MM)
    return {"joint1_deg": exc["joint1"], "joint4_deg": exc["joint4"],
            "weighted_excursion_deg": max(exc["joint1"], exc["joint4"]),
            "tracking_max_deg": m["crank_tracking_max_deg"],
            "tracking_rms_deg": m["crank_tracking_rms_deg"],
            "peak_torque_nm": m["peak_torque_nm"],
            "residual_rms_phi": m["ee_impedance_residual_rms"].get("phi", math.nan),
            "residual_rms_r": m["ee_impedance_residual_rms"].get("r", math.nan),
            "radius_error_max_mm": m["radius_error_max_mm"], "stable": stable}


def sweep_table(rows: dict) -> str:
    lines = ["| projection | factor | joint 1 [deg] | joint 4 [deg] | tracking max [deg] | "
             "tracking rms [deg] | peak torque [Nm] | residual rms φ [Nm] | stable |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for (proj, f), r in rows.items():
        lines.append(f"| `{proj}` | {f:g} | {r['joint1_deg']:.2f} | {r['joint4_deg']:.2f} | "
                     f"{r['tracking_max_deg']:.3f} | {r['tracking_rms_deg']:.3f} | "
                     f"{r['peak_torque_nm']:.1f} | {r['residual_rms_phi']:.4f} | "
                     f"{'yes' if r['stable'] else '**no**'} |")
    return "\n".join(lines) + "\n"


def plot_sweep(rows: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    for proj, color in zip(PROJECTIONS, ("tab:orange", "tab:blue")):
        pts = [(f, r) for (p, f), r in rows.items() if p == proj]
        pts.sort(key=lambda x: x[0])
        x = [r["tracking_max_deg"] for _, r in pts]
        y = [r["weighted_excursion_deg"] for _, r in pts]
        ax.plot(x, y, "-", color=color, alpha=0.6)
        for f, r in pts:
            marker = "o" if r["stable"] else "X"
            ax.plot(r["tracking_max_deg"], r["weighted_excursion_deg"], marker, color=color,
                    ms=8 if r["stable"] else 11, mec="k" if not r["stable"] else color)
            ax.annotate(f"×{f:g}", (r["tracking_max_deg"], r["weighted_excursion_deg"]),
                        textcoords="offset points", xytext=(6, 4), fontsize=8, color=color)
        ax.plot([], [], "o-", color=color, label=f"{proj} projection")
    ax.plot([], [], "X", color="0.3", ms=10, label="unstable run")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("crank tracking error, max [deg]  (end-effector)")
    ax.set_ylabel("excursion of joints 1 and 4, max [deg]")
    ax.set_title("Joint impedance of joints 1 and 4 scaled by the factor: what each "
                 "projection trades", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep(out: str | Path, factors=DEFAULT_FACTORS, duration: float | None = None,
          config: str | Path | None = None, jobs: int | None = None, progress=print) -> dict:
    """Run every projection × factor; write sweep.md, sweep.json and sweep.png into
    ``out``. {(projection, factor): row}."""
    out = Path(out)
    (out / "configs").mkdir(parents=True, exist_ok=True)
    base = node_params(load_config(Path(config or DEFAULT_CONFIG)), "ric_controller")
    job_list, dirs = [], {}
    for proj in PROJECTIONS:
        for f in factors:
            name = f"{proj}-x{f:g}"
            cfg = prepare_config(config, proj, True,
                                 {"ric_controller": scaled_gains(base, f)})
            cfg_path = out / "configs" / f"{name}.yaml"
            cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
            cmd = [sys.executable, "-m", "ric_bringup.cli", "run", "--config", str(cfg_path),
                   "--lockstep", "--no-plot", "--out", str(out / name)]
            if duration is not None:
                cmd += ["--duration", str(duration)]
            job_list.append((name, cmd))
            dirs[(proj, f)] = out / name
    progress(f"ric sweep: {len(job_list)} runs, {jobs or os.cpu_count()} at a time")
    run_jobs(job_list, jobs or os.cpu_count() or 1, progress)
    rows = {key: judge(json.loads((d / "metrics.json").read_text())) for key, d in dirs.items()}
    (out / "sweep.md").write_text(
        "# Stiffness trade-off: joints 1 and 4 scaled, two projections\n\n"
        f"M_j*, K_j* of joints 1 and 4 times the factor, B_j* times its square root; "
        f"stable = finite, tracking error below {TRACKING_LIMIT_DEG:g}° and the end-effector "
        f"within {CONSTRAINT_LIMIT_MM:g} mm of the crank circle, judged from each recording."
        "\n\n" + sweep_table(rows))
    (out / "sweep.json").write_text(json.dumps(
        [{"projection": p, "factor": f, **r} for (p, f), r in rows.items()], indent=2))
    plot_sweep(rows, out / "sweep.png")
    return rows
