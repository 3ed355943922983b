"""``ric margin``: the stability margin (:mod:`.margin`) along a scenario's planned path
or a recorded run's, printed per posture, and its files (``margin.json``,
``margin.png``); the postures of ``ric run``'s margin (its options are
ric_bringup.cli.arguments')."""

from __future__ import annotations

import sys
from pathlib import Path

from .margin import RESOLUTION_PER_S, Margin, margin_of_run, planned_margin
from .margin_replay import PARK_S


def table(margin: Margin) -> str:
    """The margin per posture, as text lines."""
    lines = [
        f"{'t [s]':>7} {'rho/step':>10} {'sigma [1/s]':>12} {'rho (LS)':>10}  verdict  q [deg]"
    ]
    for p in margin.postures:
        lines.append(
            f"{p.t_s:7.3f} {p.rho:10.6f} {p.sigma_per_s:12.3f} {p.rho_identified:10.6f}  "
            f"{('marginal' if p.marginal else 'stable  ') if p.stable else 'UNSTABLE'} "
            f"{', '.join(f'{v:.1f}' for v in p.q_deg)}" + ("  (diverged)" if p.diverged else "")
        )
    return "\n".join(lines)


def plot(margin: Margin, path: Path, title: str = "") -> Path:
    """The margin −σ over the path (a point per posture; red: not stable)."""
    from .figures import headless
    from .figures import save as save_fig

    plt = headless()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    t = [p.t_s for p in margin.postures]
    mg = [p.margin_per_s for p in margin.postures]
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhspan(-RESOLUTION_PER_S, RESOLUTION_PER_S, color="0.85", lw=0)
    ax.plot(t, mg, "-", color="0.6", lw=1)
    for p in margin.postures:
        ax.plot(p.t_s, p.margin_per_s, "o" if p.stable else "x", color="C0" if p.stable else "C3")
    if any(not p.stable for p in margin.postures):
        ax.set_yscale("symlog", linthresh=10.0)
    w = margin.weakest
    ax.annotate(f"weakest {w.margin_per_s:.3g} 1/s", (w.t_s, w.margin_per_s))
    ax.set_xlabel("posture: time of the path [s]")
    ax.set_ylabel("margin -sigma [1/s]")
    ax.set_title(title or "stability margin along the path (> 0: a deviation decays)")
    return save_fig(fig, path)


# exit code of ``ric margin`` when the loop is not stable at some posture of the path
EXIT_NOT_STABLE = 4


def write(margin: Margin, out: Path, title: str = "") -> tuple[Path, Path]:
    """``margin.json`` and ``margin.png`` in ``out`` (created)."""
    import json

    out.mkdir(parents=True, exist_ok=True)
    js = out / "margin.json"
    js.write_text(json.dumps(margin.as_dict(), indent=2))
    return js, plot(margin, out / "margin.png", title)


def cli(args) -> int:
    """``ric margin``: the margin along a scenario's planned path or a recorded run's."""
    import time

    from ric_msgs_py.params import ParameterConfigError

    from ..errors import RunError
    from ..running.run_config import resolve
    from ..running.scenarios import prepare_config, run_params

    started = time.monotonic()
    try:
        if args.run:
            folder = Path(args.run)
            if not (folder / "params.yaml").is_file():
                print(
                    f"ric margin: {folder} holds no params.yaml: not a run's folder",
                    file=sys.stderr,
                )
                return 2
            margin = margin_of_run(folder, args.postures)
            out = Path(args.out) if args.out else folder
            what = str(folder)
        else:
            cfg = prepare_config(args.config, args.mode, True, None, args.scenario)
            section = run_params(cfg)
            ctl = resolve(cfg).controller
            duration = (
                args.duration
                or section["duration_s"]
                or (ctl["trajectory.start_s"] + ctl["trajectory.t_f"] + 1.0)
            )
            margin = planned_margin(cfg, float(duration), args.postures)
            mode = ctl["mode"]
            name = Path(str(args.scenario or "crank_task")).stem
            out = Path(args.out or Path("runs") / f"margin-{name}-{mode}")
            over = f" + {args.config}" if args.config and args.scenario else ""
            what = f"{name}{over}, mode {mode}, {duration:g} s planned"
    except (RunError, ParameterConfigError, ValueError, OSError) as exc:
        print(f"ric margin: {exc}", file=sys.stderr)
        return 2
    print(
        f"ric margin: {what}: {len(margin.postures)} postures, parked {PARK_S:g} s each "
        f"({time.monotonic() - started:.1f} s)"
    )
    if margin.command_lag:
        lag = margin.command_lag
        print(
            f"a realtime run: its command lags replayed in every parked run (mean "
            f"{lag['mean']:.2f} steps, max {lag['max']}, lag 0 in "
            f"{100 * lag['share'].get('0', 0.0):.1f} % of its {lag['steps']} steps)"
        )
    print(table(margin))
    w = margin.weakest
    print(
        f"weakest posture: t = {w.t_s:.3f} s, q = [{', '.join(f'{v:.2f}' for v in w.q_deg)}] deg: "
        f"rho {w.rho:.6f} per step, sigma {w.sigma_per_s:.3f} 1/s, margin {w.margin_per_s:.3f} 1/s"
    )
    js, png = write(margin, out, f"stability margin: {what}")
    print(f"margin: {js}\nfigure: {png}")
    if margin.stable:
        print("stable at every posture of the path")
        return 0
    bad = [p for p in margin.postures if not p.stable]
    print(
        f"ric margin: NOT stable at {len(bad)} of {len(margin.postures)} postures "
        f"(t = {', '.join(f'{p.t_s:.3f}' for p in bad)} s)",
        file=sys.stderr,
    )
    return EXIT_NOT_STABLE


# postures of the margin a ``ric run`` computes before it runs (fewer than ``ric margin``'s
# default: it runs before every run)
RUN_POSTURES = 8


def saved_margin(recording: Path) -> dict | None:
    """The margin a run computed (``margin.json`` in its folder), or None."""
    import json

    path = (recording if recording.is_dir() else recording.parent) / "margin.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None
