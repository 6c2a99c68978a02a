"""Stage 4 of the tracker: the tangent at the tip, in the image.

Chords ``chord_mm`` long over the last ``fit_window_mm``, unwrapped from the clamp, give
a quadratic angle profile (:func:`_fit_tip_angle`); from that reference curve, every
pixel of the band near the tip gets curvilinear coordinates and a weighted least-squares
cubic of the band's offset corrects the tangent at the tip (:func:`_pixel_tangent`: it
uses hundreds of pixels instead of a few cross-sections, so pixel-phase errors average
out). A correction beyond :data:`MAX_PIXEL_CORRECTION` is not trusted (the chord
estimate is kept, with a lower confidence).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.frame import Frame
from amscr_ros.vision.march import wrap
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.refine import Centreline
from amscr_ros.vision.section import sample_sections, section_centres, section_half_width

__all__ = ["Tangent", "tip_tangent"]


@dataclass(frozen=True)
class Tangent:
    """The tip tangent of :func:`tip_tangent`, in the image.

    Parameters
    ----------
    angle : float
        Tip angle, rad, of the image direction (du, dv) = (-sin a, -cos a), unwrapped
        from the clamp's direction.
    correction : float
        Change of the edge fit over the chord estimate, rad.
    rms_px : float
        Weighted rms of the section centres about the fit, px (inf if it failed).
    fit_ok : bool
        Whether the edge fit was used (else ``angle`` is the chord estimate).
    tip : ndarray, shape (2,)
        The tip, (u, v) px: the end's estimate moved across onto the fitted centreline.
    chord_angle : float
        The chord estimate of the tip angle, rad (image).
    """

    angle: float
    correction: float
    rms_px: float
    fit_ok: bool
    tip: NDArray[np.float64]
    chord_angle: float = math.nan


def tip_tangent(frame: Frame, centreline: Centreline, options: TrackerOptions) -> Tangent:
    """The tangent at the tip: chord estimate, then fits to the robot's edges near the tip.

    The edge fit (:func:`_edge_tangent`) is repeated with its own result as the next
    reference curve (at most :data:`FIT_PASSES` times) until its correction is below
    :data:`CONVERGED_RAD`: a tip curving fast leaves the chord estimate several degrees
    off, and a reference close to the robot keeps its sections square to it.

    Parameters
    ----------
    frame : Frame
        The prepared frame.
    centreline : Centreline
        The refined centreline, clamp exit to tip.
    options : TrackerOptions
        ``fit_window_mm`` and ``chord_mm``.

    Returns
    -------
    Tangent
    """
    s = frame.px_per_mm
    refined = centreline.points
    # image axes in mm (x right, y up): an image direction keeps its image angle
    xy_img = np.stack([refined[:, 0] / s, -refined[:, 1] / s], axis=-1)
    theta_poly = _fit_tip_angle(
        xy_img, centreline.s_nom / s, options.fit_window_mm, options.chord_mm
    )
    chord = float(theta_poly[-1])
    poly = theta_poly / np.array([s * s, s, 1.0])  # same polynomial, arc length in px
    tip = refined[-1].copy()
    window = min(options.fit_window_mm * s, float(centreline.s_nom[-1]))
    q_lo = max(CAP_EXCLUSION * frame.robot_width_px, centreline.end_exclusion_px)
    angle, rms, last = chord, math.inf, math.inf
    for _ in range(FIT_PASSES):
        fit = _edge_tangent(frame.fg, tip, poly, frame.robot_width_px, window, q_lo)
        if fit is None:
            break
        angle, rms, poly, tip, last = fit.angle, fit.rms_px, fit.poly, fit.tip, fit.step
        if abs(last) < CONVERGED_RAD:
            break
    correction = angle - chord
    fit_ok = (
        math.isfinite(rms)
        and abs(last) < 10.0 * CONVERGED_RAD
        and abs(correction) <= MAX_PIXEL_CORRECTION
    )
    if not fit_ok:  # the edge fit failed or wandered off: keep the chord estimate
        angle, tip = chord, refined[-1].copy()
    return Tangent(
        angle=angle,
        correction=correction,
        rms_px=rms,
        fit_ok=fit_ok,
        tip=tip,
        chord_angle=chord,
    )


# ---------------------------------------------------------------------- kernels
def _fit_tip_angle(
    xy: NDArray[np.float64], s_nom: NDArray[np.float64], window: float, chord: float
) -> NDArray[np.float64]:
    """Angle near the tip as a polynomial in arc length (rad, unwrapped from 0 at the clamp).

    Chords between centreline points ``chord`` mm apart (in nominal arc length) have,
    on a circular arc, exactly the tangent angle of their midpoint; their angles over the
    last ``window`` mm are fitted with a quadratic in ``s - s_tip`` (mm). Returns its
    coefficients, highest power first (the last one is the tip angle).
    """
    n = xy.shape[0]
    ds = float(np.median(np.diff(s_nom))) if n > 2 else 1.0
    lag = max(1, int(round(chord / ds)))
    lag = min(lag, max(1, (n - 1) // 2))
    d = xy[lag:] - xy[:-lag]
    ang = np.arctan2(-d[:, 0], d[:, 1])
    # unwrap along the centreline from 0 at the clamp (consecutive steps, then the lagged chords)
    step = np.diff(xy, axis=0)
    ok = np.hypot(step[:, 0], step[:, 1]) > 1e-12
    cont = np.unwrap(np.concatenate([[0.0], np.arctan2(-step[ok, 0], step[ok, 1])]))
    s_step = 0.5 * (s_nom[:-1] + s_nom[1:])[ok]
    mid = 0.5 * (s_nom[lag:] + s_nom[:-lag])
    near = np.interp(mid, s_step, cont[1:]) if s_step.size else np.zeros_like(mid)
    ang = near + (ang - near + np.pi) % (2.0 * np.pi) - np.pi
    s_tip = float(s_nom[-1])
    sel = mid >= s_tip - window
    if sel.sum() < 3:
        sel = np.zeros_like(sel)
        sel[-min(3, sel.size) :] = True
    x = mid[sel] - s_tip
    y = ang[sel]
    deg = 2 if x.size >= 4 else (1 if x.size >= 2 else 0)
    if deg == 0:
        return np.array([0.0, 0.0, float(y[-1])])
    coef, *_ = np.linalg.lstsq(np.vander(x, deg + 1), y, rcond=None)
    return np.concatenate([np.zeros(2 - deg), coef])


DELTA_DEGREE = 3
"""Degree of the polynomial offset of the centres from the reference curve in the tip fit."""

MAX_PIXEL_CORRECTION = math.radians(25.0)
"""Largest accepted change of the tip angle by the edge fits over the chord estimate, rad."""

CAP_EXCLUSION = 0.2
"""Sections closer to the tip than this many robot widths are left out of the fit (on a
round cap they have no edges to find); the fit extrapolates to the tip."""

FIT_PASSES = 4
"""Most passes of the edge fit, each on the previous one's curve."""

CONVERGED_RAD = math.radians(0.05)
"""The edge fit has converged when a pass changes the tip angle by less than this."""

TAPER_PX = 6.0
"""Length (px) of the smooth ends of the tip-fit window's weights."""


def _smooth_step(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """0 below 0, 1 above 1, sin^2 in between."""
    return np.sin(0.5 * np.pi * np.clip(x, 0.0, 1.0)) ** 2


@dataclass(frozen=True)
class _EdgeFit:
    """One pass of the edge fit: the tip angle, the next reference, the moved tip."""

    angle: float
    step: float  # change of the angle over the reference's, rad
    rms_px: float
    poly: NDArray[np.float64]
    tip: NDArray[np.float64]


def _edge_tangent(
    fg: NDArray[np.float32],
    tip: NDArray[np.float64],
    theta_poly: NDArray[np.float64],
    width_px: float,
    window: float,
    q_lo: float,
) -> _EdgeFit | None:
    """One fit of the robot's edges over the last ``window`` px (None if it fails).

    ``theta_poly`` (highest power first, in px of arc length from the tip, negative
    toward the clamp) is the current estimate of the angle near the tip; it defines a
    smooth reference curve ending at ``tip``. Sections across it every half pixel of arc
    length q (from ``q_lo`` to ``window`` px back from the tip) give the centre of the
    robot's pair of edges, an offset delta(q) from the reference along its normal; a
    weighted least-squares cubic ``delta(q) = a0 + a1 q + a2 q^2 + a3 q^3`` (weights: the
    edges' strength times soft ends; a second pass without the sections more than 3
    robust deviations off) gives the tip angle (from ``a1``), the tip moved across by
    ``a0``, and the next reference: the angles ``theta + atan(delta')`` fitted with a
    cubic in arc length.
    """
    theta0 = float(theta_poly[-1])
    if window <= q_lo + 4.0:
        return None
    q = np.arange(q_lo, window + 1e-9, 0.5)
    # the reference curve, integrated back from the tip along theta_poly
    grid = np.arange(0.0, window + 0.5, 0.5)
    th_grid = np.polyval(theta_poly, -grid)
    bu, bv = np.sin(th_grid), np.cos(th_grid)  # unit tangent pointing back toward the clamp
    ref_u = tip[0] + np.concatenate([[0.0], np.cumsum(0.25 * (bu[1:] + bu[:-1]))])
    ref_v = tip[1] + np.concatenate([[0.0], np.cumsum(0.25 * (bv[1:] + bv[:-1]))])
    cu, cv = np.interp(q, grid, ref_u), np.interp(q, grid, ref_v)
    th = np.polyval(theta_poly, -q)
    prof, offs = sample_sections(fg, cu, cv, th, section_half_width(width_px))
    delta, _, strength = section_centres(prof, offs, width_px)
    taper = min(TAPER_PX, 0.5 * (window - q_lo))
    wgt = np.clip(strength, 0.0, None)
    wgt = wgt * _smooth_step((q - q_lo) / taper) * _smooth_step((window - q) / taper)
    ok = (np.abs(delta) <= 0.5 * width_px) & (wgt > 0.0)
    ncoef = DELTA_DEGREE + 1
    scale = window ** np.arange(DELTA_DEGREE, -1, -1, dtype=np.float64)
    coef = np.zeros(ncoef)
    for _ in range(2):
        if ok.sum() < 2 * ncoef:
            return None
        a = np.vander(q[ok] / window, ncoef)
        w = wgt[ok]
        try:
            sol = np.linalg.solve(a.T @ (w[:, None] * a), a.T @ (w * delta[ok]))
        except np.linalg.LinAlgError:
            return None
        coef = sol / scale
        resid = delta - np.polyval(coef, q)
        spread = 1.4826 * float(np.median(np.abs(resid[ok]))) + 1e-3
        ok &= np.abs(resid) <= 3.0 * spread
    resid = delta[ok] - np.polyval(coef, q[ok])
    rms = float(np.sqrt(np.sum(wgt[ok] * resid**2) / max(float(np.sum(wgt[ok])), 1e-12)))
    slope = np.polyval(np.polyder(coef), grid)  # d delta / d q along the reference
    th_new = th_grid + np.arctan(slope)
    new_poly = np.polyfit(-grid, th_new, 3)
    a0 = float(coef[-1])
    new_tip = tip + a0 * np.array([math.cos(th_grid[0]), -math.sin(th_grid[0])])
    angle = theta0 + wrap(float(th_new[0]) - theta0)
    return _EdgeFit(angle=angle, step=angle - theta0, rms_px=rms, poly=new_poly, tip=new_tip)
