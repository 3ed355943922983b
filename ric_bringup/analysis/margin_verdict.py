"""A run's stability verdict from the margin along its path (:mod:`.margin`) and the run
itself, and the verdict's line of a run's summary (docs/metrics.md)."""

from __future__ import annotations

from .margin import RESOLUTION_PER_S


def verdict(m: dict, margin: dict | None) -> dict:
    """The stability verdict of a run's metrics ``m`` (changed in place and returned),
    from the ``margin`` along its path (:meth:`.margin.Margin.as_dict`; None: not computed) and
    the run itself (docs/metrics.md):

    - ``stable``: every torque and state finite, the loop stable at every posture of the
      path (its margin above the resolution), and no oscillation left at the end of the
      run that the measured force does not explain (``torque_ripple_unexplained_nm``
      below the signal rule's limit: a limit cycle of something the linear loop does not
      have, a joint stop). Without a margin, the signal rule's verdict;
    - ``stable_signals``: the signal rule's verdict (:func:`metrics.torque_stability`),
      kept as evidence beside its columns;
    - ``stable_by``: which of the two decided; ``stability_problems``: why not stable;
    - ``margin_weakest_per_s``, ``margin_weakest_rho``, ``margin_weakest_t_s``: the
      weakest posture's margin (−σ [1/s]), growth factor per step and time of the path.
    """
    from .metrics import RIPPLE_LIMIT_NM

    signals = bool(m.get("stable_signals", m.get("stable", False)))
    m["stable_signals"] = signals
    problems = []
    if not m.get("finite", True):
        problems.append("a torque or state was not finite")
    if margin is None:
        m["stable_by"] = "signals"
        if signals:
            m["stable"] = not problems
        else:
            m["stable"] = False
            problems.append("the torque's signals (saturation, rate limit, ripple growth)")
        m["stability_problems"] = problems
        _control_again(m)
        return m
    m["stable_by"] = "margin"
    m["stability_margin"] = margin
    w = margin["weakest"]
    m["margin_weakest_per_s"] = w["margin_per_s"]
    m["margin_weakest_rho"] = w["rho"]
    m["margin_weakest_t_s"] = w["t_s"]
    if not margin["stable"]:
        problems.append(
            f"the loop is not stable at t = {w['t_s']:.3f} s of the path "
            f"(rho {w['rho']:.4g} per step, sigma {w['sigma_per_s']:.4g} 1/s"
            + (", diverged" if w.get("diverged") else "")
            + ")"
        )
    unexplained = m.get("torque_ripple_unexplained_nm", 0.0)
    if isinstance(unexplained, float) and unexplained >= RIPPLE_LIMIT_NM:
        problems.append(
            f"an oscillation of {unexplained:.3g} Nm the measured force does not explain "
            "lasts to the end of the run"
        )
    m["stable"] = not problems
    m["stability_problems"] = problems
    _control_again(m)
    return m


def _control_again(m: dict) -> None:
    """The control verdict follows the stability verdict just made (it was first made
    from the recording's)."""
    if "control_ok" in m:
        from .control_verdict import control_verdict

        m.update(control_verdict(m))


def summary_line(m: dict) -> str:
    """The verdict's line of a run's summary."""
    if "stable" not in m:
        return ""
    by = m.get("stable_by", "signals")
    if by == "margin":
        margin = (
            f"weakest margin {m['margin_weakest_per_s']:.3g} 1/s "
            f"(rho {m['margin_weakest_rho']:.6f} per step) at t = {m['margin_weakest_t_s']:.3f} s"
        )
        if abs(m["margin_weakest_per_s"]) < RESOLUTION_PER_S:
            margin += " (marginal: neither decay nor growth resolved)"
        lag = (m.get("stability_margin") or {}).get("command_lag")
        if lag:
            margin += (
                f", the run's command lags replayed (mean {lag['mean']:.2f} steps, "
                f"max {lag['max']}, lag 0 in {100 * lag['share'].get('0', 0.0):.0f} % of the steps)"
            )
    else:
        margin = "no margin computed: the torque's signals decided"
    head = "stable" if m["stable"] else "NOT STABLE: " + "; ".join(m.get("stability_problems", []))
    return f"{head}; {margin}"
