"""Projectors of the joint impedance: eq. (16) and the dynamically consistent one."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ric_controller.projection import ERR_WEIGHT, consistent_projector, paper_projector

dims = st.integers(1, 3).flatmap(lambda l: st.tuples(st.just(l), st.integers(l + 1, 7)))
weights = st.lists(st.floats(0.05, 100.0), min_size=7, max_size=7)


def full_rank_J(seed, l, m):
    J = np.random.default_rng(seed).normal(size=(l, m))
    assume(np.linalg.cond(J) < 1e3)
    return J


def usable_weights(w, J):
    """The first m weights; cases whose spread makes J W⁻² Jᵀ too ill-conditioned for a
    1e-9 check in double precision are skipped (the paper's spread is 50). The closed
    form's error grows as cond(J W⁻¹)² · ε: the spread of W alone does not bound it (a
    spread of 51 with cond(J) = 22 gave cond(J W⁻¹) = 669 and an error of 1.04e-9)."""
    w = np.array(w[: J.shape[1]])
    assume(w.max() / w.min() < 1e3 and np.linalg.cond(J / w) < 200)
    return w


def weighted_J(lm, seed, w):
    """A full-rank J (l, m) for ``lm`` = (l, m) and its usable weights (m,)."""
    J = full_rank_J(seed, *lm)
    return J, usable_weights(w, J)


def literal_eq16(J, w):
    """Eq. (16) as printed: Γ = I − {J⁺ (W⁻¹ J⁺)⁺ W⁻¹}ᵀ, with pseudo-inverses."""
    Winv = np.diag(1.0 / w)
    Jp = np.linalg.pinv(J)
    return np.eye(J.shape[1]) - (Jp @ np.linalg.pinv(Winv @ Jp) @ Winv).T


def appendix_second_form(J, w):
    """The second line of (A.11): I − AA⁺ with A = W⁻¹J⁺ (an erratum)."""
    A = np.diag(1.0 / w) @ np.linalg.pinv(J)
    return np.eye(J.shape[1]) - A @ np.linalg.pinv(A)


def brute_force_minimiser(J, w, M_des):
    """argmin ‖W(M* − M_j)‖_F over M_j with (Jᵀ)⁺ M_j = 0, by plain least squares.

    The feasible set is M_j = N Z with N an orthonormal basis of the null space of (Jᵀ)⁺;
    vec(W N Z) = (I ⊗ W N) vec(Z) makes it an ordinary least-squares problem in vec(Z).
    """
    m = J.shape[1]
    P = np.linalg.pinv(J.T)
    _, s, Vt = np.linalg.svd(P)
    N = Vt[np.sum(s > 1e-12) :].T  # (m, m − l)
    W = np.diag(w)
    A = np.kron(np.eye(m), W @ N)
    b = (W @ M_des).flatten(order="F")
    z, *_ = np.linalg.lstsq(A, b, rcond=None)
    return N @ z.reshape((N.shape[1], m), order="F")


@settings(max_examples=60, deadline=None)
@given(dims, st.integers(0, 2**31), weights)
def test_eq16_satisfies_conditions_9_to_11(lm, seed, w):
    J, w = weighted_J(lm, seed, w)
    m = J.shape[1]
    Gamma = paper_projector(J, w)
    rng = np.random.default_rng(seed + 1)
    for _ in range(3):  # M_j*, B_j*, K_j*: any matrix, (9)-(11) alike
        X_des = rng.normal(size=(m, m))
        np.testing.assert_allclose(np.linalg.pinv(J.T) @ (Gamma @ X_des), 0.0, atol=1e-9)
    np.testing.assert_allclose(Gamma, literal_eq16(J, w), atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(dims, st.integers(0, 2**31), weights)
def test_eq16_is_the_weighted_least_squares_optimum(lm, seed, w):
    J, w = weighted_J(lm, seed, w)
    M_des = np.diag(np.random.default_rng(seed + 2).uniform(1e-4, 10.0, J.shape[1]))
    expected = brute_force_minimiser(J, w, M_des)
    got = paper_projector(J, w) @ M_des
    np.testing.assert_allclose(got, expected, atol=1e-7 * np.abs(M_des).max())


@settings(max_examples=30, deadline=None)
@given(dims, st.integers(0, 2**31))
def test_unit_weight_gives_the_plain_null_space_projector(lm, seed):
    l, m = lm
    J = full_rank_J(seed, l, m)
    np.testing.assert_allclose(
        paper_projector(J, np.ones(m)), np.eye(m) - np.linalg.pinv(J) @ J, atol=1e-10
    )
    # Any multiple of I is the same projector.
    np.testing.assert_allclose(
        paper_projector(J, 7.5 * np.ones(m)), np.eye(m) - np.linalg.pinv(J) @ J, atol=1e-10
    )


def test_appendix_second_form_violates_condition_9():
    """(A.11)'s last step I − AA⁺ is not (16): with a non-uniform weight it breaks (9)."""
    rng = np.random.default_rng(3)
    J = rng.normal(size=(2, 4))
    w = np.array([50.0, 1.0, 1.0, 50.0])
    wrong = appendix_second_form(J, w)
    residual = np.abs(np.linalg.pinv(J.T) @ wrong).max()
    assert residual > 1e-3
    np.testing.assert_allclose(np.linalg.pinv(J.T) @ paper_projector(J, w), 0.0, atol=1e-10)
    # With W = c·I both forms agree, which is why the erratum is easy to miss.
    np.testing.assert_allclose(
        appendix_second_form(J, 3.0 * np.ones(4)), paper_projector(J, 3.0 * np.ones(4)), atol=1e-10
    )


@settings(max_examples=40, deadline=None)
@given(dims, st.integers(0, 2**31))
def test_consistent_projector_removes_the_dynamic_coupling(lm, seed):
    l, m = lm
    J = full_rank_J(seed, l, m)
    rng = np.random.default_rng(seed + 3)
    A = rng.normal(size=(m, m))
    M = A @ A.T + m * np.eye(m)
    Gc = consistent_projector(J, M)
    np.testing.assert_allclose(J @ np.linalg.solve(M, Gc), 0.0, atol=1e-9)
    # it is a projector: Γ_c² = Γ_c, and Γ_cᵀ leaves the static null space (J Γ_cᵀ = 0).
    np.testing.assert_allclose(Gc @ Gc, Gc, atol=1e-9)
    np.testing.assert_allclose(J @ Gc.T, 0.0, atol=1e-9)


def test_projectors_at_a_singular_jacobian_are_the_damped_closed_forms():
    """J = u vᵀ has rank 1. With (c u uᵀ + λ²I)⁻¹ u = u / (c|u|² + λ²), the damped
    projectors are, in closed form, Γ = I − |u|² W⁻² v vᵀ / (|u|² vᵀW⁻²v + λ²) and (M = I)
    Γ_c = I − |u|² v vᵀ / (|u|² |v|² + λ²): finite, and near the rank-1 projectors."""
    u, v = np.array([1.0, 2.0]), np.ones(4)
    J = np.outer(u, v)
    w, lam2 = np.array([50.0, 1.0, 1.0, 50.0]), 1e-6
    inv_w2, uu = 1.0 / w**2, u @ u
    Gamma = paper_projector(J, w, damping=lam2)
    np.testing.assert_allclose(
        Gamma,
        np.eye(4) - uu * np.outer(inv_w2 * v, v) / (uu * (inv_w2 @ v) + lam2),
        rtol=0,
        atol=1e-9,
    )
    Gc = consistent_projector(J, np.eye(4), damping=lam2)
    np.testing.assert_allclose(
        Gc, np.eye(4) - uu * np.outer(v, v) / (uu * (v @ v) + lam2), rtol=0, atol=1e-9
    )


@pytest.mark.parametrize(
    "bad", [[1.0, 1.0, 1.0], [1.0, 0.0, 1.0, 1.0], [1.0, -2.0, 1.0, 1.0], [1.0, np.nan, 1.0, 1.0]]
)
def test_bad_weights_are_refused(bad):
    with pytest.raises(ValueError) as exc:
        paper_projector(np.ones((2, 4)) + np.eye(2, 4), np.array(bad))
    assert str(exc.value) == ERR_WEIGHT.format(m=4, value=np.array(bad))


def test_small_solve_matches_numpy():
    from ric_controller._linalg import solve

    rng = np.random.default_rng(9)
    for n in (1, 2, 3, 4, 7, 32):
        a = rng.normal(size=(n, n)) + n * np.eye(n)
        b, B = rng.normal(size=n), rng.normal(size=(n, 3))
        np.testing.assert_allclose(solve(a, b), np.linalg.solve(a, b), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(solve(a, B), np.linalg.solve(a, B), rtol=1e-12, atol=1e-12)
