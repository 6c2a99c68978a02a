"""Batched kernels for the symmetric tridiagonal Hessians of the rod.

Every Hessian of this energy has a constant off-diagonal of -1, so a matrix is given by
its diagonal ``h`` of shape (B, n). The LDL^T factorization has pivots
``d_1 = h_1, d_i = h_i - 1 / d_{i-1}``; by Sylvester's law of inertia the matrix is
positive definite iff every pivot is positive. Small n vectorizes over the batch (a loop
over the n rows); large n with a small batch calls LAPACK (``dpttrf``/``dpttrs``) per
problem, which is O(n) in compiled code.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_LAPACK_MIN_BATCH = 8
"""Batches up to this size (or up to n / 4 problems) go through LAPACK one by one; larger
batches of short rods vectorize over the batch, where the loop over n is cheap.

scipy.linalg is imported where it is used: a command that only runs the compiled kernels
(``amscr map``) starts without it."""
_DENSE_EIG_MAX_N = 48
_TINY = 1e-300


def _use_lapack(h: Array) -> bool:
    return h.shape[-1] >= 2 and h.shape[0] <= max(_LAPACK_MIN_BATCH, h.shape[-1] // 4)


def ldl_pivots(h: Array) -> Array:
    """(B, n) LDL^T pivots of tridiag(-1, h, -1). A zero pivot is replaced by a tiny one."""
    h = np.asarray(h, dtype=np.float64)
    d = np.empty_like(h)
    d[:, 0] = h[:, 0]
    for i in range(1, h.shape[1]):
        prev = d[:, i - 1]
        prev = np.where(prev == 0.0, _TINY, prev)
        d[:, i] = h[:, i] - 1.0 / prev
    return d


def is_positive_definite(h: Array) -> NDArray[np.bool_]:
    """(B,) whether tridiag(-1, h, -1) is positive definite."""
    h = np.asarray(h, dtype=np.float64)
    if _use_lapack(h):
        from scipy.linalg import lapack

        out = np.empty(h.shape[0], dtype=bool)
        off = -np.ones(h.shape[1] - 1)
        for b in range(h.shape[0]):
            _, _, info = lapack.dpttrf(h[b], off)
            out[b] = info == 0
        return out
    return np.all(ldl_pivots(h) > 0.0, axis=1)


def factor_and_solve(h: Array, rhs: Array) -> tuple[Array, NDArray[np.bool_]]:
    """Solve tridiag(-1, h, -1) x = rhs for a batch; also report positive definiteness.

    Parameters
    ----------
    h : (B, n) array
        Diagonals.
    rhs : (B, n) array
        Right-hand sides.

    Returns
    -------
    x : (B, n) array
        Solutions; rows that are not positive definite hold the LDL^T solution anyway
        (finite unless a pivot is exactly zero) and must not be trusted.
    pd : (B,) bool array
        Positive definiteness of each matrix.
    """
    h = np.asarray(h, dtype=np.float64)
    rhs = np.asarray(rhs, dtype=np.float64)
    n = h.shape[1]
    if _use_lapack(h):
        import scipy.linalg
        from scipy.linalg import lapack

        x = np.empty_like(rhs)
        pd = np.empty(h.shape[0], dtype=bool)
        off = -np.ones(n - 1)
        for b in range(h.shape[0]):
            dd, ee, info = lapack.dpttrf(h[b], off)
            pd[b] = info == 0
            if info == 0:
                x[b], _ = lapack.dpttrs(dd, ee, rhs[b])
            else:
                try:
                    x[b] = scipy.linalg.solve_banded(
                        (1, 1), _banded(h[b]), rhs[b], check_finite=False
                    )
                except (np.linalg.LinAlgError, ValueError):
                    x[b] = 0.0
        return x, pd
    d = ldl_pivots(h)
    pd = np.all(d > 0.0, axis=1)
    dz = np.where(d == 0.0, _TINY, d)
    y = np.empty_like(rhs)
    y[:, 0] = rhs[:, 0]
    for i in range(1, n):
        y[:, i] = rhs[:, i] + y[:, i - 1] / dz[:, i - 1]
    x = np.empty_like(rhs)
    x[:, n - 1] = y[:, n - 1] / dz[:, n - 1]
    for i in range(n - 2, -1, -1):
        x[:, i] = (y[:, i] + x[:, i + 1]) / dz[:, i]
    return x, pd


def _banded(h: Array) -> Array:
    n = h.size
    ab = np.zeros((3, n))
    ab[0, 1:] = -1.0
    ab[1] = h
    ab[2, :-1] = -1.0
    return ab


def smallest_eigenpair(h: Array) -> tuple[Array, Array]:
    """Smallest eigenvalue (B,) and its unit eigenvector (B, n) of tridiag(-1, h, -1).

    The eigenvector's sign is fixed so that its last (tip) component is >= 0, which
    makes every choice made from it deterministic.
    """
    h = np.asarray(h, dtype=np.float64)
    bsz, n = h.shape
    if n <= _DENSE_EIG_MAX_N:
        w, v = np.linalg.eigh(dense_tridiagonal(h))
        lam, vec = w[:, 0], v[:, :, 0]
    else:
        import scipy.linalg

        lam = np.empty(bsz)
        vec = np.empty((bsz, n))
        off = -np.ones(n - 1)
        for b in range(bsz):
            w, v = scipy.linalg.eigh_tridiagonal(
                h[b], off, select="i", select_range=(0, 0), check_finite=False
            )
            lam[b], vec[b] = w[0], v[:, 0]
    sign = np.where(vec[:, -1] < 0.0, -1.0, 1.0)
    return lam, vec * sign[:, None]


def dense_tridiagonal(h: Array) -> Array:
    """(B, n, n) the matrices tridiag(-1, h, -1) of the diagonals h (B, n), dense."""
    bsz, n = h.shape
    dense = np.zeros((bsz, n, n))
    idx = np.arange(n)
    dense[:, idx, idx] = h
    dense[:, idx[:-1], idx[1:]] = -1.0
    dense[:, idx[1:], idx[:-1]] = -1.0
    return dense


def two_smallest_eigenvalues(h: Array) -> Array:
    """(B, 2) the two smallest eigenvalues of tridiag(-1, h, -1) (the second inf if n = 1).

    Dense and batched up to n = 48, LAPACK's tridiagonal bisection (O(n)) per problem above;
    rows with a non-finite entry give nan.
    """
    h = np.asarray(h, dtype=np.float64)
    bsz, n = h.shape
    out = np.full((bsz, 2), np.nan)
    fine = np.all(np.isfinite(h), axis=1)
    if n == 1:
        out[fine] = np.column_stack([h[fine, 0], np.full(int(fine.sum()), np.inf)])
        return out
    if n <= _DENSE_EIG_MAX_N:
        out[fine] = np.linalg.eigvalsh(dense_tridiagonal(h[fine]))[:, :2]
        return out
    import scipy.linalg

    off = -np.ones(n - 1)
    for b in np.flatnonzero(fine):
        out[b] = scipy.linalg.eigvalsh_tridiagonal(
            h[b], off, select="i", select_range=(0, 1), check_finite=False
        )
    return out


def smallest_eigenvalue(h: Array) -> Array:
    """(B,) smallest eigenvalue of tridiag(-1, h, -1)."""
    h = np.asarray(h, dtype=np.float64)
    bsz, n = h.shape
    if n <= _DENSE_EIG_MAX_N:
        return smallest_eigenpair(h)[0]
    import scipy.linalg

    off = -np.ones(n - 1)
    out = np.empty(bsz)
    for b in range(bsz):
        out[b] = scipy.linalg.eigvalsh_tridiagonal(
            h[b], off, select="i", select_range=(0, 0), check_finite=False
        )[0]
    return out


def tridiagonal_matvec(h: Array, x: Array) -> Array:
    """(B, n) tridiag(-1, h, -1) @ x."""
    y = h * x
    y[:, :-1] -= x[:, 1:]
    y[:, 1:] -= x[:, :-1]
    return y
