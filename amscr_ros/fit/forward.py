"""The forward model of a fit: the robot's quasi-static response along a recorded history.

Given the field recorded at each sample (direction and magnitude, the rig's frame) and a
:class:`~amscr_ros.fit.parameters.FitPoint`, :func:`predict` returns the tip angle the
camera should measure at each sample, its derivative with respect to every continuous
parameter, and the snaps (folds) the model meets, with the derivative of their time.

Model
-----
The field the robot feels is ``H = Rz(field_offset) diag(gain_x, gain_y) H_rec(t - delay)``
(:func:`field_model`); the robot starts straight with no field (ramped up to the first
sample's field if that is not zero, :func:`amscr_ros.model.response.ramp_up`) and follows
its branch by continuation from sample to sample, snapping where a branch ends
(:func:`amscr_ros.model.follow`): it follows the same branch the run did and snaps where
the model says. The measured angle is the tip angle plus ``camera_offset``.

Derivatives
-----------
No finite differences: on a stable branch the equilibrium theta*(p) satisfies
``g(theta*, p) = 0`` with the tridiagonal Hessian H positive definite, so
``d theta / dp = -H^-1 dg/dp`` (implicit function theorem; one batched tridiagonal solve
for all samples), with, for ``c_i = phi - psi_i - theta_i`` and ``mu_i = Lambda w_i / n^2``::

    dg/dphi = -mu cos c,   dg/dLambda = -(w / n^2) sin c,   dg/dpsi_tip = mu cos c dpsi/dpsi_tip

At a fold (smallest eigenvalue 0, eigenvector v) the fold moves along the path by
``dtau/dp = -v.(dg/dp) / v.(dg/dtau)`` (the path fraction ``tau`` between two samples),
which gives the derivative of the snap's time. Both are exact to the solver's tolerance
(test/fit/test_forward.py compares them with finite differences).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.fit.parameters import CONTINUOUS, FitPoint
from amscr_ros.model import Pattern, Robot, follow
from amscr_ros.model import energy as E
from amscr_ros.model.continuation import ContinuationOptions
from amscr_ros.model.linalg import factor_and_solve, smallest_eigenpair
from amscr_ros.model.patterns import PATTERN_SHAPES
from amscr_ros.model.response import ramp_up

Array = NDArray[np.float64]

COLUMN = {name: k for k, name in enumerate(CONTINUOUS)}
"""Column of each continuous parameter in the Jacobians."""
P = len(CONTINUOUS)


# ----------------------------------------------------------------------------- kernels
def wrap_angle(x: Array) -> Array:
    """Angles (rad) wrapped to (-pi, pi]."""
    return np.asarray(-(np.remainder(-np.asarray(x) + np.pi, 2.0 * np.pi) - np.pi))


@dataclass(frozen=True)
class ModelField:
    """The field the model robot feels at each sample, with its derivatives.

    Attributes
    ----------
    phi : (K,) array
        Direction, rad (unwrapped near the recorded one).
    magnitude : (K,) array
        Magnitude, A/m.
    dphi, dmag : (K, P) arrays
        Their derivatives with respect to the continuous parameters (:data:`COLUMN`).
    """

    phi: Array
    magnitude: Array
    dphi: Array
    dmag: Array


def field_model(
    phi_rec: Array,
    mag_rec: Array,
    point: FitPoint,
    *,
    dphi_rec_dt: Array | None = None,
    dmag_rec_dt: Array | None = None,
) -> ModelField:
    """``H = Rz(field_offset) diag(gain_x, gain_y) H_rec`` per sample.

    Parameters
    ----------
    phi_rec, mag_rec : (K,) arrays
        Recorded direction (rad) and magnitude (A/m) at ``t - delay``.
    point : FitPoint
    dphi_rec_dt, dmag_rec_dt : (K,) arrays, optional
        Rates of the recorded field (rad/s, A/m/s) at ``t - delay``, for the derivative
        with respect to ``delay_s`` (zero without them).
    """
    gx, gy = point.gain_x, point.gain_y
    s, c = np.sin(phi_rec), np.cos(phi_rec)
    q = gx * gx * s * s + gy * gy * c * c
    root = np.sqrt(q)
    phi_g = phi_rec + wrap_angle(np.arctan2(gx * s, gy * c) - phi_rec)
    phi = phi_g + point.field_offset_rad
    mag = mag_rec * root
    k = phi_rec.size
    dphi = np.zeros((k, P))
    dmag = np.zeros((k, P))
    dphi[:, COLUMN["field_offset_deg"]] = 1.0
    dphi[:, COLUMN["gain_x"]] = gy * s * c / q
    dphi[:, COLUMN["gain_y"]] = -gx * s * c / q
    dmag[:, COLUMN["gain_x"]] = mag_rec * gx * s * s / root
    dmag[:, COLUMN["gain_y"]] = mag_rec * gy * c * c / root
    if dphi_rec_dt is not None and dmag_rec_dt is not None:
        # phi_g(phi_rec): d phi_g / d phi_rec = gx gy / q; |H| = mag_rec root(phi_rec)
        dphig = gx * gy / q
        droot = (gx * gx - gy * gy) * s * c / root
        dphi[:, COLUMN["delay_s"]] = -dphig * dphi_rec_dt
        dmag[:, COLUMN["delay_s"]] = -(dmag_rec_dt * root + mag_rec * droot * dphi_rec_dt)
    return ModelField(phi, mag, dphi, dmag)


def equilibrium_derivatives(
    theta: Array, phi: Array, lam: Array, psi: Array, weights: Array, dpsi: Array
) -> Array:
    """Derivatives of the tip angle of equilibria with respect to (phi, Lambda, psi_tip).

    Parameters
    ----------
    theta : (K, n) array
        Stable equilibria (rad).
    phi, lam : (K,) arrays
        Field direction (rad) and Lambda of each.
    psi, weights : (n,) arrays
        Magnetization angles (rad) and quadrature weights.
    dpsi : (n,) array
        d psi / d psi_tip.

    Returns
    -------
    (K, 3) array
        d theta_n / d phi, d theta_n / d Lambda, d theta_n / d psi_tip.
    """
    k, n = theta.shape
    wn = weights / float(n * n)
    c = phi[:, None] - psi - theta
    co, si = np.cos(c), np.sin(c)
    mu = lam[:, None] * wn
    hd = E.stiffness_diagonal(n) + mu * co
    rhs = np.vstack([mu * co, np.broadcast_to(wn, (k, n)) * si, -mu * co * dpsi])
    sol, _ = factor_and_solve(np.vstack([hd, hd, hd]), rhs)
    return np.column_stack([sol[:k, -1], sol[k : 2 * k, -1], sol[2 * k :, -1]])


def fold_derivatives(
    theta: Array, phi: float, lam: float, psi: Array, weights: Array, dpsi: Array
) -> Array:
    """``v . dg/d(phi, Lambda, psi_tip)`` at a fold, v its critical eigenvector.

    Parameters
    ----------
    theta : (n,) array
        The state at the fold (rad).
    phi, lam : float
        Field direction (rad) and Lambda at the fold.
    psi, weights, dpsi : (n,) arrays
        As :func:`equilibrium_derivatives`.

    Returns
    -------
    (3,) array
    """
    n = theta.size
    wn = weights / float(n * n)
    c = phi - psi - theta
    co, si = np.cos(c), np.sin(c)
    mu = lam * wn
    _, vec = smallest_eigenpair((E.stiffness_diagonal(n) + mu * co)[None, :])
    v = vec[0]
    return np.array([v @ (-mu * co), v @ (-wn * si), v @ (mu * co * dpsi)])


# ------------------------------------------------------------------------ the model
@dataclass(frozen=True)
class PredictedSnap:
    """A snap the model meets between samples ``index`` and ``index + 1``.

    Attributes
    ----------
    index : int
        Sample before the fold.
    t_s : float
        Time of the fold (sample clock, s).
    dt_dp : (P,) array
        Its derivative with respect to the continuous parameters, s per unit.
    tip_before_rad, tip_after_rad : float
        Tip angle at the fold and on the new branch (as measured: camera offset added).
    phi_model_rad : float
        Field direction of the fold in the model's frame.
    """

    index: int
    t_s: float
    dt_dp: Array
    tip_before_rad: float
    tip_after_rad: float
    phi_model_rad: float

    @property
    def sign(self) -> int:
        """+1 for a jump to a larger tip angle, -1 otherwise."""
        return 1 if self.tip_after_rad > self.tip_before_rad else -1


@dataclass(frozen=True)
class Prediction:
    """What the model says of one run at one :class:`FitPoint`.

    Attributes
    ----------
    tip : (K,) array
        Predicted measurement (tip angle + camera offset), rad.
    jac : (K, P) array or None
        d tip / d parameter (columns :data:`COLUMN`), rad per unit.
    branch : (K,) int array
        Branch index of each sample (increments at every snap or bifurcation).
    stable : (K,) bool array
    snaps : tuple of PredictedSnap
    field : ModelField
    """

    tip: Array
    jac: Array | None
    branch: NDArray[np.int64]
    stable: NDArray[np.bool_]
    snaps: tuple[PredictedSnap, ...]
    field: ModelField


def robot_at(robot: Robot, point: FitPoint) -> Robot:
    """``robot`` with the point's Lambda, psi_tip and n (the pattern's shape kept)."""
    pat = robot.pattern
    pattern = (
        Pattern(pat.name, point.psi_tip_rad, pat.samples_rad, pat.scale, pat.offset_rad)
        if pat.name in PATTERN_SHAPES and pat.name != "uniform"
        else pat
    )
    return robot.with_(params=robot.params.with_lambda(point.lam), pattern=pattern, n=point.n)


def psi_tip_derivative(robot: Robot) -> Array:
    """(n,) d psi_i / d psi_tip of ``robot``'s pattern (zero where it has no tip angle)."""
    pat = robot.pattern
    if pat.name not in PATTERN_SHAPES or pat.name == "uniform":
        return np.zeros(robot.n)
    return pat.scale * PATTERN_SHAPES[pat.name](robot.s_nodes)


def predict(
    robot: Robot,
    t_s: Array,
    phi_rec: Array,
    mag_rec: Array,
    point: FitPoint,
    *,
    dphi_rec_dt: Array | None = None,
    dmag_rec_dt: Array | None = None,
    jacobian: bool = True,
    options: ContinuationOptions = ContinuationOptions(),
) -> Prediction:
    """The model's answer to one recorded history.

    Parameters
    ----------
    robot : Robot
        The robot's geometry, pattern shape and discretization (Lambda, psi_tip and n
        come from ``point``).
    t_s : (K,) array
        Sample times, s, increasing.
    phi_rec, mag_rec : (K,) arrays
        Recorded field direction (rad, unwrapped) and magnitude (A/m) at ``t - delay``.
    point : FitPoint
    dphi_rec_dt, dmag_rec_dt : (K,) arrays, optional
        Rates of the recorded field at ``t - delay`` (for the ``delay_s`` derivative).
    jacobian : bool
        Also compute the derivatives.
    options : ContinuationOptions
        Step control of the branch following.
    """
    rob = robot_at(robot, point)
    fld = field_model(phi_rec, mag_rec, point, dphi_rec_dt=dphi_rec_dt, dmag_rec_dt=dmag_rec_dt)
    per_field = rob.params.lam_per_field
    lams = per_field * fld.magnitude
    psi, weights = rob.psi, rob.weights
    theta0 = np.zeros(rob.n)
    if lams[0] > 0.0:
        theta0 = ramp_up(rob, float(fld.phi[0]), float(lams[0]), options=options).theta[-1]
    path = follow(theta0, psi, weights, fld.phi, lams, options=options)
    tip = path.theta[:, -1] + point.camera_offset_rad
    dpsi = psi_tip_derivative(rob)
    # dLambda/dp: Lambda = lam_per_field(lam) |H|, lam_per_field proportional to lam
    dlam = per_field * fld.dmag
    dlam[:, COLUMN["lambda"]] += fld.magnitude * per_field / point.lam
    jac = None
    if jacobian:
        d = equilibrium_derivatives(path.theta, fld.phi, lams, psi, weights, dpsi)
        jac = d[:, :1] * fld.dphi + d[:, 1:2] * dlam
        jac[:, COLUMN["psi_tip_deg"]] += d[:, 2]
        jac[:, COLUMN["camera_offset_deg"]] = 1.0
    snaps = []
    for ev in path.events:
        if ev.kind != "snap":
            continue
        k, tau = int(ev.member), float(ev.t)
        dt_dp = np.zeros(P)
        if jacobian and k + 1 < t_s.size:
            gp = fold_derivatives(ev.theta_before, ev.phi, ev.lam, psi, weights, dpsi)
            dphi_p = (1.0 - tau) * fld.dphi[k] + tau * fld.dphi[k + 1]
            dlam_p = (1.0 - tau) * dlam[k] + tau * dlam[k + 1]
            num = gp[0] * dphi_p + gp[1] * dlam_p
            num[COLUMN["psi_tip_deg"]] += gp[2]
            den = gp[0] * (fld.phi[k + 1] - fld.phi[k]) + gp[1] * (lams[k + 1] - lams[k])
            if den != 0.0:
                dt_dp = -(t_s[k + 1] - t_s[k]) * num / den
        t_fold = t_s[k] + tau * (t_s[k + 1] - t_s[k]) if k + 1 < t_s.size else t_s[k]
        snaps.append(
            PredictedSnap(
                k,
                float(t_fold),
                dt_dp,
                float(ev.tip_before + point.camera_offset_rad),
                float(ev.tip_after + point.camera_offset_rad),
                float(ev.phi),
            )
        )
    return Prediction(tip, jac, path.branch, path.stable, tuple(snaps), fld)


__all__ = [
    "COLUMN",
    "ModelField",
    "PredictedSnap",
    "Prediction",
    "equilibrium_derivatives",
    "field_model",
    "fold_derivatives",
    "predict",
    "psi_tip_derivative",
    "robot_at",
    "wrap_angle",
]
