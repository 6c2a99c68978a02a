"""Estimate the free parameters from recorded runs: least squares with snaps handled.

What is fitted (one vector of residuals for all runs, one set of parameters)
---------------------------------------------------------------------------
- every *steady* sample outside the snap windows: ``(measured - predicted) / sigma`` (both
  absolute angles: a posture curled one turn further is another posture, not a match)
  (sigma: the tracker's noise, estimated from the residuals themselves, 1.4826 MAD);
- every measured snap as one observation of the fold's *time*:
  ``(t_predicted - t_measured) / sd`` with ``sd = gap / sqrt(12)`` (the fold lies somewhere
  between the two frames around the jump).

Why snaps are handled this way (test/fit/test_snaps.py shows each claim)
--------------------------------------------------------------------------
A snap predicted one frame away from the measured one puts a sample on the other branch:
a residual of ~200 deg that jumps discontinuously with the parameters. Plain least
squares over every sample is then dominated by whichever samples happen to lie between
the two folds (and its cost is a staircase in the parameters). So:

1. samples within ``snap_window_deg`` of field direction (and ``snap_window_s``) of a
   *measured* snap and of a *predicted* one are left out. The windows around predicted
   snaps move with the parameters, so they are fixed for one inner least-squares solve and
   recomputed between solves (an outer loop, until they stop changing): within a solve the
   objective is smooth;
2. the information of the snap itself is kept, as the fold-time observation above: it is a
   smooth function of the parameters (its exact derivative comes from the fold condition,
   :mod:`amscr_ros.fit.forward`) and weighs exactly what one frame's timing is worth;
3. a soft-L1 loss (``f_scale`` sigmas) bounds what any one sample can do (a frame the tracker
   got wrong, or a branch mismatch far from the start while the windows catch up).

Uncertainty
-----------
The 95 % interval of each parameter comes from the Jacobian at the optimum
(``cov = s^2 (J^T W J)^-1``, W the loss's weights, Student t), checked by a bootstrap over
sweep segments: a *block wild bootstrap* (each resample keeps every sample and fold
observation and flips the residuals of whole segments of the sweep,
:class:`~amscr_ros.fit.data.RunData` ``blocks``, with one random sign per segment, so the
correlation along a segment is kept; each fold observation is a segment of its own).
Resampling the segments themselves (a pairs bootstrap) would be wrong here: the few fold
observations carry much of the information, and a resample that happens to miss one
answers a different question. Each resample is solved by one Gauss-Newton step from the
optimum, or refitted in full (``bootstrap_refits``). Residuals that are correlated along
the sweep (a tracker bias that depends on the posture, an unmodelled lag) make the
bootstrap wider than the Jacobian; the reported interval is the wider of the two.

``n`` is an integer: with ``n`` free, the continuous parameters are fitted for each
candidate n and the interval of n is every n whose cost is within the chi-square
quantile of the best (a profile likelihood).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.stats import chi2 as chi2_dist
from scipy.stats import t as student_t

from amscr_ros.fit.data import DataOptions, MeasuredSnap, RunData
from amscr_ros.fit.errors import FitInputError
from amscr_ros.fit.forward import COLUMN, PredictedSnap, Prediction, predict, robot_at
from amscr_ros.fit.parameters import (
    PARAMETERS,
    FitPoint,
    initial_point,
    resolve_fixed,
    resolve_free,
)
from amscr_ros.model import Robot
from amscr_ros.model.continuation import ContinuationOptions

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SnapHandling:
    """How samples near snaps and the snaps themselves enter the fit.

    Attributes
    ----------
    windows : bool
        Leave out the samples near measured and predicted snaps.
    fold_times : bool
        Fit each measured snap's time as an observation.
    loss : str
        ``soft_l1`` (bounded influence) or ``linear`` (plain least squares).
    """

    windows: bool
    fold_times: bool
    loss: str


SNAP_HANDLING: dict[str, SnapHandling] = {
    "windows+fold_times": SnapHandling(True, True, "soft_l1"),
    "windows": SnapHandling(True, False, "soft_l1"),
    "robust": SnapHandling(False, False, "soft_l1"),
    "none": SnapHandling(False, False, "linear"),
}
"""The ways of handling snaps; the default is the first (test/fit/test_snaps.py compares
them on runs with known parameters)."""


@dataclass(frozen=True)
class FitOptions:
    """Options of :func:`fit_runs`.

    Attributes
    ----------
    free : tuple of str, optional
        Parameters to estimate (:data:`~amscr_ros.fit.parameters.PARAMETERS`); default
        :data:`~amscr_ros.fit.parameters.DEFAULT_FREE`.
    fixed : tuple of (str, float)
        Parameters held at given values instead of the configured robot's and the nominal
        rig's (display units: deg for angles), e.g. a field offset known from another run.
    snaps : str
        How snaps are handled, a key of :data:`SNAP_HANDLING`.
    data : DataOptions
        How the runs were read (snap threshold, transients, bootstrap blocks).
    snap_window_deg, snap_window_s : float
        Samples this close (field direction, deg; time, s) to a measured or predicted
        snap are not fitted (>= 0).
    f_scale : float
        Soft-L1 scale in sigmas (> 0): residuals well below it count as in least squares.
    confidence : float
        Level of the intervals, in (0, 1).
    bootstrap : int
        Bootstrap resamples (0 = none).
    bootstrap_refits : int
        Of those, how many are refitted in full (nonlinear) instead of one linear step.
    seed : int
        Seed of the bootstrap.
    max_outer : int
        Window updates at most.
    n_range : (int, int)
        Candidates of ``n`` when it is free.
    correlation_limit : float
        Pairs of parameters more correlated than this are reported as not separable
        from these runs.
    initial_sigma_deg : float
        Noise of a measurement assumed before the first estimate, deg.
    continuation : ContinuationOptions
        Step control of the model's branch following.
    """

    free: tuple[str, ...] | None = None
    fixed: tuple[tuple[str, float], ...] = ()
    snaps: str = "windows+fold_times"
    data: DataOptions = field(default_factory=DataOptions)
    snap_window_deg: float = 3.0
    snap_window_s: float = 0.05
    f_scale: float = 3.0
    confidence: float = 0.95
    bootstrap: int = 400
    bootstrap_refits: int = 0
    seed: int = 0
    max_outer: int = 6
    n_range: tuple[int, int] = (2, 60)
    correlation_limit: float = 0.95
    initial_sigma_deg: float = 0.5
    continuation: ContinuationOptions = field(default_factory=ContinuationOptions)

    def __post_init__(self) -> None:
        def finite(name: str, low: float, *, open_low: bool = False) -> None:
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v)
            ok = ok and (v > low if open_low else v >= low)
            if not ok:
                rel = ">" if open_low else ">="
                raise FitInputError(f"{name} must be a finite number {rel} {low:g}, got {v!r}")

        if self.snaps not in SNAP_HANDLING:
            raise FitInputError(
                f"unknown snap handling {self.snaps!r}; known: {', '.join(SNAP_HANDLING)}"
            )
        finite("snap_window_deg", 0.0)
        finite("snap_window_s", 0.0)
        finite("f_scale", 0.0, open_low=True)
        finite("initial_sigma_deg", 0.0, open_low=True)
        if not (isinstance(self.confidence, float) and 0.0 < self.confidence < 1.0):
            raise FitInputError(f"confidence must be in (0, 1), got {self.confidence!r}")
        for name, low in (("bootstrap", 0), ("bootstrap_refits", 0), ("max_outer", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise FitInputError(f"{name} must be a whole number >= {low}, got {v!r}")
        if self.bootstrap_refits > self.bootstrap:
            raise FitInputError(
                f"bootstrap_refits ({self.bootstrap_refits}) cannot exceed bootstrap "
                f"({self.bootstrap})"
            )
        lo, hi = self.n_range
        if not (isinstance(lo, int) and isinstance(hi, int) and 1 <= lo <= hi <= 2000):
            raise FitInputError(
                f"n_range must be whole numbers 1 <= lo <= hi <= 2000, got {self.n_range!r}"
            )
        if not 0.0 < self.correlation_limit < 1.0:
            raise FitInputError(
                f"correlation_limit must be in (0, 1), got {self.correlation_limit!r}"
            )


# ----------------------------------------------------------------------- results
@dataclass(frozen=True)
class Estimate:
    """One estimated parameter, in display units (deg for angles).

    Attributes
    ----------
    name, unit : str
    value : float
    initial : float
        The configured robot's value (or the rig's nominal).
    se : float
        Standard error from the Jacobian.
    low, high : float
        The reported interval: the wider of ``jacobian`` and ``bootstrap``.
    jacobian, bootstrap : (float, float)
        The two intervals (``bootstrap`` is NaN without resamples).
    bootstrap_se : float
        Standard deviation of the bootstrap resamples (NaN without them).
    """

    name: str
    unit: str
    value: float
    initial: float
    se: float
    low: float
    high: float
    jacobian: tuple[float, float]
    bootstrap: tuple[float, float]
    bootstrap_se: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly."""
        return {
            "value": self.value,
            "low": self.low,
            "high": self.high,
            "se": self.se,
            "initial": self.initial,
            "unit": self.unit,
            "interval_jacobian": list(self.jacobian),
            "interval_bootstrap": list(self.bootstrap),
            "se_bootstrap": self.bootstrap_se,
        }


@dataclass(frozen=True)
class SnapComparison:
    """A measured snap and the model's before (configured robot) and after the fit.

    Angles in deg (field direction in the recorded frame), times in s.
    """

    run: str
    t_s: float
    phi_deg: float
    tip_before_deg: float
    tip_after_deg: float
    initial_phi_deg: float
    fitted_phi_deg: float
    fitted_dt_s: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly."""
        return {
            "bag": self.run,
            "t_s": self.t_s,
            "measured_phi_deg": self.phi_deg,
            "measured_tip_before_deg": self.tip_before_deg,
            "measured_tip_after_deg": self.tip_after_deg,
            "configured_phi_deg": self.initial_phi_deg,
            "fitted_phi_deg": self.fitted_phi_deg,
            "fitted_minus_measured_s": self.fitted_dt_s,
        }


@dataclass(frozen=True, eq=False)
class FitResult:
    """The outcome of :func:`fit_runs`.

    Attributes
    ----------
    success : bool
        The solver converged and every measured snap has a predicted one.
    message : str
    robot, initial_robot : Robot
        The fitted robot and the configured one.
    point, initial : FitPoint
        Every parameter, fitted and configured (internal units).
    free : tuple of str
    estimates : dict of str to Estimate
        The free parameters (plus ``magnetization_a_per_m`` when ``lambda`` is free).
    correlation : (p, p) array
        Between the free continuous parameters (in ``correlated_names`` order).
    correlated_names : tuple of str
    not_separable : tuple of (str, str, float)
        Pairs with |correlation| above the limit.
    rms_before_deg, rms_after_deg : float
        RMS of the fitted samples' residuals with the configured and the fitted model.
    rms_all_before_deg, rms_all_after_deg : float
        The same over every steady sample (snap windows included).
    sigma_deg : float
        Noise of one measurement, estimated from the residuals.
    snap_chi2 : float
        Mean squared standardized fold-time residual (about 1 when the timing is right).
    snaps : tuple of SnapComparison
    unmatched_predicted : int
        Predicted snaps with no measured one (fitted model).
    samples : dict of str to int
        ``fitted``, ``snap_window``, ``transient``, ``before_field``, ``snaps``.
    runs : tuple of RunData
    predictions, initial_predictions : tuple of Prediction
    masks : tuple of bool arrays
        The samples fitted in each run.
    n_profile : tuple of (int, float)
        (n, cost) when n was free.
    bootstrap_kind : str
    nfev : int
    elapsed_s : float
    notes : tuple of str
    """

    success: bool
    message: str
    robot: Robot
    initial_robot: Robot
    point: FitPoint
    initial: FitPoint
    free: tuple[str, ...]
    estimates: dict[str, Estimate]
    correlation: Array
    correlated_names: tuple[str, ...]
    not_separable: tuple[tuple[str, str, float], ...]
    rms_before_deg: float
    rms_after_deg: float
    rms_all_before_deg: float
    rms_all_after_deg: float
    sigma_deg: float
    snap_chi2: float
    snaps: tuple[SnapComparison, ...]
    unmatched_predicted: int
    samples: dict[str, int]
    runs: tuple[RunData, ...]
    predictions: tuple[Prediction, ...]
    initial_predictions: tuple[Prediction, ...]
    masks: tuple[NDArray[np.bool_], ...]
    n_profile: tuple[tuple[int, float], ...] = ()
    bootstrap_kind: str = ""
    nfev: int = 0
    elapsed_s: float = 0.0
    notes: tuple[str, ...] = ()

    @property
    def magnetization_a_per_m(self) -> float:
        """M of the fitted robot, A/m."""
        return float(self.robot.params.magnetization_a_per_m)


# ------------------------------------------------------------------------ windows
def snap_window(
    t_s: Array,
    phi: Array,
    t_fold: float,
    before: int,
    after: int,
    *,
    window_rad: float,
    window_s: float,
) -> NDArray[np.bool_]:
    """(K,) samples near a snap between samples ``before`` and ``after``.

    Every sample within ``window_s`` of ``t_fold``, and the contiguous samples on either
    side whose field direction is within ``window_rad`` of the fold's.
    """
    mask = np.abs(t_s - t_fold) <= window_s
    k_b, k_a = max(before, 0), min(after, t_s.size - 1)
    phi_f = 0.5 * (phi[k_b] + phi[k_a])
    k = k_b
    while k >= 0 and abs(phi[k] - phi_f) <= window_rad:
        mask[k] = True
        k -= 1
    k = k_a
    while k < t_s.size and abs(phi[k] - phi_f) <= window_rad:
        mask[k] = True
        k += 1
    mask[k_b] = mask[k_a] = True
    return mask


def match_snaps(
    measured: Sequence[MeasuredSnap], predicted: Sequence[PredictedSnap], *, max_s: float
) -> list[int | None]:
    """For each measured snap the index of its predicted one (same sign, nearest in time).

    Greedy over the pairs by time difference; each predicted snap is used once; pairs
    further apart than ``max_s`` are not matched.
    """
    pairs = sorted(
        (abs(p.t_s - m.t_s), i, j)
        for i, m in enumerate(measured)
        for j, p in enumerate(predicted)
        if p.sign == m.sign and abs(p.t_s - m.t_s) <= max_s
    )
    out: list[int | None] = [None] * len(measured)
    used: set[int] = set()
    for _, i, j in pairs:
        if out[i] is None and j not in used:
            out[i] = j
            used.add(j)
    return out


# ----------------------------------------------------------------------- problem
class _Problem:
    """Residuals and Jacobians of all runs for the free continuous parameters."""

    def __init__(
        self,
        runs: Sequence[RunData],
        robot: Robot,
        free: Sequence[str],
        base: FitPoint,
        options: FitOptions,
    ) -> None:
        self.runs = tuple(runs)
        self.robot = robot
        self.free = tuple(name for name in free if not PARAMETERS[name].integer)
        self.base = base
        self.options = options
        self.cols = [COLUMN[name] for name in self.free]
        self._cache: tuple[bytes, bool, list[Prediction]] | None = None
        self.nfev = 0
        self.steady = [~r.transient for r in self.runs]
        self.window_rad = math.radians(options.snap_window_deg)
        self.handling = SNAP_HANDLING[options.snaps]
        # a measured and a predicted snap farther apart than this are not the same snap
        self.match_s = max(2.0, 20.0 * options.snap_window_s)

    # -- points -------------------------------------------------------------------
    def point(self, x: Array) -> FitPoint:
        return self.base.with_values(dict(zip(self.free, x, strict=True)))

    def x_of(self, point: FitPoint) -> Array:
        return np.array([point.value(name) for name in self.free])

    def bounds(self) -> tuple[Array, Array]:
        lo = np.array([PARAMETERS[n].low for n in self.free])
        hi = np.array([PARAMETERS[n].high for n in self.free])
        return lo, hi

    def x_scale(self) -> Array:
        return np.array(
            [PARAMETERS[n].typical * (self.base.lam if n == "lambda" else 1.0) for n in self.free]
        )

    # -- the model ----------------------------------------------------------------
    def predictions(self, point: FitPoint, *, jacobian: bool = True) -> list[Prediction]:
        key = repr(point).encode()
        if self._cache is not None and self._cache[0] == key and (self._cache[1] or not jacobian):
            return self._cache[2]
        out = []
        for run in self.runs:
            phi, mag, dphi, dmag = run.field_at(point.delay_s)
            out.append(
                predict(
                    self.robot,
                    run.t_s,
                    phi,
                    mag,
                    point,
                    dphi_rec_dt=dphi,
                    dmag_rec_dt=dmag,
                    jacobian=jacobian,
                    options=self.options.continuation,
                )
            )
        self.nfev += 1
        self._cache = (key, jacobian, out)
        return out

    def masks(self, preds: Sequence[Prediction]) -> list[NDArray[np.bool_]]:
        """Samples fitted: steady, outside the windows of measured and predicted snaps."""
        out = []
        o = self.options
        for run, pred, steady in zip(self.runs, preds, self.steady, strict=True):
            near = np.zeros(run.n, dtype=bool)
            if not self.handling.windows:
                out.append(steady.copy())
                continue
            for m in run.snaps:
                near[m.after : max(m.after, m.settled) + 1] = True
                near |= snap_window(
                    run.t_s,
                    run.phi_rec,
                    m.t_s,
                    m.before,
                    m.after,
                    window_rad=self.window_rad,
                    window_s=o.snap_window_s,
                )
            for p in pred.snaps:
                near |= snap_window(
                    run.t_s,
                    run.phi_rec,
                    p.t_s,
                    p.index,
                    p.index + 1,
                    window_rad=self.window_rad,
                    window_s=o.snap_window_s,
                )
            out.append(steady & ~near)
        return out

    def matches(self, preds: Sequence[Prediction]) -> list[list[int | None]]:
        return [
            match_snaps(run.snaps, pred.snaps, max_s=self.match_s)
            for run, pred in zip(self.runs, preds, strict=True)
        ]

    # -- residual rows --------------------------------------------------------------
    def rows(
        self,
        x: Array,
        masks: Sequence[NDArray[np.bool_]],
        sigma: float,
        *,
        jacobian: bool,
        columns: Sequence[int] | None = None,
    ) -> tuple[Array, Array | None, NDArray[np.int64]]:
        """Residuals (and Jacobian) of the fitted samples and the fold times.

        Returns residual rows, their Jacobian (or None; the free parameters' columns, or
        ``columns`` of :data:`~amscr_ros.fit.forward.COLUMN`) and the bootstrap block of
        each row.
        """
        cols = self.cols if columns is None else list(columns)
        point = self.point(x)
        # the derivatives cost one tridiagonal solve per sample, far less than the branch
        # following: compute them always, so that least_squares' fun and jac share one
        preds = self.predictions(point, jacobian=True)
        matches = self.matches(preds)
        res, jacs, blocks = [], [], []
        offset = 0
        snap_block = -1  # every fold observation is a block of its own
        for run, pred, mask, match in zip(self.runs, preds, masks, matches, strict=True):
            r = (run.measured - pred.tip)[mask] / sigma
            res.append(r)
            blocks.append(run.blocks[mask] + offset)
            if jacobian:
                assert pred.jac is not None
                jacs.append(-pred.jac[mask][:, cols] / sigma)
            for m, j in zip(run.snaps, match, strict=True):
                if not self.handling.fold_times:
                    continue
                if j is None:
                    res.append(np.zeros(1))
                    if jacobian:
                        jacs.append(np.zeros((1, len(cols))))
                else:
                    p = pred.snaps[j]
                    res.append(np.array([(p.t_s - m.t_s) / m.sd_s]))
                    if jacobian:
                        jacs.append((p.dt_dp[cols] / m.sd_s)[None, :])
                blocks.append(np.array([snap_block]))
                snap_block -= 1
            offset += int(run.blocks.max()) + 1 if run.n else 0
        r_all = np.concatenate(res) if res else np.zeros(0)
        j_all = np.vstack(jacs) if jacobian and jacs else None
        return r_all, j_all, np.concatenate(blocks).astype(np.int64)


# ------------------------------------------------------------------------ solving
@dataclass
class _Solution:
    x: Array
    masks: list[NDArray[np.bool_]]
    sigma: float
    cost: float
    success: bool
    message: str
    outer: int


def _robust_sigma(residual_rad: Array, fallback: float) -> float:
    r = residual_rad[np.isfinite(residual_rad)]
    if r.size < 5:
        return fallback
    mad = float(np.median(np.abs(r - np.median(r))))
    return max(1.4826 * mad, 1e-6)


def _solve(problem: _Problem, x0: Array, options: FitOptions) -> _Solution:
    """Outer loop: fix the windows and sigma, solve, update them, until they settle."""
    x = np.array(x0, dtype=np.float64)
    sigma = math.radians(options.initial_sigma_deg)
    lo, hi = problem.bounds()
    x = np.clip(x, lo, hi)
    masks = problem.masks(problem.predictions(problem.point(x), jacobian=False))
    success, message, cost = False, "not solved", math.inf
    outer = 0
    for outer in range(1, options.max_outer + 1):  # noqa: B007 - reported as sol.outer

        def fun(v: Array, masks: list[NDArray[np.bool_]] = masks, sigma: float = sigma) -> Array:
            return problem.rows(v, masks, sigma, jacobian=False)[0]

        def jac(v: Array, masks: list[NDArray[np.bool_]] = masks, sigma: float = sigma) -> Array:
            j = problem.rows(v, masks, sigma, jacobian=True)[1]
            assert j is not None
            return j

        if not problem.free:
            break
        sol = least_squares(
            fun,
            x,
            jac=jac,
            bounds=(lo, hi),
            loss=problem.handling.loss,
            f_scale=options.f_scale,
            x_scale=problem.x_scale(),
            method="trf",
            max_nfev=200,
            # relative changes of 1e-6: far below any interval (the optimum to ~1e-3 of
            # its standard error), and a third fewer model runs than scipy's 1e-8
            ftol=1e-6,
            xtol=1e-6,
        )
        x = sol.x
        success, message, cost = bool(sol.success), str(sol.message), float(sol.cost)
        preds = problem.predictions(problem.point(x), jacobian=False)
        new_masks = problem.masks(preds)
        resid = np.concatenate(
            [
                (r.measured - p.tip)[m]
                for r, p, m in zip(problem.runs, preds, new_masks, strict=True)
            ]
        )
        new_sigma = _robust_sigma(resid, sigma)
        same_masks = all(np.array_equal(a, b) for a, b in zip(masks, new_masks, strict=True))
        settled = same_masks and abs(new_sigma / sigma - 1.0) < 0.05
        masks, sigma = new_masks, new_sigma
        if settled:
            break
    return _Solution(x, masks, sigma, cost, success, message, outer)


# ---------------------------------------------------------------------- uncertainty
def _loss_weights(r: Array, f_scale: float) -> Array:
    """IRLS weights of the soft-L1 loss: rho'((r / f)^2) = (1 + (r / f)^2)^-1/2."""
    return 1.0 / np.sqrt(1.0 + (r / f_scale) ** 2)


def _covariance(j: Array, r: Array, w: Array) -> tuple[Array, float, int]:
    """(cov, s^2, dof) of a weighted linear least-squares problem at its optimum."""
    p = j.shape[1]
    jw = j * np.sqrt(w)[:, None]
    dof = max(int(np.sum(w > 0)) - p, 1)
    s2 = float(np.sum(w * r * r) / dof)
    cov = np.asarray(np.linalg.pinv(jw.T @ jw, rcond=1e-12), dtype=np.float64) * s2
    return cov, s2, dof


def _block_signs(
    blocks: NDArray[np.int64], count: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """(count, rows) Rademacher signs drawn per block (every row of a block shares one)."""
    ids, inverse = np.unique(blocks, return_inverse=True)
    signs = rng.choice(np.array([-1.0, 1.0]), size=(count, ids.size))
    return signs[:, inverse]


def _bootstrap_linear(
    j: Array, r: Array, w: Array, blocks: NDArray[np.int64], count: int, rng: np.random.Generator
) -> Array:
    """(count, p) parameter deviations of block wild-bootstrap resamples, one linear step.

    Each resample flips the residuals of whole blocks: ``y* = y_hat + e_b r_hat`` with one
    random sign per block, so the correlation within a block is kept and the design (every
    sample and fold observation) stays; at the optimum one Gauss-Newton step gives
    ``delta = -(J^T W J)^-1 J^T W (e r_hat)``.
    """
    eps = _block_signs(blocks, count, rng)
    jw = j * w[:, None]
    normal = j.T @ jw
    rhs = (eps * r[None, :]) @ jw  # (count, p)
    return -np.asarray(np.linalg.lstsq(normal, rhs.T, rcond=None)[0].T, dtype=np.float64)


def _bootstrap_refit(
    problem: _Problem,
    sol: _Solution,
    r_hat: Array,
    blocks: NDArray[np.int64],
    count: int,
    rng: np.random.Generator,
    options: FitOptions,
) -> Array:
    """(count, p) parameter deviations of block wild-bootstrap resamples, refitted in full.

    The resample's measurements are ``y_hat + e_b r_hat`` (see :func:`_bootstrap_linear`):
    its residuals are the fit's plus ``(e_b - 1) r_hat``.
    """
    lo, hi = problem.bounds()
    eps = _block_signs(blocks, count, rng)
    out = np.empty((count, len(problem.free)))
    for b in range(count):
        shift = (eps[b] - 1.0) * r_hat

        def fun(v: Array, shift: Array = shift) -> Array:
            return problem.rows(v, sol.masks, sol.sigma, jacobian=False)[0] + shift

        def jac(v: Array) -> Array:
            jj = problem.rows(v, sol.masks, sol.sigma, jacobian=True)[1]
            assert jj is not None
            return jj

        fit = least_squares(
            fun,
            sol.x,
            jac=jac,
            bounds=(lo, hi),
            loss=problem.handling.loss,
            f_scale=options.f_scale,
            x_scale=problem.x_scale(),
            max_nfev=30,
        )
        out[b] = fit.x - sol.x
    return out


def score_notes(
    problem: _Problem, sol: _Solution, r: Array, w: Array, s2: float, *, z_limit: float = 5.0
) -> list[str]:
    """Which fixed parameters the runs pull on (a score test at the optimum).

    For each fixed continuous parameter that applies to the robot: the one Gauss-Newton
    step it would take if it were freed (its column made orthogonal to the free ones) and
    that step's standard error; a step beyond ``z_limit`` standard errors is worth a note.
    """
    fixed = [
        name
        for name, spec in PARAMETERS.items()
        if not spec.integer
        and name not in problem.free
        and spec.reason_not_applicable(problem.robot) is None
    ]
    if not fixed:
        return []
    cols = [COLUMN[n] for n in problem.free] + [COLUMN[n] for n in fixed]
    j = problem.rows(sol.x, sol.masks, sol.sigma, jacobian=True, columns=cols)[1]
    assert j is not None
    p = len(problem.free)
    jf, jc = j[:, :p], j[:, p:]
    notes = []
    for k, name in enumerate(fixed):
        col = jc[:, k]
        if p:
            coef = np.linalg.lstsq(jf * np.sqrt(w)[:, None], col * np.sqrt(w), rcond=None)[0]
            col = col - jf @ coef
        info = float(np.sum(w * col * col))
        total = float(np.sum(w * jc[:, k] ** 2))
        if info <= 1e-9 * max(total, 1e-300):
            continue
        step = -float(np.sum(w * col * r)) / info
        se = math.sqrt(s2 / info)
        if abs(step) > z_limit * se:
            spec = PARAMETERS[name]
            value = spec.to_display(problem.point(sol.x).value(name))
            notes.append(
                f"the runs pull on {name} (fixed at {value:.4g}): freeing it would move it by "
                f"about {spec.to_display(step):+.3g} +- {spec.to_display(se):.2g}; consider "
                f"--free {' '.join((*problem.free, name))}"
            )
    return notes


# --------------------------------------------------------------------------- driver
def _rms_deg(runs: Sequence[RunData], preds: Sequence[Prediction], masks: Sequence[Any]) -> float:
    parts = [(r.measured - p.tip)[m] for r, p, m in zip(runs, preds, masks, strict=True)]
    res = np.concatenate(parts) if parts else np.zeros(0)
    return float(np.degrees(np.sqrt(np.mean(res**2)))) if res.size else math.nan


def _snap_phi_deg(run: RunData, snap: PredictedSnap | None) -> float:
    if snap is None:
        return math.nan
    return float(np.degrees(np.interp(snap.t_s, run.t_s, run.phi_rec)))


def check_runs(runs: Sequence[RunData]) -> None:
    """Refuse an empty list of runs (the caller names the bags)."""
    if not runs:
        raise FitInputError("no runs to fit: give at least one bag")


def _fit_continuous(
    runs: Sequence[RunData],
    robot: Robot,
    free: Sequence[str],
    start: FitPoint,
    options: FitOptions,
) -> tuple[_Problem, _Solution]:
    problem = _Problem(runs, robot, free, start, options)
    sol = _solve(problem, problem.x_of(start), options)
    return problem, sol


@dataclass(frozen=True)
class _Uncertainty:
    """The fit's rows at the optimum and what the intervals are built from."""

    r: Array
    w: Array
    cov: Array
    s2: float
    dof: int
    boot: Array
    kind: str


def _uncertainty(problem: _Problem, sol: _Solution, options: FitOptions) -> _Uncertainty:
    """Covariance from the Jacobian, and the block wild bootstrap."""
    r, j, blocks = problem.rows(sol.x, sol.masks, sol.sigma, jacobian=True)
    assert j is not None
    soft = problem.handling.loss == "soft_l1"
    w = _loss_weights(r, options.f_scale) if soft else np.ones_like(r)
    p = len(problem.free)
    if not p:
        return _Uncertainty(r, w, np.zeros((0, 0)), 1.0, 1, np.zeros((0, 0)), "none")
    cov, s2, dof = _covariance(j, r, w)
    boot = np.zeros((0, p))
    kind = "none"
    if options.bootstrap:
        rng = np.random.default_rng(options.seed)
        n_lin = options.bootstrap - options.bootstrap_refits
        parts = []
        if n_lin:
            parts.append(_bootstrap_linear(j, r, w, blocks, n_lin, rng))
        if options.bootstrap_refits:
            parts.append(
                _bootstrap_refit(problem, sol, r, blocks, options.bootstrap_refits, rng, options)
            )
        boot = np.vstack(parts)
        kind = (
            f"{options.bootstrap} block wild-bootstrap resamples ({len(np.unique(blocks))} blocks"
            + (f"; {options.bootstrap_refits} refitted" if options.bootstrap_refits else "")
            + ")"
        )
    return _Uncertainty(r, w, cov, s2, dof, boot, kind)


def _estimates(
    problem: _Problem,
    sol: _Solution,
    unc: _Uncertainty,
    initial: FitPoint,
    options: FitOptions,
) -> dict[str, Estimate]:
    """Each free continuous parameter with its Jacobian and bootstrap intervals."""
    out: dict[str, Estimate] = {}
    if not problem.free:
        return out
    quantile = float(student_t.ppf(0.5 + options.confidence / 2.0, unc.dof))
    se = np.sqrt(np.clip(np.diag(unc.cov), 0.0, None))
    alpha = (1.0 - options.confidence) / 2.0
    boot = unc.boot
    for k, name in enumerate(problem.free):
        spec = PARAMETERS[name]
        value = float(sol.x[k])
        jl, jh = value - quantile * se[k], value + quantile * se[k]
        bse = float(np.std(boot[:, k], ddof=1)) if boot.shape[0] >= 2 else math.nan
        bl, bh = math.nan, math.nan
        if boot.shape[0] >= 20:
            bl, bh = (value + np.quantile(boot[:, k], [alpha, 1.0 - alpha])).tolist()
        low = min(jl, bl) if math.isfinite(bl) else jl
        high = max(jh, bh) if math.isfinite(bh) else jh
        out[name] = Estimate(
            name,
            spec.unit,
            spec.to_display(value),
            spec.to_display(initial.value(name)),
            spec.to_display(se[k]),
            spec.to_display(low),
            spec.to_display(high),
            (spec.to_display(jl), spec.to_display(jh)),
            (spec.to_display(bl), spec.to_display(bh)),
            spec.to_display(bse),
        )
    return out


def _magnetization(lam: Estimate, robot: Robot, fitted: Robot, point: FitPoint) -> Estimate:
    """Lambda's estimate as M (A/m): M is proportional to Lambda at a given geometry."""
    m = fitted.params.magnetization_a_per_m / point.lam
    return Estimate(
        "magnetization_a_per_m",
        "A/m",
        lam.value * m,
        robot.params.magnetization_a_per_m,
        lam.se * m,
        lam.low * m,
        lam.high * m,
        (lam.jacobian[0] * m, lam.jacobian[1] * m),
        (lam.bootstrap[0] * m, lam.bootstrap[1] * m),
        lam.bootstrap_se * m,
    )


def _correlations(
    cov: Array, names: Sequence[str], limit: float
) -> tuple[Array, tuple[tuple[str, str, float], ...]]:
    """The correlation matrix and the pairs beyond ``limit``."""
    if not names:
        return np.zeros((0, 0)), ()
    std = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    corr = cov / np.outer(std, std)
    pairs = tuple(
        (a, b, float(corr[i, k]))
        for i, a in enumerate(names)
        for k, b in enumerate(names)
        if k > i and abs(corr[i, k]) > limit
    )
    return corr, pairs


def _compare_snaps(
    problem: _Problem,
    preds: Sequence[Prediction],
    init_preds: Sequence[Prediction],
) -> tuple[list[SnapComparison], list[float], int]:
    """Each measured snap against the configured and the fitted model's.

    Returns the comparisons, the fitted fold-time residuals (in standard deviations) and
    the number of predicted snaps with no measured one.
    """
    snaps, residuals = [], []
    unmatched = 0
    for run, pred, ipred in zip(problem.runs, preds, init_preds, strict=True):
        match = match_snaps(run.snaps, pred.snaps, max_s=problem.match_s)
        imatch = match_snaps(run.snaps, ipred.snaps, max_s=problem.match_s)
        unmatched += len(pred.snaps) - sum(1 for k in match if k is not None)
        for m, jm, im in zip(run.snaps, match, imatch, strict=True):
            fitted = pred.snaps[jm] if jm is not None else None
            configured = ipred.snaps[im] if im is not None else None
            if fitted is not None:
                residuals.append((fitted.t_s - m.t_s) / m.sd_s)
            snaps.append(
                SnapComparison(
                    run.name,
                    m.t_s,
                    math.degrees(m.phi_rad),
                    math.degrees(m.tip_before_rad),
                    math.degrees(m.tip_after_rad),
                    _snap_phi_deg(run, configured),
                    _snap_phi_deg(run, fitted),
                    (fitted.t_s - m.t_s) if fitted is not None else math.nan,
                )
            )
    return snaps, residuals, unmatched


def _sample_counts(problem: _Problem, sol: _Solution) -> dict[str, int]:
    steady = problem.steady
    return {
        "fitted": int(sum(int(m.sum()) for m in sol.masks)),
        "snap_window": int(
            sum(int((s & ~m).sum()) for s, m in zip(steady, sol.masks, strict=True))
        ),
        "transient": int(sum(int(run.transient.sum()) for run in problem.runs)),
        "before_field": int(sum(run.dropped_before_field for run in problem.runs)),
        "snaps": int(sum(len(run.snaps) for run in problem.runs)),
    }


def fit_runs(
    runs: Sequence[RunData],
    robot: Robot,
    *,
    options: FitOptions = FitOptions(),
) -> FitResult:
    """Fit the free parameters of ``robot`` (and the rig) to recorded runs, jointly.

    Parameters
    ----------
    runs : sequence of RunData
        The runs (:func:`~amscr_ros.fit.data.load_run_data`), all of this robot.
    robot : Robot
        The configured robot: its geometry, pattern shape and discretization, and the
        start of the fit (Lambda, psi_tip, n).
    options : FitOptions

    Returns
    -------
    FitResult

    Raises
    ------
    FitInputError
        No runs, unknown or inapplicable free parameters.
    """
    t_start = time.perf_counter()
    check_runs(runs)
    free, notes_free = resolve_free(options.free, robot)
    notes = list(notes_free)
    initial = initial_point(robot)
    held = resolve_fixed(options.fixed, free, robot)
    for name, value in held.items():
        spec = PARAMETERS[name]
        notes.append(f"{name} held at {spec.to_display(value):g} {spec.unit}".rstrip())
    start = initial.with_values(held)
    n_profile: list[tuple[int, float]] = []
    if "n" in free:
        problem, sol, n_profile = _profile_n(runs, robot, free, start, options)
    else:
        problem, sol = _fit_continuous(runs, robot, free, start, options)
    point = problem.point(sol.x)
    init_preds = problem.predictions(initial, jacobian=False)
    preds = problem.predictions(point, jacobian=True)  # last: the rows below reuse it
    unc = _uncertainty(problem, sol, options)
    notes.extend(score_notes(problem, sol, unc.r, unc.w, unc.s2))
    estimates = _estimates(problem, sol, unc, initial, options)
    if "n" in free:
        estimates["n"] = _n_estimate(n_profile, point.n, initial.n, unc.s2, options)
    fitted_robot = robot_at(robot, point).with_(name=f"{robot.name}_fit")
    if "lambda" in estimates:
        estimates["magnetization_a_per_m"] = _magnetization(
            estimates["lambda"], robot, fitted_robot, point
        )
    corr, not_sep = _correlations(unc.cov, problem.free, options.correlation_limit)
    snaps, snap_res, unmatched = _compare_snaps(problem, preds, init_preds)
    missing = sum(1 for s in snaps if not math.isfinite(s.fitted_phi_deg))
    message = sol.message
    if missing:
        message = (
            f"{missing} measured snap(s) have no predicted snap near them with the fitted "
            "model; the fit may be on the wrong branch structure (another robot?)"
        )
    if not problem.free and "n" not in free:
        message = "nothing free"
    return FitResult(
        success=sol.success and missing == 0,
        message=message,
        robot=fitted_robot,
        initial_robot=robot,
        point=point,
        initial=initial,
        free=free,
        estimates=estimates,
        correlation=corr,
        correlated_names=problem.free,
        not_separable=not_sep,
        rms_before_deg=_rms_deg(problem.runs, init_preds, sol.masks),
        rms_after_deg=_rms_deg(problem.runs, preds, sol.masks),
        rms_all_before_deg=_rms_deg(problem.runs, init_preds, problem.steady),
        rms_all_after_deg=_rms_deg(problem.runs, preds, problem.steady),
        sigma_deg=math.degrees(sol.sigma),
        snap_chi2=float(np.mean(np.square(snap_res))) if snap_res else math.nan,
        snaps=tuple(snaps),
        unmatched_predicted=int(unmatched),
        samples=_sample_counts(problem, sol),
        runs=problem.runs,
        predictions=tuple(preds),
        initial_predictions=tuple(init_preds),
        masks=tuple(sol.masks),
        n_profile=tuple(n_profile),
        bootstrap_kind=unc.kind,
        nfev=problem.nfev,
        elapsed_s=time.perf_counter() - t_start,
        notes=tuple(notes),
    )


def fit_bags(
    bags: Sequence[Path | str],
    *,
    robot: Robot | None = None,
    options: FitOptions = FitOptions(),
) -> FitResult:
    """Read bags, choose and check their robot, and fit them jointly.

    Parameters
    ----------
    bags : sequence of path
        Bag folders (rosbag2) or ``.mcap`` files, all of one robot.
    robot : Robot, optional
        The robot to fit (default: named by the bags, see
        :func:`~amscr_ros.fit.data.choose_robot`).
    options : FitOptions

    Raises
    ------
    FitInputError
        A missing, empty or unreadable bag, a bag without tip measurements, bags of
        different robots, unknown free parameters.
    """
    from amscr_ros.fit.data import choose_robot, load_run_data

    if not bags:
        raise FitInputError("no bags to fit: give at least one bag")
    runs = [load_run_data(b, options=options.data) for b in bags]
    choice = choose_robot(runs, robot)
    result = fit_runs(runs, choice.robot, options=options)
    notes = (f"robot {choice.robot.name!r} from {choice.source}", *choice.notes, *result.notes)
    return replace(result, notes=notes)


# ------------------------------------------------------------------------- n profile
def _profile_n(
    runs: Sequence[RunData],
    robot: Robot,
    free: Sequence[str],
    initial: FitPoint,
    options: FitOptions,
) -> tuple[_Problem, _Solution, list[tuple[int, float]]]:
    """Fit the continuous parameters at candidate n; keep the best (a profile)."""
    lo, hi = options.n_range
    results: dict[int, tuple[_Problem, _Solution]] = {}
    start = initial

    def cost(n: int) -> float:
        if n not in results:
            pt = replace(start, n=n)
            results[n] = _fit_continuous(runs, robot, free, pt, options)
        prob, sol = results[n]
        r = prob.rows(sol.x, sol.masks, sol.sigma, jacobian=False)[0]
        return float(np.sum(r * r) * sol.sigma**2)

    grid = sorted({int(round(v)) for v in np.geomspace(lo, hi, 9)} | {min(max(initial.n, lo), hi)})
    costs = {n: cost(n) for n in grid}
    best = min(costs, key=lambda n: costs[n])
    k = grid.index(best)
    left = grid[k - 1] if k > 0 else best
    right = grid[k + 1] if k + 1 < len(grid) else best
    # golden-section search over the whole numbers between the grid neighbours
    a, b = left, right
    while b - a > 2:
        m1 = a + (b - a) // 3
        m2 = b - (b - a) // 3
        if cost(m1) <= cost(m2):
            b = m2
        else:
            a = m1
    for n in range(a, b + 1):
        costs[n] = cost(n)
    best = min(costs, key=lambda n: costs[n])
    prob, sol = results[best]
    # every candidate's cost on the same samples (the best's windows and sigma)
    profile = []
    for n in sorted(results):
        prob_n, sol_n = results[n]
        r = prob_n.rows(sol_n.x, sol.masks, sol.sigma, jacobian=False)[0]
        profile.append((n, float(r @ r)))
    return prob, sol, profile


def _n_estimate(
    profile: Sequence[tuple[int, float]],
    n_best: int,
    n_initial: int,
    s2: float,
    options: FitOptions,
) -> Estimate:
    """The interval of n: every candidate whose profile cost is within the chi2 quantile."""
    limit = float(chi2_dist.ppf(options.confidence, 1))
    costs = dict(profile)
    best = costs[n_best]
    inside = [n for n, c in costs.items() if (c - best) / max(s2, 1e-300) <= limit]
    return Estimate(
        "n",
        "",
        float(n_best),
        float(n_initial),
        math.nan,
        float(min(inside)),
        float(max(inside)),
        (float(min(inside)), float(max(inside))),
        (math.nan, math.nan),
    )


__all__ = [
    "SNAP_HANDLING",
    "SnapHandling",
    "Estimate",
    "FitOptions",
    "FitResult",
    "SnapComparison",
    "fit_bags",
    "fit_runs",
    "match_snaps",
    "snap_window",
]
