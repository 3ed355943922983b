"""Projectors that keep the joint impedance out of the end-effector task.

Two choices, both m×m and applied on the left of the desired joint impedance
(M_j = Γ M_j*, B_j = Γ B_j*, K_j = Γ K_j*, eq. (15), (17), (18)):

* :func:`paper_projector` -- the paper's eq. (16), the weighted least-squares optimum of
  eq. (13) under the *static* condition (Jᵀ)⁺ M_j = 0 (9)-(11), i.e. J M_j = 0.
* :func:`consistent_projector` -- the dynamically consistent projector
  Γ_c = I − Jᵀ (J M⁻¹ Jᵀ)⁻¹ J M⁻¹ (Khatib), for which J M⁻¹ Γ_c = 0, so the joint impedance
  does not disturb the end-effector acceleration at all.

Shapes: J is (l, m) with l < m, full row rank away from singular postures.
"""

from __future__ import annotations

import numpy as np

from ._linalg import dot, eye, solve

ERR_WEIGHT = "weight must be {m} finite, positive numbers (the diagonal of W), got {value!r}"
ERR_J = "J must be a finite (l, m) matrix with 0 < l < m, got shape {shape}"


def _check_J(J: np.ndarray) -> None:
    if J.ndim != 2 or not (0 < J.shape[0] < J.shape[1]) or not np.all(np.isfinite(J)):
        raise ValueError(ERR_J.format(shape=J.shape))


def paper_projector(J: np.ndarray, weight: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """Γ of eq. (16): Γ = I − {J⁺ (W⁻¹ J⁺)⁺ W⁻¹}ᵀ, W = diag(weight).

    For J of full row rank, (16) equals W⁻¹(I − AA⁺)W with A = W⁻¹J⁺ and, writing
    J⁺ = Jᵀ(JJᵀ)⁻¹, reduces to the closed form used here:

        Γ = I − W⁻² Jᵀ (J W⁻² Jᵀ)⁻¹ J,

    one l×l solve instead of two pseudo-inverses. It satisfies J Γ = 0, hence (9)-(11).
    W = I gives I − J⁺J, eq. (A.7).

    Args:
        J: (l, m) task Jacobian.
        weight: (m,) diagonal of the weighting matrix W, all > 0. A joint with a larger
            weight keeps more of its desired impedance (eq. (13)).
        damping: λ² ≥ 0 added to J W⁻² Jᵀ (damped least squares), so Γ stays finite at
            singular postures; 0 gives (16) exactly.

    Returns:
        Γ: (m, m).
    """
    J = np.asarray(J, dtype=float)
    _check_J(J)
    w = np.asarray(weight, dtype=float)
    if w.shape != (J.shape[1],) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError(ERR_WEIGHT.format(m=J.shape[1], value=weight))
    return _paper_projector(J, 1.0 / (w * w), damping * eye(J.shape[0]) if damping else None)


def _paper_projector(J: np.ndarray, inv_w2: np.ndarray, damping_eye) -> np.ndarray:
    """eq. (16) for validated inputs; ``inv_w2`` is the (m,) diagonal of W⁻², and
    ``damping_eye`` λ²I (l, l) or None."""
    JW = J * inv_w2  # J W⁻²  (l, m)
    S = dot(JW, J.T)
    if damping_eye is not None:
        S = S + damping_eye
    return eye(J.shape[1]) - dot(JW.T, solve(S, J))


def consistent_projector(J: np.ndarray, M: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """Dynamically consistent projector Γ_c = I − Jᵀ (J M⁻¹ Jᵀ)⁻¹ J M⁻¹.

    J M⁻¹ Γ_c = 0: a joint torque Γ_c τ produces no end-effector acceleration.

    Args:
        J: (l, m) task Jacobian.
        M: (m, m) joint-space inertia, symmetric positive definite.
        damping: λ² ≥ 0 added to the task mobility J M⁻¹ Jᵀ (damped least squares).

    Returns:
        Γ_c: (m, m).
    """
    J = np.asarray(J, dtype=float)
    _check_J(J)
    MinvJt = np.linalg.solve(np.asarray(M, dtype=float), J.T)
    S = J @ MinvJt
    if damping:
        S = S + damping * eye(J.shape[0])
    return _consistent_projector(J, MinvJt, S)


def _consistent_projector(J, MinvJt, S) -> np.ndarray:
    """Γ_c from precomputed M⁻¹Jᵀ (m, l) and the (damped) task mobility S (l, l)."""
    return eye(J.shape[1]) - dot(J.T, solve(S, MinvJt.T))
