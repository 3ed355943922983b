"""Small dense solves and products for the per-step path.

``np.linalg.solve`` spends most of its time on argument checks and an error-state context
for matrices of a few rows; the control step calls it several times on 2×2 to 32×32
matrices. :func:`solve` calls numpy's own LAPACK gufunc directly (same routine, same
result) and falls back to ``np.linalg.solve`` where that private entry point is missing.
A singular matrix gives non-finite values instead of an exception: callers check the
torque is finite before it is used.
"""

from __future__ import annotations

import numpy as np

try:  # numpy's LAPACK gesv gufuncs, the ones np.linalg.solve itself calls
    from numpy.linalg import _umath_linalg as _ul

    def _solve_vec(a, b):
        return _ul.solve1(a, b)

    def _solve_mat(a, b):
        return _ul.solve(a, b)
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    _solve_vec = _solve_mat = np.linalg.solve


# np.dot instead of the @ operator in the per-step path: the same product, without the
# matmul ufunc's dispatch (0.42 vs 0.59-0.75 µs for these shapes here).
dot = np.dot


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with a x = b; ``a`` (n, n), ``b`` (n,) or (n, k)."""
    return _solve_vec(a, b) if b.ndim == 1 else _solve_mat(a, b)


_EYES: dict[int, np.ndarray] = {}


def eye(n: int) -> np.ndarray:
    """A shared, read-only n×n identity (built once per size)."""
    e = _EYES.get(n)
    if e is None:
        e = np.eye(n)
        e.flags.writeable = False
        _EYES[n] = e
    return e
