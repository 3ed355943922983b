"""The fits the stability margin (:mod:`.margin`) reads a parked run with: the growth
factor per step of the envelope of the joint velocity (a line fitted to its log, above
the simulator's own floor) and the spectral radius of the one-step map identified by
least squares from the same samples."""

from __future__ import annotations

import math

import numpy as np

FLOOR = 1e-12  # an envelope below this (Nm per step², rad/s) is rounding
# the simulator's floor is reached when the envelope rose this far above it; a decay is
# fitted down to this factor above it
FLOOR_REACHED = 30.0
FLOOR_MARGIN = 10.0
# the last fifth of the envelope is a floor when it changes by less than this factor
FLAT = 2.0
# ... and scatters about its line by more than this (in ln), or lies this far below the peak
SCATTER = 0.02
RELATIVE_FLOOR = 1e-3
FLAT_CREEP = 1.2


def window_rms(e: np.ndarray, w: int) -> np.ndarray:
    """RMS of ``e`` (n,) over consecutive windows of ``w`` samples (the last partial one
    dropped)."""
    n = len(e) // w
    return np.sqrt(np.mean(e[: n * w].reshape(n, w) ** 2, axis=1))


def _theil_sen(x: np.ndarray, y: np.ndarray) -> float:
    """The median of the slopes between all pairs of points at least a quarter of the
    span apart: a line fit that isolated bursts (the constraint solver's) do not pull."""
    i, j = np.triu_indices(len(x), k=max(1, len(x) // 4))
    return float(np.median((y[j] - y[i]) / (x[j] - x[i])))


def _floor(env: np.ndarray) -> float | None:
    """The envelope's floor, or None when it reaches none: the median of its last fifth
    when that fifth is flat (it changes by less than FLAT over it, its slope fitted) and
    scatters about its line by more than SCATTER (the constraint solver's noise), or
    when it is flatter still (less than FLAT_CREEP) and lies more than 1/RELATIVE_FLOOR
    below the peak (rounding; or the crank's creep under load: pybullet's constraint
    lets a loaded handle creep at some 5e-4 rad/s, a steady, smooth velocity). A slow
    mode, smooth, is no floor: it is fitted."""
    tail = env[-max(3, len(env) // 5) :]
    if not np.all(tail > 0):
        return FLOOR
    x, y = np.arange(len(tail), dtype=float), np.log(tail)
    slope = _theil_sen(x, y)
    change = abs(slope) * len(tail)
    scatter = float(np.std(y - slope * x - np.median(y - slope * x)))
    noisy = change < math.log(FLAT) and scatter > SCATTER
    creep = change < math.log(FLAT_CREEP) and tail.max() < RELATIVE_FLOOR * env.max()
    return max(FLOOR, float(np.median(tail))) if noisy or creep else None


def fit_span(env: np.ndarray) -> tuple[int, int]:
    """The windows [start, end) of the envelope ``env`` a decay is fitted over.

    The simulator has a floor of its own (the crank's constraint solver leaves a ripple of
    some 0.05 Nm in the torque's second difference and 5e-4 rad/s in the joint velocity of
    an arm at rest), so a decay is fitted from the envelope's peak down to
    ``FLOOR_MARGIN`` times the floor (:func:`_floor`), over
    the later half of those windows (the early ones carry the fast modes that die first:
    the slowest mode is what the margin is). When no floor is reached (a slow decay, or
    growth): the later half of all the windows."""
    n = len(env)
    floor = _floor(env)
    peak = int(np.argmax(env))
    end = n
    if floor is not None and env[peak] > FLOOR_REACHED * floor:
        below = np.flatnonzero(env[peak:] < FLOOR_MARGIN * floor)
        end = peak + (int(below[0]) if len(below) else n - peak)
    else:
        peak = 1  # after the kick's window
    start = peak + (end - peak) // 2 if end - peak >= 6 else peak
    return start, end


def decay_factor(signal: np.ndarray, w: int) -> float:
    """The per-sample growth factor of the envelope of ``signal`` (n, c): the windowed RMS
    (``w`` samples) of its norm over the channels, its log fitted by a line
    (:func:`_theil_sen`) over :func:`fit_span`'s windows. nan when fewer than 3 windows
    qualify."""
    e = np.sqrt(np.sum(np.asarray(signal, float) ** 2, axis=1))
    env = window_rms(e, w)
    if len(env) < 4 or not np.all(np.isfinite(env)):
        return math.nan
    start, end = fit_span(env)
    idx = np.arange(start, end)
    idx = idx[env[idx] > FLOOR]
    if len(idx) < 3:
        return math.nan
    slope = _theil_sen(idx.astype(float), np.log(env[idx]))
    return float(math.exp(slope / w))


def decay_above(signal: np.ndarray, floor: float, w: int) -> float:
    """The per-sample growth factor of the envelope of ``signal`` (n, c), as
    :func:`decay_factor`, fitted from its peak down to FLOOR_MARGIN times ``floor`` (the
    simulator's own floor, measured apart), over the later half of those windows; when
    it never gets down there (a slow decay, or growth), over the later half of all of
    them. nan when fewer than 3 windows qualify."""
    env = window_rms(np.sqrt(np.sum(np.asarray(signal, float) ** 2, axis=1)), w)
    n = len(env)
    if n < 4 or not np.all(np.isfinite(env)):
        return math.nan
    peak = int(np.argmax(env))
    below = np.flatnonzero(env[peak:] < FLOOR_MARGIN * floor)
    if len(below) and env[peak] > FLOOR_REACHED * floor:
        end = peak + int(below[0])
        start = peak + (end - peak) // 2 if end - peak >= 6 else peak
    else:
        start, end = 1 + (n - 1) // 2, n
    idx = np.arange(start, end)
    idx = idx[env[idx] > FLOOR]
    if len(idx) < 3:
        return math.nan
    return float(math.exp(_theil_sen(idx.astype(float), np.log(env[idx])) / w))


def identified_radius(x: np.ndarray) -> float:
    """The spectral radius of A in d[k+1] = A d[k], d the first differences of the state
    samples ``x`` (n, c), fitted by least squares (each channel scaled to unit RMS; the
    min-norm solution, so directions the data never moves in read as eigenvalue 0)."""
    d = np.diff(np.asarray(x, float), axis=0)
    scale = np.sqrt(np.mean(d**2, axis=0))
    keep = scale > 0
    d = d[:, keep] / scale[keep]
    X, Y = d[:-1], d[1:]
    A = np.linalg.lstsq(X, Y, rcond=1e-10)[0].T
    return float(np.max(np.abs(np.linalg.eigvals(A))))
