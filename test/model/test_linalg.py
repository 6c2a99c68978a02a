"""Tridiagonal kernels against dense numpy linear algebra, on both code paths."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import linalg


def _dense(h: np.ndarray) -> np.ndarray:
    b, n = h.shape
    out = np.zeros((b, n, n))
    i = np.arange(n)
    out[:, i, i] = h
    out[:, i[:-1], i[1:]] = -1.0
    out[:, i[1:], i[:-1]] = -1.0
    return out


# (batch, n, path): the vectorized path needs B > max(8, n // 4)
CASES = [
    (3, 5, "lapack"),
    (8, 12, "lapack"),
    (40, 200, "lapack"),
    (30, 5, "vectorized"),
    (64, 12, "vectorized"),
    (64, 200, "vectorized"),
    (20, 1, "vectorized"),
]


@pytest.mark.parametrize(("b", "n", "path"), CASES)
def test_factor_and_solve_matches_numpy(b: int, n: int, path: str, tol) -> None:
    rng = np.random.default_rng(b * 1000 + n)
    # the case exercises the intended code path (batches up to max(8, n // 4) go to LAPACK)
    assert linalg._use_lapack(np.ones((b, n))) == (path == "lapack")
    # diagonally dominant (PD, cond < 1e4) and shifted (indefinite) matrices
    h_pd = rng.uniform(2.05, 5.0, size=(b, n))
    rhs = rng.normal(size=(b, n))
    x, pd = linalg.factor_and_solve(h_pd, rhs)
    assert x.shape == (b, n) and pd.shape == (b,)
    assert pd.all()
    ref = np.linalg.solve(_dense(h_pd), rhs[..., None])[..., 0]
    np.testing.assert_allclose(x, ref, rtol=tol.solve_rel, atol=tol.solve_rel * np.abs(ref).max())
    # near-singular PD matrices of the rod (K with a small magnetic load): still solved
    h_rod = np.full((b, n), 2.0)
    h_rod[:, -1] = 1.0
    h_rod += rng.uniform(1e-3, 1e-2, size=(b, n))
    x2, pd2 = linalg.factor_and_solve(h_rod, rhs)
    dense = _dense(h_rod)
    ref2 = np.linalg.solve(dense, rhs[..., None])[..., 0]
    cond = np.linalg.cond(dense)
    assert pd2.all()
    np.testing.assert_allclose(x2, ref2, rtol=0, atol=1e-14 * cond.max() * np.abs(ref2).max())


@pytest.mark.parametrize(("b", "n", "path"), CASES)
def test_positive_definiteness_matches_eigvalsh(b: int, n: int, path: str, tol) -> None:
    rng = np.random.default_rng(7 * b + n)
    base = np.full((b, n), 2.0)
    base[:, -1] = 1.0
    # shifts straddling the smallest eigenvalue of K, so about half are indefinite
    h = base + rng.uniform(-0.3, 0.3, size=(b, 1)) + rng.uniform(-0.05, 0.05, size=(b, n))
    lam_min = np.linalg.eigvalsh(_dense(h))[:, 0]
    judged = np.abs(lam_min) > tol.pd_margin
    expected = lam_min > 0
    got = linalg.is_positive_definite(h)
    np.testing.assert_array_equal(got[judged], expected[judged])
    _, pd = linalg.factor_and_solve(h, np.ones((b, n)))
    np.testing.assert_array_equal(pd[judged], expected[judged])
    if n >= 5:
        assert 0 < expected.sum() < b, "the sample must contain both verdicts"
    # PD rows are solved exactly even in a mixed batch
    x, _ = linalg.factor_and_solve(h, np.ones((b, n)))
    ref = np.linalg.solve(_dense(h), np.ones((b, n, 1)))[..., 0]
    ok = expected & judged & (lam_min > 1e-3)
    np.testing.assert_allclose(
        x[ok], ref[ok], rtol=1e-9, atol=1e-9 * np.abs(ref[ok]).max(initial=1.0)
    )


def _rod_like(rng: np.random.Generator, b: int, n: int) -> np.ndarray:
    """Hessian diagonals of the rod: K + (Lambda / n^2) cos(smooth phase), Lambda in 1..20.

    Their low eigenvectors are extended (random diagonals of large n localize them, which
    leaves the sign of the tip component undefined).
    """
    s = (np.arange(1, n + 1) - 0.5) / n
    k = np.full(n, 2.0)
    k[-1] = 1.0
    lam = rng.uniform(1.0, 20.0, size=(b, 1))
    phase = rng.uniform(-np.pi, np.pi, size=(b, 1)) + rng.uniform(-3, 3, size=(b, 1)) * s
    return k + lam / n**2 * np.cos(phase)


@pytest.mark.parametrize(
    ("n", "kind"),
    [
        (1, "random"),
        (2, "random"),
        (10, "random"),
        (1, "rod"),
        (2, "rod"),
        (10, "rod"),
        (48, "rod"),
        (49, "rod"),
        (200, "rod"),
    ],
)
def test_smallest_eigenpair_matches_eigh(n: int, kind: str, tol) -> None:
    """Dense path (n <= 48) and eigh_tridiagonal path (n > 48)."""
    rng = np.random.default_rng(n + (0 if kind == "random" else 500))
    b = 6
    if kind == "random":
        h = rng.uniform(-1.0, 3.0, size=(b, n))
    else:
        h = _rod_like(rng, b, n)
    w, v = np.linalg.eigh(_dense(h))
    lam, vec = linalg.smallest_eigenpair(h)
    assert lam.shape == (b,) and vec.shape == (b, n)
    np.testing.assert_allclose(lam, w[:, 0], rtol=0, atol=tol.eig_abs)
    np.testing.assert_allclose(linalg.smallest_eigenvalue(h), w[:, 0], rtol=0, atol=tol.eig_abs)
    # unit vector, sign fixed by a non-negative tip component
    np.testing.assert_allclose(np.linalg.norm(vec, axis=1), 1.0, rtol=1e-12)
    assert np.all(vec[:, -1] >= 0)
    assert np.all(np.abs(v[:, -1, 0]) > 1e-6), "test matrices must have a definite tip sign"
    ref = v[:, :, 0] * np.where(v[:, -1, 0] < 0, -1.0, 1.0)[:, None]
    gap = w[:, 1] - w[:, 0] if n > 1 else np.ones(b)
    # eigenvector accuracy ~ eps |H| / gap
    np.testing.assert_allclose(vec, ref, rtol=0, atol=tol.eig_abs / min(1.0, np.min(gap)))
    # and it is an eigenvector of the tridiagonal matrix
    resid = linalg.tridiagonal_matvec(h, vec) - lam[:, None] * vec
    assert np.abs(resid).max() < tol.eig_abs


def test_tridiagonal_matvec_matches_dense() -> None:
    rng = np.random.default_rng(3)
    h = rng.normal(size=(4, 9))
    x = rng.normal(size=(4, 9))
    np.testing.assert_allclose(
        linalg.tridiagonal_matvec(h, x),
        np.einsum("bij,bj->bi", _dense(h), x),
        rtol=1e-14,
        atol=1e-14,
    )


@pytest.mark.parametrize("n", [1, 2, 9, 48, 49, 300])
def test_two_smallest_eigenvalues_match_eigvalsh(n: int, tol) -> None:
    rng = np.random.default_rng(n)
    h = rng.uniform(-1.0, 4.0, size=(4, n))
    h[2, n // 2] = np.nan
    got = linalg.two_smallest_eigenvalues(h)
    for b in range(4):
        if b == 2:
            assert np.all(np.isnan(got[b]))
            continue
        dense = np.diag(h[b]) - np.eye(n, k=1) - np.eye(n, k=-1)
        want = np.linalg.eigvalsh(dense)
        assert got[b, 0] == pytest.approx(want[0], abs=tol.eig_abs)
        if n > 1:
            assert got[b, 1] == pytest.approx(want[1], abs=tol.eig_abs)
        else:
            assert got[b, 1] == np.inf
