"""Every tolerance of the test/model suite, in one place, each with its reason.

Tests get them through the ``tol`` fixture (test/model/conftest.py); nothing else in
test/model writes a tolerance literal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tolerances:
    exact: float = 1e-12
    """Pure floating-point round-off of a few operations on O(1) numbers."""

    # --- kernels against naive references -------------------------------------------
    fd_step: float = 1e-5
    """Central-difference step (rad): truncation h^2 |e'''| ~ 1e-10 vs round-off eps/h ~ 1e-11."""
    fd_gradient_rel: float = 1e-8
    """|g - g_fd| / (1 + |g|) for central differences of the energy."""
    fd_hessian_rel: float = 1e-8
    """|H - H_fd| / (1 + |H|) for central differences of the gradient."""
    energy_split_rel: float = 1e-13
    """elastic + magnetic vs total and vs a loop over segments (pure round-off)."""
    solve_rel: float = 1e-10
    """factor_and_solve vs numpy.linalg.solve on well-conditioned matrices (cond < 1e4)."""
    eig_abs: float = 1e-10
    """smallest eigenvalue / eigenvector vs numpy.linalg.eigh (matrix entries O(1))."""
    pd_margin: float = 1e-8
    """Random matrices whose smallest eigenvalue is closer to 0 than this are not judged."""

    # --- solvers -------------------------------------------------------------------
    gradient_rel: float = 1e-9
    """|g|_inf / (|K theta|_inf + max mu) at a reported equilibrium (xtol 1e-10 in angles)."""
    minimize_vs_scipy: float = 1e-7
    """Angles (rad) of minimize(n_free) vs scipy.optimize.minimize (gtol 1e-12)."""
    max_minimize_iterations: int = 50
    """minimize from straight, default robot, random phi (measured max: 10)."""
    reference_sweep_solves: int = 90
    """respond() 0 -> 360 -> -360 -> 0 deg in 0.5 deg, default robot: measured 42 solves at
    12f4437 (141 at 5366b09); ~2x."""

    # --- physics -------------------------------------------------------------------
    linear_theory_rel_per_lambda: float = 1.01
    """Small Lambda: |theta - theta_lin|_inf <= ||K^-1 diag(mu)||_inf |theta|_inf
    <= Lambda (n + 1) / (2 n) |theta|_inf; this factor (times that bound) allows O(Lambda^2)."""
    order_tol: float = 0.2
    """Observed convergence order within +-0.2 of the stated one."""
    buckling_rel: float = 1e-9
    """buckling_lambda vs bisection on positive definiteness (bisection to 1e-12)."""
    elastica_vs_shooting: float = 1e-8
    """solve_elastica (tol 1e-10) vs an independent shooting solution (rtol 1e-12), tip in rad."""
    n1_analytic: float = 1e-12
    """n = 1: residual of theta = Lambda w sin(phi - theta - psi) (rad)."""

    # --- equivalences, histories ---------------------------------------------------
    round_off: float = 1e-9
    """Exact equivalences and repeated states: Newton converged to xtol = 1e-10."""
    fold_phi: float = 1e-6
    """Snap.phi_rad vs the fold of the extended system (continuation min_step = 1e-9)."""
    fold_offset: float = 1e-4
    """A sweep ending this far (rad) before / after the fold gives no snap / one snap."""
    fold_residual: float = 1e-11
    """Residual of the extended fold system at the accepted root."""
    bifurcation_lam_rel: float = 1e-6
    """Lambda of the reported pitchfork vs buckling_lambda (continuation brackets it to ~1e-9)."""
    fold_tip: float = 1e-3
    """Tip at a reported snap vs at the fold (rad): the branch is ~ parabolic in phi there, so a
    phi error of min_step = 1e-9 moves the tip by ~ sqrt(1e-9); measured 3e-5."""
    near_fold_margin: float = 1e-2
    """Smallest Hessian eigenvalue 1e-4 rad before a fold: ~ sqrt(1e-4) x O(0.1)."""
    first_order_gap: float = 2e-3
    """Tip (rad) of n = 1000 vs n = 2000 (paper, first order: ~ 1/n x O(1))."""
    wrap_step_deg: float = 5.0
    """Largest tip change between 0.5 deg waypoints off a snap (measured: 2.5 deg at a fold)."""

    # --- workspace, design, maps ---------------------------------------------------
    workspace_agree: float = 1e-6
    """workspace vs workspace_batch: extremes and snap phi (rad)."""
    calibration_lam_rel: float = 1e-6
    target_deg_abs: float = 1e-4
    plateau_deg: float = 0.1
    """model.md: the plateau is where |theta_max-| is within 0.1 deg of the optimum."""
    parabola: float = 1e-12
    """refine_extreme on exact parabolas (round-off of three-point divided differences)."""
    engines_energy: float = 1e-9
    """Map energies of the compiled kernel vs the numpy path: both Newton to xtol 1e-10 (the
    compiled one's energies at the final iterate, numpy's with the phase one step before);
    measured 2e-10 above the convexity limit, 1e-11 below."""
    engines_state: float = 1e-9
    """States (rad) of the compiled march vs the numpy path: both correct to xtol 1e-10
    (measured 1e-13 on the reference sweep)."""
    engines_fold_phi: float = 1e-9
    """Snap phi of both engines: the same exact fold (Newton to 1e-12) + min_step / 2."""
    march_newton_per_waypoint: float = 3.0
    """Compiled march, reference sweep: Newton iterations per waypoint (measured 2.2: a
    tangent predictor over 0.5 deg, then two iterations, the second confirming)."""
    exact_fold_tip: float = 1e-9
    """Tip (rad) at a snap vs the fold of the extended system (root, xtol 1e-13): the snap
    now starts from the located fold state itself, at every n."""
    small_sincos_ulp: float = 1.0
    """fdlibm's sin/cos kernels on |x| <= pi/4: within one ulp of the correctly rounded value."""
    map_energy_abs: float = 1e-9
    """E* vs scipy.optimize.minimize (BFGS, gtol 1e-12).

    Energies are O(1), quadratic near a minimum.
    """
    circle_residual_mm: float = 1e-6
    arc_fine_mm: float = 1e-6
    csv_mm: float = 1e-6
    """CSV is written with 6 decimals."""
    svg_mm: float = 1e-3
    """SVG coordinates are written with 4 decimals."""
    """Mold arc end with 20001 points (trapezoid error bound ~2e-8 mm)."""


TOL = Tolerances()
DEG = float(np.pi / 180.0)
