"""The stability verdict of a run from its commanded torque (docs/metrics.md, "Stable"):
the signal rule, :func:`torque_stability`."""

from __future__ import annotations

import math

import numpy as np

# The stability verdict (docs/metrics.md): a run is stable when its commanded torque is
# finite, sits at a torque limit or at the rate limit in at most this share of the steps,
# and its ripple (the second difference τ[k+1] − 2τ[k] + τ[k−1]) neither grows nor stays
# loud without the measured force to drive it. A linear loop whose only nonlinearities are
# the clamps either decays or grows: a ripple that grows is a loop that diverges; one that
# stays loud to the end of the run while the force the law was given explains it is the
# sensor's noise passed through the law's force feedthrough Jᵀ(I − ΛM_e⁻¹); one that
# stays loud without it is the loop's own oscillation (a limit cycle held by something
# other than the clamps: a joint stop); one that dies out is a transient.
SATURATION_LIMIT = 0.01
RATE_LIMITED_LIMIT = 0.01
RIPPLE_LIMIT_NM = 0.5  # a ripple this loud or louder is an oscillation or noise
RIPPLE_WINDOW_S = 0.05  # the ripple's envelope and the force's fit, per window
RIPPLE_GROWTH_LIMIT = 2.0  # growth over each of two spans running, into a loud ripple
RIPPLE_FLOOR_NM = 0.05  # a smooth torque's ripple (the paper's run: 0.049 Nm)
RIPPLE_TAIL = 0.25  # the share of the run, at its end, that is judged as sustained
AT_LIMIT = 1.0 - 1e-9  # a torque within this fraction of its limit is at the limit


def _window_rms(d2: np.ndarray, w: int) -> np.ndarray:
    """(n,) rms of ``d2`` (K, m) per window of ``w`` rows, worst column (last: the rest)."""
    return np.array(
        [float(np.sqrt(np.mean(d2[i : i + w] ** 2, axis=0)).max()) for i in range(0, len(d2), w)]
    )


def ripple_growth(env: np.ndarray) -> float:
    """The largest factor by which the ripple envelope ``env`` (n,) [Nm] (rms per window)
    grew over each of two spans running, into a window at least RIPPLE_LIMIT_NM loud: for
    every such window and every span of 1, 2, 4, ... windows, the smaller of (the rms of
    the span ending there / that of the span before) and (that / the one before it);
    0 when no window is that loud. The envelope is floored at RIPPLE_FLOOR_NM, the ripple
    of a smooth torque, whose own rises are no growth of an oscillation. A transient or a
    single kick rises in one span and not in the one before (about 1 or below);
    stationary noise wanders by its estimate's spread (about 1); a loop that diverges
    multiplies its ripple span after span, slowly or fast."""
    e = np.maximum(env, RIPPLE_FLOOR_NM)
    g = 0.0
    n = 1
    while 3 * n <= len(e):
        for k in range(3 * n - 1, len(e)):
            if env[k] >= RIPPLE_LIMIT_NM:
                a, b, c = (
                    float(np.sqrt(np.mean(e[k - i * n + 1 : k - (i - 1) * n + 1] ** 2)))
                    for i in (1, 2, 3)
                )
                g = max(g, min(a / b, b / c))
        n *= 2
    return g


def unexplained_ripple(d2: np.ndarray, f2: np.ndarray | None, w: int) -> np.ndarray:
    """(K, m) the torque's second difference ``d2`` less, per window of ``w`` steps, its
    least-squares fit on ``f2`` (K, c), the second difference of the force the law was
    given (None: no force, nothing explained). Per window because the feedthrough
    Jᵀ(I − ΛM_e⁻¹) turns with the arm."""
    if f2 is None:
        return d2
    res = d2.copy()
    for i in range(0, len(d2), w):
        a, b = f2[i : i + w], d2[i : i + w]
        if len(a) > 2 * a.shape[1] and np.any(a):
            res[i : i + w] = b - a @ np.linalg.lstsq(a, b, rcond=None)[0]
    return res


def torque_stability(
    tau: np.ndarray,
    limits: np.ndarray,
    max_step: float,
    dt: float = 1e-3,
    force: np.ndarray | None = None,
) -> dict:
    """Stability of a run judged from its commanded torque ``tau`` (K, m) [Nm], sampled
    every ``dt`` [s], and the force the law was given at the same steps ``force`` (K, c)
    [N] (the low-passed F_ext; None: no force measured).

    ``limits`` (m,) [Nm]: the tighter of the controller's and the simulator's torque
    limits; ``max_step`` [Nm]: the controller's rate limit (0: none). Returns the share of
    steps with some joint at its limit, the share with some joint moved by the rate limit,
    the rms of the torque's second difference (worst joint), its growth
    (:func:`ripple_growth`), the rms over the last RIPPLE_TAIL of the run of its part the
    force does not explain (:func:`unexplained_ripple`, worst joint) and the verdict (rule
    above).
    """
    finite = bool(tau.size and np.all(np.isfinite(tau)))
    k = len(tau)
    if not finite or k < 3:
        return {
            "torque_saturation_fraction": math.nan,
            "torque_rate_limited_fraction": math.nan,
            "torque_ripple_rms_nm": math.nan,
            "torque_ripple_growth": math.nan,
            "torque_ripple_unexplained_nm": math.nan,
            "stable": False,
        }
    at_limit = np.any(np.abs(tau) >= AT_LIMIT * limits, axis=1)
    step = np.abs(np.diff(tau, axis=0))
    rate_limited = (
        np.any(step >= AT_LIMIT * max_step, axis=1) if max_step > 0 else np.zeros(k - 1, bool)
    )
    d2 = np.diff(tau, n=2, axis=0)
    ripple = float(np.sqrt(np.mean(d2**2, axis=0)).max())
    w = max(1, round(RIPPLE_WINDOW_S / dt))
    growth = ripple_growth(_window_rms(d2, w))
    f2 = None
    if force is not None and len(force) == k and np.all(np.isfinite(force)):
        f2 = np.diff(force, n=2, axis=0)
    res = unexplained_ripple(d2, f2, w)
    tail = res[min(len(res) - 1, int(len(res) * (1.0 - RIPPLE_TAIL))) :]
    unexplained = float(np.sqrt(np.mean(tail**2, axis=0)).max())
    sat, rate = float(np.mean(at_limit)), float(np.mean(rate_limited))
    return {
        "torque_saturation_fraction": sat,
        "torque_rate_limited_fraction": rate,
        "torque_ripple_rms_nm": ripple,
        "torque_ripple_growth": growth,
        "torque_ripple_unexplained_nm": unexplained,
        "stable": bool(
            sat <= SATURATION_LIMIT
            and rate <= RATE_LIMITED_LIMIT
            and growth < RIPPLE_GROWTH_LIMIT
            and unexplained < RIPPLE_LIMIT_NM
        ),
    }
