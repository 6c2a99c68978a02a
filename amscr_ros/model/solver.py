"""Equilibrium solvers: a safe, batched modified-Newton minimizer and a Newton corrector.

:func:`minimize` finds a *stable* equilibrium (a local minimum of the energy) from any
start: Newton steps on the tridiagonal Hessian where it is positive definite, a shifted
(modified) Hessian where it is not, an escape along the direction of negative curvature
at saddles (deterministic sign: the tip turns counter-clockwise when nothing else
decides), steps bounded in size and an Armijo line search, so it never diverges and never
produces NaN. :func:`newton_correct` is the plain Newton corrector used by continuation;
it is fast and reports whether it converged to a positive-definite point.

Numerical outcomes are returned in :class:`SolveResult`, never raised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.model import energy as E
from amscr_ros.model.linalg import factor_and_solve, smallest_eigenpair

Array = NDArray[np.float64]

STATUS_CONVERGED = 0
STATUS_MAX_ITER = 1
STATUS_LINE_SEARCH = 2
MESSAGES = {
    STATUS_CONVERGED: "converged to a stable equilibrium (positive-definite Hessian)",
    STATUS_MAX_ITER: "maximum number of iterations reached",
    STATUS_LINE_SEARCH: "line search could not decrease the energy (round-off floor)",
}

_COLUMN_BATCH = 64
"""Batches at least this large take the column-wise kernel :func:`newton_columns`."""

DEFAULT_XTOL = 1e-10
"""Convergence: the last Newton step is below this in every angle (rad)."""

ROUND_OFF_PER_SEGMENT = 100.0 * float(np.finfo(np.float64).eps)
"""A rod of n segments fixes its angles to about this times n (rad) in double precision
(its stiffness' condition grows as n^2); above n = 45000 that is more than DEFAULT_XTOL."""


def effective_xtol(xtol: float, n: int) -> float:
    """``xtol``, or the round-off floor of an n-segment rod where that is larger (rad)."""
    return max(float(xtol), ROUND_OFF_PER_SEGMENT * n)


@dataclass(frozen=True)
class SolveResult:
    """Outcome of a batched solve.

    Attributes
    ----------
    theta : (B, n) array
        Angles (rad).
    converged : (B,) bool
        Newton step below ``xtol`` at a positive-definite Hessian.
    stable : (B,) bool
        Hessian positive definite at ``theta``.
    iterations : (B,) int
    status : (B,) int
        Keys of :data:`MESSAGES`.
    """

    theta: Array
    converged: NDArray[np.bool_]
    stable: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    status: NDArray[np.int64]

    @property
    def success(self) -> bool:
        """All members converged to stable equilibria."""
        return bool(np.all(self.converged & self.stable))

    def messages(self) -> list[str]:
        """Human-readable status of each member."""
        return [MESSAGES[int(s)] for s in self.status]


def _bcast(x: Array, shape: tuple[int, int]) -> Array:
    return np.broadcast_to(np.asarray(x, dtype=np.float64), shape)


def _clamp_steps(p: Array, max_step: float) -> Array:
    big = np.max(np.abs(p), axis=1)
    scale = np.where(big > max_step, max_step / np.maximum(big, 1e-300), 1.0)
    return p * scale[:, None]


def newton_correct(
    theta0: Array,
    alpha: Array,
    mu: Array,
    *,
    xtol: float = DEFAULT_XTOL,
    max_iter: int = 12,
    max_step: float = 0.5,
) -> SolveResult:
    """Plain Newton iterations on the gradient from a predicted state (batched).

    Converges quadratically near a regular equilibrium. Members whose Hessian stops being
    positive definite, or that do not converge in ``max_iter``, are reported as such and
    must be rejected by the caller (continuation halves its step).
    """
    theta = np.array(theta0, dtype=np.float64, copy=True)
    bsz, n = theta.shape
    xtol = effective_xtol(xtol, n)
    if bsz >= _COLUMN_BATCH and n >= 2:
        cols = newton_columns(
            theta.T,
            np.broadcast_to(alpha, (bsz, n)).T,
            np.broadcast_to(mu, (bsz, n)).T,
            xtol=xtol,
            max_iter=max_iter,
            max_step=max_step,
        )
        ok = cols.converged
        return SolveResult(
            np.ascontiguousarray(cols.theta.T),
            ok,
            ok.copy(),
            np.full(bsz, max_iter),
            np.where(ok, STATUS_CONVERGED, STATUS_MAX_ITER),
        )
    alpha = _bcast(alpha, (bsz, n))
    mu = _bcast(mu, (bsz, n))
    converged = np.zeros(bsz, dtype=bool)
    stable = np.zeros(bsz, dtype=bool)
    iters = np.zeros(bsz, dtype=np.int64)
    active = np.arange(bsz)
    a, m = alpha, mu
    for it in range(max_iter):
        th = theta[active]
        g, h = E.gradient_and_hessian(th, a, m)
        p, pd = factor_and_solve(h, -g)
        p = _clamp_steps(p, max_step)
        theta[active] = th + p
        iters[active] = it + 1
        done = pd & (np.max(np.abs(p), axis=1) <= xtol)
        converged[active[done]] = True
        stable[active[done]] = True
        keep = ~done & pd
        # a member that lost positive definiteness is dropped (the caller rejects it)
        if not np.any(keep):
            break
        active, a, m = active[keep], a[keep], m[keep]
    return SolveResult(
        theta, converged, stable, iters, np.where(converged, STATUS_CONVERGED, STATUS_MAX_ITER)
    )


def minimize(
    theta0: Array,
    alpha: Array,
    mu: Array,
    *,
    n_free: int | None = None,
    xtol: float = DEFAULT_XTOL,
    max_iter: int = 500,
    max_step: float = 0.5,
    newton_region: float = 0.05,
) -> SolveResult:
    """Relax each member of a batch to a stable equilibrium (a local energy minimum).

    Parameters
    ----------
    theta0 : (B, n) array
        Starting angles (rad).
    alpha : (B, n) or (n,) array
        phi - psi_i (rad).
    mu : (B, n) or (n,) array
        Lambda w_i / n^2.
    n_free : int, optional
        Only the first ``n_free`` angles move (the others are held, e.g. the tip angle of
        an energy map); the stability verdict then refers to that block of the Hessian.
    xtol : float
        Convergence threshold on the Newton step (rad).
    max_iter : int
        Iteration cap per member.
    max_step : float
        Largest change of any angle in one iteration (rad).
    newton_region : float
        Positive-definite Newton steps smaller than this (rad) are taken without a line
        search (where the energy differences are at round-off level).

    Returns
    -------
    SolveResult
    """
    theta = np.array(theta0, dtype=np.float64, copy=True)
    bsz, n = theta.shape
    k = n if n_free is None else int(n_free)
    xtol = effective_xtol(xtol, k)
    alpha = _bcast(alpha, (bsz, n))
    mu = _bcast(mu, (bsz, n))
    converged = np.zeros(bsz, dtype=bool)
    stable = np.zeros(bsz, dtype=bool)
    status = np.full(bsz, STATUS_MAX_ITER, dtype=np.int64)
    iters = np.zeros(bsz, dtype=np.int64)
    if k == 0:  # nothing free (n = 1 with the tip held): the state is what it is
        return SolveResult(
            theta, np.ones(bsz, bool), np.ones(bsz, bool), iters, np.zeros(bsz, np.int64)
        )
    active = np.arange(bsz)
    for it in range(max_iter):
        if active.size == 0:
            break
        th = theta[active]
        a, m = alpha[active], mu[active]
        g_full, h_full = E.gradient_and_hessian(th, a, m)
        g, h = g_full[:, :k], h_full[:, :k]
        p, pd = factor_and_solve(h, -g)
        iters[active] = it + 1
        small = np.max(np.abs(p), axis=1)
        done = pd & (small <= xtol)
        if np.any(done):
            sel = active[done]
            theta[sel, :k] += p[done]
            converged[sel] = True
            stable[sel] = True
            status[sel] = STATUS_CONVERGED
        go = ~done
        if not np.any(go):
            active = active[:0]
            break
        active, th, a, m, g, h, p, pd = (
            active[go],
            th[go],
            a[go],
            m[go],
            g[go],
            h[go],
            p[go],
            pd[go],
        )
        nonpd = ~pd
        if np.any(nonpd):
            p[nonpd] = _modified_step(h[nonpd], g[nonpd])
        p = _clamp_steps(p, max_step)
        quick = pd & (np.max(np.abs(p), axis=1) <= newton_region)
        new = th.copy()
        new[quick, :k] += p[quick]
        slow = ~quick
        failed = np.zeros(active.size, dtype=bool)
        if np.any(slow):
            new_s, ok = _line_search(th[slow], a[slow], m[slow], g[slow], p[slow], k)
            new[slow] = new_s
            failed[np.flatnonzero(slow)[~ok]] = True
        theta[active] = new
        if np.any(failed):
            sel = active[failed]
            status[sel] = STATUS_LINE_SEARCH
            # at the round-off floor: accept the point if it is a minimum
            h_chk = E.hessian_diagonal(theta[sel], alpha[sel], mu[sel])[:, :k]
            _, pd_chk = factor_and_solve(h_chk, np.zeros_like(h_chk))
            stable[sel] = pd_chk
            converged[sel] = pd_chk
            status[sel[pd_chk]] = STATUS_CONVERGED
            active = active[~failed]
    if active.size:
        h_chk = E.hessian_diagonal(theta[active], alpha[active], mu[active])[:, :k]
        _, pd_chk = factor_and_solve(h_chk, np.zeros_like(h_chk))
        stable[active] = pd_chk
    return SolveResult(theta, converged, stable, iters, status)


def _modified_step(h: Array, g: Array) -> Array:
    """Descent step where the Hessian is indefinite: shifted Newton, or negative curvature."""
    lam, v = smallest_eigenpair(h)
    # shift the smallest eigenvalue to 10 % of its magnitude: relative to the matrix'
    # own soft scale (which is ~1/n^2 for a long rod), never a fixed floor that would
    # dwarf it and stall the iteration
    shift = -lam + np.maximum(0.1 * np.abs(lam), 1e-14 * (1.0 + np.max(np.abs(h), axis=1)))
    p, _ = factor_and_solve(h + shift[:, None], -g)
    stuck = np.max(np.abs(p), axis=1) < 1e-4
    if np.any(stuck):
        # at (or next to) a saddle: leave along the eigenvector of negative curvature,
        # downhill if the gradient says so, otherwise toward a positive tip angle (v_n >= 0)
        gv = np.sum(g[stuck] * v[stuck], axis=1)
        sign = np.where(gv > 1e-12 * (1.0 + np.max(np.abs(g[stuck]), axis=1)), -1.0, 1.0)
        p[stuck] = 0.1 * sign[:, None] * v[stuck]
    return p


def _line_search(
    th: Array,
    a: Array,
    m: Array,
    g: Array,
    p: Array,
    k: int,
    *,
    c1: float = 1e-4,
    max_halvings: int = 40,
) -> tuple[Array, NDArray[np.bool_]]:
    """Armijo backtracking, batched; returns the new states and which members moved."""
    e0 = E.total_energy(th, a, m)
    slope = np.sum(g * p, axis=1)
    # an ascent direction is replaced by steepest descent; a slope at round-off level is
    # kept (an escape along negative curvature from an exact saddle has slope ~ 0 and
    # descends through the curvature term)
    bad = slope > 1e-12 * (1.0 + np.abs(e0))
    if np.any(bad):
        p = p.copy()
        p[bad] = -g[bad]
        p[bad] = _clamp_steps(p[bad], 0.5)
        slope = np.sum(g * p, axis=1)
    out = th.copy()
    ok = np.zeros(th.shape[0], dtype=bool)
    step = np.ones(th.shape[0])
    todo = np.arange(th.shape[0])
    floor = 1e-15 * (1.0 + np.abs(e0))
    for _ in range(max_halvings):
        trial = th[todo].copy()
        trial[:, :k] += step[todo, None] * p[todo]
        e1 = E.total_energy(trial, a[todo], m[todo])
        accept = e1 <= e0[todo] + c1 * step[todo] * slope[todo]
        accept |= (e1 < e0[todo]) & (np.abs(step[todo] * slope[todo]) < floor[todo])
        out[todo[accept]] = trial[accept]
        ok[todo[accept]] = True
        todo = todo[~accept]
        if todo.size == 0:
            break
        step[todo] *= 0.5
    return out, ok


@dataclass(frozen=True)
class NewtonColumns:
    """Outcome of :func:`newton_columns` (transposed layout, one problem per column).

    Attributes
    ----------
    theta : (n, B) array
    converged : (B,) bool
        Last step below ``xtol`` with a positive-definite Hessian at every iteration.
    pivots : (k, B) array
        LDL^T pivots of the (free block of the) Hessian at the last iterate.
    cos, sin : (n, B) arrays
        cos and sin of phi - psi - theta at the last iterate (before its final step).
    """

    theta: Array
    converged: NDArray[np.bool_]
    pivots: Array
    cos: Array
    sin: Array


def newton_columns(
    theta_t: Array,
    alpha_t: Array,
    mu_t: Array,
    *,
    n_free: int | None = None,
    xtol: float = DEFAULT_XTOL,
    max_iter: int = 12,
    max_step: float = 0.5,
) -> NewtonColumns:
    """Plain Newton for a large batch stored column-wise: arrays (n, B).

    The same iteration as :func:`newton_correct`, laid out so that each sweep of the
    tridiagonal factorization reads one contiguous row of B values; this is several
    times faster for batches of hundreds or thousands of short rods. ``n_free = n - 1``
    holds the last angle (the tip) fixed. A column whose Hessian stops being positive
    definite is reported not converged.
    """
    # C order: each of the n rows is one contiguous run of B values (transposed inputs
    # arrive as views in Fortran order, whose rows would be strided)
    tt_all = np.array(theta_t, dtype=np.float64, order="C", copy=True)
    n, bsz = tt_all.shape
    k = n if n_free is None else int(n_free)
    xtol = effective_xtol(xtol, k)
    at_all = np.ascontiguousarray(np.broadcast_to(np.asarray(alpha_t, dtype=np.float64), (n, bsz)))
    mu_in = np.asarray(mu_t, dtype=np.float64)
    mu_all = (
        mu_in if mu_in.shape == (n, 1) else np.ascontiguousarray(np.broadcast_to(mu_in, (n, bsz)))
    )
    kdiag = E.stiffness_diagonal(n)[:k, None]
    converged = np.zeros(bsz, dtype=bool)
    d_all = np.zeros((k, bsz))
    co_all = np.zeros((n, bsz))
    sn_all = np.zeros((n, bsz))
    idx = np.arange(bsz)
    tt, at, mu = tt_all, at_all, mu_all
    last_step = np.full(bsz, np.inf)  # per live column: the previous Newton step
    for it in range(max_iter):
        c = at - tt
        sn = np.sin(c)
        co = np.cos(c)
        # gradient rows 0..k-1: K theta - mu sin (theta_0 = 0; K_nn = 1)
        g = 2.0 * tt[:k]
        g[1:] -= tt[: k - 1]
        if k == n:
            g[: n - 1] -= tt[1:]
            g[n - 1] -= tt[n - 1]
        else:
            g -= tt[1 : k + 1]
        g -= mu[:k] * sn[:k]
        h = kdiag + mu[:k] * co[:k]
        d = np.empty_like(h)
        y = np.empty_like(h)
        d[0] = h[0]
        y[0] = -g[0]
        for i in range(1, k):
            r = 1.0 / d[i - 1]
            d[i] = h[i] - r
            y[i] = y[i - 1] * r - g[i]
        pd = np.all(d > 0.0, axis=0)
        p = np.empty_like(h)
        p[k - 1] = y[k - 1] / d[k - 1]
        for i in range(k - 2, -1, -1):
            p[i] = (y[i] + p[i + 1]) / d[i]
        step = np.max(np.abs(p), axis=0)
        p *= np.minimum(1.0, max_step / np.maximum(step, 1e-300))
        tt[:k] += p
        done = pd & (step <= xtol)
        # give up on columns that lost definiteness or stopped converging (the caller
        # halves its step); keep the rest
        stalled = ~pd | ((it >= 2) & (step > 0.5 * last_step))
        last_step = step
        finished = done | stalled
        if np.all(finished):
            break
        # compact only when it pays: copying the live columns costs about one iteration
        if finished.mean() >= 0.5:
            sel = idx[finished]
            tt_all[:, sel] = tt[:, finished]
            d_all[:, sel] = d[:, finished]
            co_all[:, sel] = co[:, finished]
            sn_all[:, sel] = sn[:, finished]
            converged[sel] = done[finished]
            keep = ~finished
            idx = idx[keep]
            last_step = last_step[keep]
            tt, at = tt[:, keep], at[:, keep]
            # what the loop leaves for the final write-back must match the live columns
            d, co, sn, done = d[:, keep], co[:, keep], sn[:, keep], done[keep]
            mu = mu if mu.shape[1] == 1 else mu[:, keep]
    if idx.size:
        tt_all[:, idx] = tt
        d_all[:, idx] = d
        co_all[:, idx] = co
        sn_all[:, idx] = sn
        converged[idx] = done
    tt = tt_all
    d, co, sn = d_all, co_all, sn_all
    converged &= np.all(np.isfinite(tt), axis=0)
    return NewtonColumns(tt, converged, d, co, sn)
