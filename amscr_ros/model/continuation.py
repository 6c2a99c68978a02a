"""Batched branch following with fold detection and snapping.

:func:`advance` moves every member of a batch along its own straight path in the
parameter plane (field direction phi, magneto-elastic number Lambda), from ``t = 0`` to
``t = 1``, staying on the stable branch it starts on:

* predictor: the tangent d theta / dt = -H^-1 (dg/dphi dphi + dg/dLambda dLambda);
* corrector: :func:`~amscr_ros.model.solver.newton_correct`;
* a step is accepted when the corrector converged, the Hessian is positive definite and
  no angle moved more than ``jump_tol``; otherwise the member's step is halved;
* a step that shrinks below ``min_step`` brackets a fold (the branch ends): the robot
  snaps. It relaxes from the last stable state, kicked along the critical eigenvector in
  the downhill direction (the sign of the cubic term of the energy along it; at a
  symmetric pitchfork, where that term vanishes, toward a positive tip angle), with the
  safe minimizer, and the event is reported. With ``stop_at_fold`` the member stops
  there instead (workspace).

Members advance in lock-step but with their own step sizes, so one call serves one
robot or thousands of design candidates.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from amscr_ros.model import energy as E
from amscr_ros.model.accel import compiled, resolve_engine
from amscr_ros.model.linalg import (
    factor_and_solve,
    is_positive_definite,
    smallest_eigenpair,
    two_smallest_eigenvalues,
)
from amscr_ros.model.solver import DEFAULT_XTOL, minimize, newton_correct

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ContinuationOptions:
    """Step control of branch following (angles in rad).

    Attributes
    ----------
    max_step : float
        Largest step in field direction (rad).
    max_lambda_step : float
        Largest step in Lambda relative to the larger end of the path.
    min_step : float
        A step below this (rad of phi, or the same fraction of ``max_lambda_step``)
        that still fails brackets a fold; it is the precision of the reported snap.
    jump_tol : float
        Largest change of any angle in one accepted step (rad).
    kick : float
        Size of the kick along the critical eigenvector when snapping.
    snap_min_jump : float
        Tip-angle change (rad) below which a branch change is reported as a continuous
        bifurcation rather than a snap.
    xtol : float
        Corrector tolerance (rad).
    """

    max_step: float = float(np.radians(1.0))
    max_lambda_step: float = 0.1
    min_step: float = 1e-9
    jump_tol: float = 0.1
    kick: float = 1e-2
    snap_min_jump: float = float(np.radians(0.05))
    xtol: float = DEFAULT_XTOL


@dataclass(frozen=True)
class BranchEvent:
    """The end of a branch met by one member.

    ``kind`` is ``"snap"`` (a jump to another branch), ``"bifurcation"`` (the branch
    lost stability but the robot moved on continuously, as at a pitchfork) or ``"fold"``
    (the member stopped there, ``stop_at_fold``). Angles in rad.
    """

    member: int
    t: float
    phi: float
    lam: float
    tip_before: float
    tip_after: float
    margin_before: float
    kind: str
    theta_before: Array = field(repr=False)
    theta_after: Array = field(repr=False)


@dataclass(frozen=True)
class AdvanceResult:
    """Outcome of :func:`advance`.

    Attributes
    ----------
    theta : (B, n) array
        Final states (at t = 1, or at the fold for stopped members).
    t : (B,) array
        Path fraction reached.
    stopped : (B,) bool
        Stopped at a fold (``stop_at_fold``).
    events : list of BranchEvent
        In the order met.
    samples : dict of arrays
        With ``record``: ``member``, ``t``, ``phi``, ``lam``, ``tip`` and ``theta`` (the
        whole state) of every accepted state (including the start), in the order accepted.
    steps : int
        Lock-step iterations used.
    """

    theta: Array
    t: Array
    stopped: NDArray[np.bool_]
    events: list[BranchEvent]
    samples: dict[str, Array]
    steps: int


class _Path:
    def __init__(
        self, phi0: Array, lam0: Array, phi1: Array, lam1: Array, psi: Array, w: Array, n: int
    ) -> None:
        self.phi0, self.lam0 = phi0, lam0
        self.dphi, self.dlam = phi1 - phi0, lam1 - lam0
        self.psi, self.wn = psi, w / float(n * n)

    def at(self, idx: NDArray[np.int64], t: Array) -> tuple[Array, Array, Array, Array]:
        phi = self.phi0[idx] + t * self.dphi[idx]
        lam = self.lam0[idx] + t * self.dlam[idx]
        alpha = phi[:, None] - self.psi[idx]
        mu = lam[:, None] * self.wn
        return phi, lam, alpha, mu


def _as_batch(x: object, bsz: int) -> Array:
    return np.broadcast_to(np.asarray(x, dtype=np.float64), (bsz,)).copy()


def advance(
    theta: Array,
    psi: Array,
    w: Array,
    *,
    phi0: object,
    lam0: object,
    phi1: object,
    lam1: object,
    stop_at_fold: bool = False,
    record: bool = False,
    options: ContinuationOptions = ContinuationOptions(),
) -> AdvanceResult:
    """Follow the stable branch of every member from (phi0, lam0) to (phi1, lam1).

    Parameters
    ----------
    theta : (B, n) array
        Starting states (rad); an unstable start is relaxed first (reported as an event).
    psi : (B, n) or (n,) array
        Magnetization angles (rad).
    w : (n,) array
        Quadrature weights.
    phi0, lam0, phi1, lam1 : float or (B,) array
        Path ends: field direction (rad) and Lambda.
    stop_at_fold : bool
        Stop a member at its first fold instead of snapping.
    record : bool
        Keep every accepted state's tip angle (see :class:`AdvanceResult`).
    """
    theta = np.array(theta, dtype=np.float64, copy=True)
    bsz, n = theta.shape
    psi = np.broadcast_to(np.asarray(psi, dtype=np.float64), (bsz, n))
    w = np.asarray(w, dtype=np.float64)
    path = _Path(
        _as_batch(phi0, bsz),
        _as_batch(lam0, bsz),
        _as_batch(phi1, bsz),
        _as_batch(lam1, bsz),
        psi,
        w,
        n,
    )
    lam_ref = np.maximum(np.maximum(np.abs(path.lam0), np.abs(path.lam0 + path.dlam)), 1e-300)
    units = np.maximum(
        np.abs(path.dphi) / options.max_step,
        np.abs(path.dlam) / (lam_ref * options.max_lambda_step),
    )
    h_max = np.where(units > 0, np.minimum(1.0, 1.0 / np.maximum(units, 1e-300)), 1.0)
    h_min = np.where(
        units > 0, (options.min_step / options.max_step) / np.maximum(units, 1e-300), 1.0
    )
    t = np.zeros(bsz)
    h = h_max.copy()
    done = units == 0
    stopped = np.zeros(bsz, dtype=bool)
    events: list[BranchEvent] = []
    rec: list[tuple[NDArray[np.generic], ...]] = []  # member indices, then floats

    everyone = np.arange(bsz)
    phi_c, lam_c, alpha, mu = path.at(everyone, t)
    hd = E.hessian_diagonal(theta, alpha, mu)
    unstable = ~is_positive_definite(hd)
    if np.any(unstable):
        idx = np.flatnonzero(unstable)
        _relax(theta, idx, t[idx], t[idx], path, options, events, stop_at_fold=False)
    if record:
        rec.append((everyone, t.copy(), phi_c, lam_c, theta[:, -1].copy(), theta.copy()))

    t_fail = np.full(bsz, np.inf)  # first failed path fraction beyond t: a bracket
    steps = 0
    while True:
        act = np.flatnonzero(~done & ~stopped)
        if act.size == 0:
            break
        steps += 1
        th = theta[act]
        t_now = t[act]
        tf = t_fail[act]
        bracketed = np.isfinite(tf)
        verify = bracketed & ((tf - t_now) < h_min[act])
        t_try = np.where(
            verify, tf, np.where(bracketed, 0.5 * (t_now + tf), np.minimum(t_now + h[act], 1.0))
        )
        _, _, a_now, m_now = path.at(act, t_now)
        c = a_now - th
        co, si = np.cos(c), np.sin(c)
        hd = E.stiffness_diagonal(n) + m_now * co
        rhs = (m_now * co) * path.dphi[act, None] + (path.wn * si) * path.dlam[act, None]
        tangent, _ = factor_and_solve(hd, rhs)
        # next to a fold the tangent blows up: predict from the last state there
        pred = th + np.where(bracketed, 0.0, t_try - t_now)[:, None] * tangent
        phi_t, lam_t, a_t, m_t = path.at(act, t_try)
        corr = newton_correct(pred, a_t, m_t, xtol=options.xtol)
        jump = np.max(np.abs(corr.theta - th), axis=1)
        ok = corr.converged & corr.stable & (jump <= options.jump_tol)
        if np.any(ok):
            sel = act[ok]
            theta[sel] = corr.theta[ok]
            t[sel] = t_try[ok]
            grow = ~bracketed[ok]
            h[sel[grow]] = np.minimum(2.0 * h[sel[grow]], h_max[sel[grow]])
            cleared = sel[verify[ok]]  # the bracket was no fold, only a steep stretch
            t_fail[cleared] = np.inf
            h[cleared] = np.maximum(
                t_try[ok][verify[ok]] - t_now[ok][verify[ok]], 4.0 * h_min[cleared]
            )
            done[sel] = t_try[ok] >= 1.0
            if record:
                rec.append(
                    (sel, t_try[ok], phi_t[ok], lam_t[ok], corr.theta[ok, -1], corr.theta[ok])
                )
        failed = ~ok
        if np.any(failed):
            fresh = failed & ~bracketed
            h[act[fresh]] *= 0.5
            # a step that converged to a stable state but moved too far was only too
            # long: halve it, no bracket. A corrector that lost definiteness or did not
            # converge suggests a fold: bracket it (and locate it directly below)
            suspect = fresh & ~(corr.converged & corr.stable)
            tiny = fresh & (h[act] < h_min[act])
            new_bracket = suspect | tiny
            t_fail[act[new_bracket]] = t_try[new_bracket]
            shrink = failed & bracketed & ~verify
            t_fail[act[shrink]] = t_try[shrink]
            fold = act[failed & verify]
            if np.any(suspect):
                cand = act[suspect]
                th_f, t_star, found = solve_fold(theta[cand], t[cand], path, cand)
                found &= (t_star >= t[cand] - 1e-12) & (t_star <= t_fail[cand] + 1e-12)
                found &= np.max(np.abs(th_f - theta[cand]), axis=1) <= 4.0 * options.jump_tol + 0.2
                if np.any(found):
                    hit = cand[found]
                    theta[hit] = th_f[found]
                    t[hit] = t_star[found]
                    t_fail[hit] = np.minimum(t_star[found] + h_min[hit], 1.0)
                    fold = np.concatenate([fold, hit])
                # no fold in the bracket: the step was only too long; keep halving it
                # without a bracket until it is below the minimum (then bisect as usual)
                miss = cand[~found]
                t_fail[miss[h[miss] >= h_min[miss]]] = np.inf
            if fold.size:
                t_f = t_fail[fold].copy()
                t_f = _relax(
                    theta,
                    fold,
                    t[fold],
                    t_f,
                    path,
                    options,
                    events,
                    stop_at_fold=stop_at_fold,
                    skip=0.5 * h_max[fold],
                )
                t_fail[fold] = np.inf
                if stop_at_fold:
                    stopped[fold] = True
                else:
                    phi_f, lam_f, _, _ = path.at(fold, t_f)
                    t[fold] = t_f
                    h[fold] = h_max[fold]
                    done[fold] = t_f >= 1.0
                    if record:
                        rec.append(
                            (fold, t_f, phi_f, lam_f, theta[fold, -1].copy(), theta[fold].copy())
                        )
    samples: dict[str, Array] = {}
    if record:
        keys = ("member", "t", "phi", "lam", "tip", "theta")
        cols = list(zip(*rec, strict=True))
        samples = {k: np.concatenate(v) for k, v in zip(keys, cols, strict=True)}
        samples["member"] = samples["member"].astype(np.int64)
    events.sort(key=lambda ev: (ev.member, ev.t))
    return AdvanceResult(theta, t, stopped, events, samples, steps)


def solve_fold(
    theta: Array,
    t0: Array,
    path: _Path,
    idx: NDArray[np.int64],
    *,
    max_iter: int = 12,
    tol: float = 1e-12,
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Locate folds (limit points) of the branches through ``theta``, at any n in O(n).

    Unknowns theta (n) and the path fraction t; equations g(theta, t) = 0 and
    d_n(theta, t) = 0, where d_n = h_n - e^T H_ff^-1 e is the last LDL^T pivot of the
    Hessian (its Schur complement over the free block H_ff = H[:n-1, :n-1]): H is singular
    exactly where d_n vanishes while H_ff is positive definite, and at a fold H_ff is
    positive definite (the eigenvalues of H_ff interlace those of H strictly, the
    off-diagonal being -1). Newton on the bordered system, eliminated through H_ff: with
    v = (H_ff^-1 e, 1) (the null vector at the fold), d d_n / d theta_i =
    mu_i sin(c_i) v_i^2 and d d_n / dt = sum dh_i/dt v_i^2; each iteration is three
    tridiagonal solves and a 2 x 2 system, batched. Steps stop at ``tol`` or at the
    round-off floor of a long rod, 100 eps n. Returns the fold states, their t,
    and which members converged to a regular fold (the smallest eigenvalue zero relative
    to the next, :data:`FOLD_EIG_RATIO`, the next clearly positive: not a pitchfork or a
    saddle).
    """
    m, n = theta.shape
    k = n - 1
    th = np.array(theta, dtype=np.float64, copy=True)
    t = np.array(t0, dtype=np.float64, copy=True)
    dphi = path.dphi[idx][:, None]
    dmu = path.dlam[idx][:, None] * path.wn
    kd = E.stiffness_diagonal(n)
    ok = np.zeros(m, dtype=bool)
    live = np.arange(m)
    res_prev = np.full(m, np.inf)
    # the state is fixed to round-off only (about 100 eps n for a long rod)
    step_tol = max(tol, 100.0 * np.finfo(np.float64).eps * n)
    for it in range(max_iter):
        _, _, a, mu = path.at(idx[live], t[live])
        th_l = th[live]
        c = a - th_l
        sn, co = np.sin(c), np.cos(c)
        hd = kd + mu * co
        g = E.stiffness_product(th_l) - mu * sn
        g_t = -dmu[live] * sn - mu * co * dphi[live]
        h_t = dmu[live] * co - mu * sn * dphi[live]
        ml = live.size
        if k:
            e_last = np.zeros((ml, k))
            e_last[:, -1] = 1.0
            sol, pd3 = factor_and_solve(
                np.vstack([hd[:, :k]] * 3), np.vstack([-g[:, :k], -g_t[:, :k], e_last])
            )
            af, cf, uf = sol[:ml], sol[ml : 2 * ml], sol[2 * ml :]
            pd = pd3[:ml]
        else:
            af = cf = uf = np.zeros((ml, 0))
            pd = np.ones(ml, dtype=bool)
        u_last = uf[:, -1] if k else np.zeros(ml)
        a_last = af[:, -1] if k else np.zeros(ml)
        c_last = cf[:, -1] if k else np.zeros(ml)
        dn = hd[:, -1] - u_last
        v = np.concatenate([uf, np.ones((ml, 1))], axis=1)
        q = mu * sn * v**2
        a11, a12, b1 = dn, g_t[:, -1] - c_last, a_last - g[:, -1]
        a21 = np.sum(q * v, axis=1)
        a22 = np.sum(q[:, :k] * cf, axis=1) + np.sum(h_t * v**2, axis=1)
        b2 = -dn - np.sum(q[:, :k] * af, axis=1)
        det = a11 * a22 - a12 * a21
        good = pd & np.isfinite(det) & (det != 0.0)
        safe = np.where(good, det, 1.0)
        d_tip = (b1 * a22 - a12 * b2) / safe
        d_t = (a11 * b2 - a21 * b1) / safe
        step = np.concatenate([af + d_t[:, None] * cf + d_tip[:, None] * uf, d_tip[:, None]], 1)
        good &= np.all(np.isfinite(step), axis=1) & np.isfinite(d_t)
        step = np.where(good[:, None], step, 0.0)
        d_t = np.where(good, d_t, 0.0)
        big = np.max(np.abs(step), axis=1)
        scale = np.minimum(1.0, 0.3 / np.maximum(big, 1e-300))
        th[live] += scale[:, None] * step
        t[live] += scale * d_t
        rnorm = np.maximum(np.max(np.abs(g), axis=1), np.abs(dn))
        conv = good & (scale * np.maximum(big, np.abs(d_t)) <= step_tol) & (rnorm <= 1e-9)
        ok[live] = conv
        # drop members that converged, failed, or whose residual stopped shrinking
        diverging = (it >= 3) & (rnorm > 0.5 * res_prev[live])
        res_prev[live] = rnorm
        live = live[~conv & ~diverging & good]
        if live.size == 0:
            break
    _, _, a, mu = path.at(idx, t)
    hdiag = E.hessian_diagonal(th, a, mu)
    lam12 = two_smallest_eigenvalues(hdiag)
    # regular: lambda_1 = 0 relative to lambda_2 (which is ~ 1/n^2 for a long rod),
    # lambda_2 clearly positive
    floor = 1e-12 * (1.0 + np.max(np.abs(hdiag), axis=1))
    ok &= (lam12[:, 1] > floor) & (np.abs(lam12[:, 0]) <= FOLD_EIG_RATIO * lam12[:, 1])
    ok &= np.isfinite(t)
    return th, t, ok


FOLD_EIG_RATIO = 1e-3
"""A located fold is regular when its smallest Hessian eigenvalue is below this fraction of
the next one (the kernels use the same)."""


def _relax(
    theta: Array,
    idx: NDArray[np.int64],
    t_before: Array,
    t_after: Array,
    path: _Path,
    options: ContinuationOptions,
    events: list[BranchEvent],
    *,
    stop_at_fold: bool,
    skip: Array | None = None,
) -> Array:
    """Snap the members ``idx`` (in place): relax past the fold, or stop there.

    At a symmetric (pitchfork) point, where the cubic term along the critical direction
    vanishes, the new branches grow like the square root of the distance: the member
    then relaxes ``skip`` further along its path (half a normal step), toward a positive
    tip angle, instead of right next to the singular point. Returns the path fraction
    each member relaxed at.
    """
    before = theta[idx].copy()
    tb, ta = t_before, t_after
    phi_b, lam_b, a_b, m_b = path.at(idx, tb)
    hd = E.hessian_diagonal(before, a_b, m_b)
    margin, v = smallest_eigenpair(hd)
    t_mid = 0.5 * (tb + ta)
    phi_m, lam_m, _, _ = path.at(idx, t_mid)
    if stop_at_fold:
        for j, b in enumerate(idx):
            events.append(
                BranchEvent(
                    int(b),
                    float(t_mid[j]),
                    float(phi_m[j]),
                    float(lam_m[j]),
                    float(before[j, -1]),
                    float("nan"),
                    float(margin[j]),
                    "fold",
                    before[j],
                    before[j],
                )
            )
        return np.asarray(ta, dtype=np.float64)
    _, _, a_a, m_a = path.at(idx, ta)
    cubic = E.third_derivative_along(before, a_a, m_a, v)
    scale = np.sum(np.abs(m_a), axis=1) * np.max(np.abs(v), axis=1) ** 3
    symmetric = (
        np.abs(cubic) <= 1e-3 * scale
    )  # (nearly) a pitchfork: the robot is (nearly) straight
    # Which way to leave: at a fold (critical eigenvalue ~ 0) the cubic term decides;
    # where the state is already a saddle (critical eigenvalue clearly negative, as just
    # past a pitchfork) both ways descend: keep leaning the way the robot already leans,
    # and from an exactly symmetric state go toward a positive tip angle.
    lam_after, _ = smallest_eigenpair(E.hessian_diagonal(before, a_a, m_a))
    saddle = lam_after < -1e-6 * (1.0 + np.abs(margin))
    lean = np.sum(v * before, axis=1)
    leaning = np.abs(lean) > 1e-6  # below a micro-radian, round-off, not a lean
    lean_sign = np.where(leaning, np.sign(lean), 1.0)
    sign = np.where(
        saddle | symmetric, np.where(symmetric & ~leaning, 1.0, lean_sign), -np.sign(cubic)
    )
    if skip is not None and np.any(symmetric):
        ta = np.where(symmetric, np.minimum(ta + skip, 1.0), ta)
        _, _, a_a, m_a = path.at(idx, ta)
    start = before + options.kick * sign[:, None] * v
    res = minimize(start, a_a, m_a, xtol=options.xtol)
    theta[idx] = res.theta
    for j, b in enumerate(idx):
        jump = abs(res.theta[j, -1] - before[j, -1])
        kind = "snap" if jump >= options.snap_min_jump and not symmetric[j] else "bifurcation"
        events.append(
            BranchEvent(
                int(b),
                float(t_mid[j]),
                float(phi_m[j]),
                float(lam_m[j]),
                float(before[j, -1]),
                float(res.theta[j, -1]),
                float(margin[j]),
                kind,
                before[j],
                res.theta[j].copy(),
            )
        )
    return np.asarray(ta, dtype=np.float64)


@dataclass(frozen=True)
class PathResult:
    """Outcome of :func:`follow`: one state per waypoint.

    Attributes
    ----------
    theta : (K, n) array
        State at each waypoint reached (rad); rows after a stop are NaN.
    reached : int
        Number of waypoints reached (K unless stopped at a fold).
    stable : (K,) bool
        Hessian positive definite at each state.
    branch : (K,) int
        Branch index: 0 at the start, +1 after every snap or bifurcation.
    events : list of BranchEvent
        ``member`` is the index of the waypoint segment (the event lies between
        waypoints ``member`` and ``member + 1``).
    solves : int
        Batched corrector calls used (work measure).
    """

    theta: Array
    reached: int
    stable: NDArray[np.bool_]
    branch: NDArray[np.int64]
    events: list[BranchEvent]
    solves: int


def _add_segment_events(events: list[BranchEvent], new: list[BranchEvent], segment: int) -> int:
    """Append the events of waypoint segment ``segment`` to ``events``; returns how many.

    A pitchfork that fell on a waypoint is seen by the end of one segment and by the
    start of the next: it is reported once.
    """
    added = 0
    for ev in new:
        prev = events[-1] if events else None
        if (
            prev is not None
            and prev.kind == ev.kind == "bifurcation"
            and prev.member == segment - 1
            and ev.t <= 1e-6
            and prev.t >= 1.0 - 1e-6
        ):
            events[-1] = replace(prev, tip_after=ev.tip_after, theta_after=ev.theta_after)
            continue
        events.append(replace(ev, member=segment))
        added += 1
    return added


def follow(
    theta0: Array,
    psi: Array,
    w: Array,
    phis: Array,
    lams: Array,
    *,
    stop_at_fold: bool = False,
    options: ContinuationOptions = ContinuationOptions(),
    chunk: int = 16,
    max_chunk: int = 256,
    engine: str | None = None,
) -> PathResult:
    """Follow one robot's stable branch through a sequence of waypoints (phi_k, Lambda_k).

    Speculative batching: from the last accepted state, the next ``chunk`` waypoints are
    predicted along the tangent and corrected together in one batched Newton solve; the
    longest prefix that converged, is stable, and moves no angle more than ``jump_tol``
    from one waypoint to the next is accepted, and the chunk grows. Where even the first
    waypoint fails (next to a fold), the segment is handed to :func:`advance`, which
    halves its step, brackets the fold and snaps (or stops, with ``stop_at_fold``).

    Parameters
    ----------
    theta0 : (n,) array
        State at the first waypoint (relaxed first if it is not a stable equilibrium).
    psi : (n,) array
        Magnetization angles (rad).
    w : (n,) array
        Quadrature weights.
    phis, lams : (K,) arrays
        Field direction (rad) and Lambda at each waypoint.
    engine : str, optional
        ``"c"``, ``"numpy"`` or None (the default, :mod:`amscr_ros.model.accel`). The
        compiled march steps waypoint by waypoint (a direct corrector step, the adaptive
        :func:`advance` logic where that fails, folds located exactly) and hands each
        branch end back here to snap; both engines give the same states and events.
    """
    phis = np.asarray(phis, dtype=np.float64)
    lams = np.asarray(lams, dtype=np.float64)
    psi = np.asarray(psi, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    if resolve_engine(engine) == "c":
        return _follow_c(theta0, psi, w, phis, lams, stop_at_fold=stop_at_fold, options=options)
    n = psi.size
    k_total = phis.size
    wn = w / float(n * n)
    out = np.full((k_total, n), np.nan)
    stable = np.zeros(k_total, dtype=bool)
    branch = np.zeros(k_total, dtype=np.int64)
    events: list[BranchEvent] = []
    start = advance(
        np.asarray(theta0, dtype=np.float64)[None, :],
        psi,
        w,
        phi0=phis[0],
        lam0=lams[0],
        phi1=phis[0],
        lam1=lams[0],
        options=options,
    )
    out[0] = start.theta[0]
    stable[0] = True
    current_branch = len(start.events)
    branch[0] = current_branch
    events.extend(start.events)
    i, solves = 0, 0
    c = max(1, int(chunk))
    kstiff = E.stiffness_diagonal(n)
    while i < k_total - 1:
        j = min(i + c, k_total - 1)
        th_i = out[i]
        cth = (phis[i] - psi) - th_i
        co, si = np.cos(cth), np.sin(cth)
        mu_i = lams[i] * wn
        hd = (kstiff + mu_i * co)[None, :]
        rhs = np.stack([mu_i * co, wn * si])
        tang, _ = factor_and_solve(np.repeat(hd, 2, axis=0), rhs)
        dphi = phis[i + 1 : j + 1] - phis[i]
        dlam = lams[i + 1 : j + 1] - lams[i]
        pred = th_i + dphi[:, None] * tang[0] + dlam[:, None] * tang[1]
        alpha = phis[i + 1 : j + 1, None] - psi
        mu = lams[i + 1 : j + 1, None] * wn
        corr = newton_correct(pred, alpha, mu, xtol=options.xtol, max_iter=8)
        solves += 1
        before = np.vstack([th_i[None, :], corr.theta[:-1]])
        jump = np.max(np.abs(corr.theta - before), axis=1)
        ok = corr.converged & corr.stable & (jump <= options.jump_tol)
        n_ok = int(np.argmin(ok)) if not np.all(ok) else ok.size
        if n_ok:
            out[i + 1 : i + 1 + n_ok] = corr.theta[:n_ok]
            stable[i + 1 : i + 1 + n_ok] = True
            branch[i + 1 : i + 1 + n_ok] = current_branch
            i += n_ok
            c = min(2 * c, max_chunk) if n_ok == ok.size else max(1, n_ok)
            continue
        seg = advance(
            th_i[None, :],
            psi,
            w,
            phi0=phis[i],
            lam0=lams[i],
            phi1=phis[i + 1],
            lam1=lams[i + 1],
            stop_at_fold=stop_at_fold,
            options=options,
        )
        solves += seg.steps
        new_events = _add_segment_events(events, seg.events, i)
        if stop_at_fold and seg.stopped[0]:
            return PathResult(out, i + 1, stable, branch, events, solves)
        current_branch += new_events
        out[i + 1] = seg.theta[0]
        stable[i + 1] = True
        branch[i + 1] = current_branch
        i += 1
        c = max(1, int(chunk))
    return PathResult(out, k_total, stable, branch, events, solves)


MARCH_DONE, MARCH_FOLD, MARCH_STEPS = 0, 1, 2
"""Outcomes of the compiled march kernel (``_kernels.c``: rod_march)."""

_EVENT_KINDS = ("snap", "bifurcation", "fold")
"""The compiled kernel's event kinds, by code."""

MAX_ADAPTIVE_STEPS = 1_000_000
"""Adaptive steps per waypoint segment before the compiled march gives up (then numpy)."""


def kernel_options(options: ContinuationOptions) -> tuple[float | int, ...]:
    """``options`` as the compiled kernels take them, with this module's corrector settings.

    (max_step, max_lambda_step, min_step, jump_tol, xtol, kick, snap_min_jump, Newton max
    step, waypoint iterations (:func:`follow`: 8), adaptive-step iterations (newton_correct:
    12), step limit).
    """
    return (
        float(options.max_step),
        float(options.max_lambda_step),
        float(options.min_step),
        float(options.jump_tol),
        float(options.xtol),
        float(options.kick),
        float(options.snap_min_jump),
        0.5,
        8,
        12,
        MAX_ADAPTIVE_STEPS,
    )


def _kernel_event(raw: tuple[object, ...], n: int) -> tuple[bool, BranchEvent]:
    """(from the start relaxation, the event) of one event tuple of the compiled march."""
    start, seg, t, phi, lam, tip_b, tip_a, margin, kind, th_b, th_a = raw
    ev = BranchEvent(
        int(seg),  # type: ignore[call-overload]
        float(t),  # type: ignore[arg-type]
        float(phi),  # type: ignore[arg-type]
        float(lam),  # type: ignore[arg-type]
        float(tip_b),  # type: ignore[arg-type]
        float(tip_a),  # type: ignore[arg-type]
        float(margin),  # type: ignore[arg-type]
        _EVENT_KINDS[int(kind)],  # type: ignore[call-overload]
        np.frombuffer(th_b, dtype=np.float64, count=n).copy(),  # type: ignore[call-overload]
        np.frombuffer(th_a, dtype=np.float64, count=n).copy(),  # type: ignore[call-overload]
    )
    return bool(start), ev


def _follow_c(
    theta0: Array,
    psi: Array,
    w: Array,
    phis: Array,
    lams: Array,
    *,
    stop_at_fold: bool,
    options: ContinuationOptions,
) -> PathResult:
    """:func:`follow` by the compiled march: the same steps, snaps and events."""
    ck = compiled()
    assert ck is not None  # resolve_engine checked it
    n = psi.size
    k_total = phis.size
    wn = np.ascontiguousarray(w / float(n * n))
    psi_c = np.ascontiguousarray(psi)
    phis_c = np.ascontiguousarray(phis)
    lams_c = np.ascontiguousarray(lams)
    out = np.full((k_total, n), np.nan)
    th = np.array(theta0, dtype=np.float64, copy=True).reshape(n)
    opts = kernel_options(options)
    events: list[BranchEvent] = []
    start_events = 0
    seg, t, solves, check = 0, 0.0, 0, True
    while True:
        status, stop, t_stop, _, raw = ck.march(
            th, psi_c, wn, phis_c, lams_c, out, seg, t, check, stop_at_fold, opts
        )
        solves += 1
        for item in raw:
            from_start, ev = _kernel_event(item, n)
            if from_start:
                events.append(ev)
                start_events += 1
            else:
                _add_segment_events(events, [ev], ev.member)
        if status != MARCH_STEPS:
            break
        # a segment the kernel gave up on (its step limit): the numpy path finishes it
        i = int(stop)
        dphi, dlam = phis[i + 1] - phis[i], lams[i + 1] - lams[i]
        seg_res = advance(
            th[None, :], psi, w, phi0=phis[i] + t_stop * dphi, lam0=lams[i] + t_stop * dlam,
            phi1=phis[i + 1], lam1=lams[i + 1], stop_at_fold=stop_at_fold, options=options,
        )  # fmt: skip
        solves += seg_res.steps
        _add_segment_events(events, seg_res.events, i)
        th = seg_res.theta[0].copy()
        out[i + 1] = th
        if stop_at_fold and seg_res.stopped[0]:
            status, stop = MARCH_FOLD, i
            break
        seg, t, check = i + 1, 0.0, False
        if seg >= k_total - 1:
            break
    reached = k_total if status != MARCH_FOLD else int(stop) + 1
    stable = np.zeros(k_total, dtype=bool)
    stable[:reached] = True
    # branch index at each waypoint: +1 after every snap or bifurcation before it
    branch = np.full(k_total, start_events, dtype=np.int64)
    for ev in events[start_events:]:
        if ev.kind != "fold":
            branch[ev.member + 1 :] += 1
    return PathResult(out, reached, stable, branch, events, solves)
