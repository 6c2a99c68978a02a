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

import cv2
import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.frame import Frame
from amscr_ros.vision.march import wrap
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.refine import Centreline

__all__ = ["Tangent", "tip_tangent"]


@dataclass(frozen=True)
class Tangent:
    """The tip tangent of :func:`tip_tangent`, in the image.

    Parameters
    ----------
    angle : float
        Tip angle, rad, of the image direction (du, dv) = (-sin a, -cos a), unwrapped
        from 0 at the clamp.
    correction : float
        Change of the pixel fit over the chord estimate, rad.
    rms_px : float
        Weighted rms spread of the band's pixels about the fit, px (inf if it failed).
    fit_ok : bool
        Whether the pixel fit was used (else ``angle`` is the chord estimate).
    """

    angle: float
    correction: float
    rms_px: float
    fit_ok: bool


def tip_tangent(frame: Frame, centreline: Centreline, options: TrackerOptions) -> Tangent:
    """The tangent at the tip: chord estimate, then a fit to the pixels of the tip end.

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
    xy_img = frame.to_mm(refined[:, 0], refined[:, 1])
    theta_poly = _fit_tip_angle(
        xy_img, centreline.s_nom / s, options.fit_window_mm, options.chord_mm
    )
    theta_poly_px = theta_poly / np.array([s * s, s, 1.0])  # same polynomial, arc length in px
    tip_angle, correction, rms_px = _pixel_tangent(
        frame.dark, refined[-1], theta_poly_px, frame.radius_px, options.fit_window_mm * s
    )
    fit_ok = math.isfinite(rms_px) and abs(correction) <= MAX_PIXEL_CORRECTION
    if not fit_ok:  # the pixel fit failed or disagrees with the centreline: keep the chord
        tip_angle = float(theta_poly[-1])
    return Tangent(angle=tip_angle, correction=correction, rms_px=rms_px, fit_ok=fit_ok)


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
"""Degree of the polynomial offset of the band from the reference curve in the tip fit."""

MAX_PIXEL_CORRECTION = math.radians(5.0)
"""Largest accepted change of the tip angle by the pixel fit over the centreline estimate, rad."""

BAND_MARGIN_PX = 2.0
"""Half-width of the band used by the tip fit beyond the robot's radius, px."""

TAPER_PX = 6.0
"""Length (px) of the smooth ends of the tip-fit window."""


def _smooth_step(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """0 below 0, 1 above 1, sin^2 in between (continuous slope: the pixel sums stay accurate)."""
    return np.sin(0.5 * np.pi * np.clip(x, 0.0, 1.0)) ** 2


def _pixel_tangent(
    dark: NDArray[np.float32],
    tip: NDArray[np.float64],
    theta_poly: NDArray[np.float64],
    radius: float,
    window: float,
) -> tuple[float, float, float]:
    """Tip tangent angle (rad, image frame) from all pixels of the last ``window`` px.

    ``theta_poly`` (quadratic, highest power first, in px of arc length from the tip,
    negative toward the clamp) is the first estimate of the angle near the tip; it
    defines a smooth reference curve ending at ``tip``. Every pixel near it gets
    curvilinear coordinates: q, the distance back along the reference to its foot point,
    and delta, its signed offset along the reference's normal. The band's offset from
    the reference is then a small smooth function, fitted as a cubic
    ``delta(q) = a0 + a1 q + a2 q^2 + a3 q^3`` by weighted least squares over
    ``0 < q < window``. Weights are the raw darkness (neither thresholded nor clipped:
    the weighted centre of a box-sampled band is then exact whatever the pixel phase,
    and zero-mean noise cancels) times soft ends (4 px ramps in q); weights and bounds
    depend on q alone, so each cut across the band is weighted symmetrically. Two
    passes, the second on the band around the first fit. The tip tangent follows from
    ``a1``.

    Returns the angle (unwrapped near the first estimate), the correction (rad) and the
    weighted rms spread of the pixels about the fit (px; about 0.58 radius for a clean
    band of uniform darkness). A failed fit returns the first estimate and inf.
    """
    theta0 = float(theta_poly[-1])
    h, w = dark.shape
    reach = window + radius + 4.0
    q_ref = np.arange(0.0, reach + 0.5, 0.5)
    th_ref = np.polyval(theta_poly, -q_ref)
    bu, bv = np.sin(th_ref), np.cos(th_ref)  # unit tangent pointing back toward the clamp
    nu, nv = np.cos(th_ref), -np.sin(th_ref)
    step_u = 0.5 * (bu[1:] + bu[:-1]) * 0.5
    step_v = 0.5 * (bv[1:] + bv[:-1]) * 0.5
    ref_u = tip[0] + np.concatenate([[0.0], np.cumsum(step_u)])
    ref_v = tip[1] + np.concatenate([[0.0], np.cumsum(step_v)])
    pad = radius + 4.0
    u_lo = max(0, int(math.floor(ref_u.min() - pad)))
    u_hi = min(w, int(math.ceil(ref_u.max() + pad)) + 1)
    v_lo = max(0, int(math.floor(ref_v.min() - pad)))
    v_hi = min(h, int(math.ceil(ref_v.max() + pad)) + 1)
    if u_lo >= u_hi or v_lo >= v_hi:
        return theta0, 0.0, math.inf
    # candidate pixels: a fat rasterized band around the reference (geometry only, so the
    # selection does not depend on the grey levels)
    mask = np.zeros((v_hi - v_lo, u_hi - u_lo), np.uint8)
    poly = np.stack([ref_u - u_lo, ref_v - v_lo], axis=-1)
    cv2.polylines(
        mask,
        [np.round(poly * 16.0).astype(np.int32).reshape(-1, 1, 2)],
        False,
        1,
        int(2.0 * (radius + BAND_MARGIN_PX + 2.5)),
        cv2.LINE_8,
        4,
    )
    iv, iu = np.nonzero(mask)
    iv += v_lo
    iu += u_lo
    pu = iu.astype(np.float64)
    pv = iv.astype(np.float64)
    # foot points on the reference: projection on the tip tangent, then two Newton steps
    q = np.clip((pu - tip[0]) * bu[0] + (pv - tip[1]) * bv[0], 0.0, reach)
    for _ in range(2):
        eu = pu - np.interp(q, q_ref, ref_u)
        ev = pv - np.interp(q, q_ref, ref_v)
        q = np.clip(q + eu * np.interp(q, q_ref, bu) + ev * np.interp(q, q_ref, bv), 0.0, reach)
    eu = pu - np.interp(q, q_ref, ref_u)
    ev = pv - np.interp(q, q_ref, ref_v)
    delta = eu * np.interp(q, q_ref, nu) + ev * np.interp(q, q_ref, nv)
    taper = min(TAPER_PX, 0.5 * window)
    wgt = dark[iv, iu].astype(np.float64)
    wgt *= _smooth_step(q / taper) * _smooth_step((window - q) / taper)
    in_window = (q > 0.0) & (q < window)
    half = radius + BAND_MARGIN_PX
    ncoef = DELTA_DEGREE + 1
    scale = window ** np.arange(DELTA_DEGREE, -1, -1, dtype=np.float64)
    coef = np.zeros(ncoef)
    for _ in range(2):
        band = in_window & (np.abs(delta - np.polyval(coef, q)) <= half)
        qs, ds, ws = q[band], delta[band], wgt[band]
        if qs.size < 12 or ws.sum() <= 0.0:
            return theta0, 0.0, math.inf
        a = np.vander(qs / window, ncoef)
        try:
            sol = np.linalg.solve(a.T @ (ws[:, None] * a), a.T @ (ws * ds))
        except np.linalg.LinAlgError:
            return theta0, 0.0, math.inf
        coef = sol / scale
    resid = ds - np.polyval(coef, qs)
    rms = float(np.sqrt(max(0.0, np.sum(ws * resid**2) / np.sum(ws))))
    a1 = float(coef[-2])
    # back tangent of the band's centre at the tip: b0 + a1 n0; outward: the opposite
    tu, tv = -(bu[0] + a1 * nu[0]), -(bv[0] + a1 * nv[0])
    angle = theta0 + wrap(math.atan2(-tu, -tv) - theta0)
    return angle, angle - theta0, rms
