"""Stage 3 of the tracker: the dense sub-pixel centreline.

Cross-sections every ``refine_spacing_mm`` along the coarse centreline move each point
onto the darkness centroid, in one vectorized pass (raw darkness, so the centroid is
linear in the grey levels and unbiased by noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.end import End
from amscr_ros.vision.frame import Frame
from amscr_ros.vision.march import March
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.section import sample_sections, section_centres, section_half_width

__all__ = ["Centreline", "refine_centreline"]


@dataclass(frozen=True)
class Centreline:
    """The refined centreline of :func:`refine_centreline`.

    Parameters
    ----------
    points : ndarray, shape (k, 2)
        (u, v) px as seen in the image: clamp exit, refined samples, tip.
    s_nom : ndarray, shape (k,)
        Nominal arc length of each point along the coarse centreline, px.
    end_exclusion_px : float
        Length before the tip whose sections the end's shape makes lopsided (an oblique
        cut), px; the tip fit leaves them out.
    """

    points: NDArray[np.float64]
    s_nom: NDArray[np.float64]
    end_exclusion_px: float = 0.0


def refine_centreline(frame: Frame, march: March, end: End, options: TrackerOptions) -> Centreline:
    """Refine the coarse centreline (``end.coarse``) every ``options.refine_spacing_mm``.

    Parameters
    ----------
    frame : Frame
        The prepared frame.
    march : March
        The march (its robot darkness ``ref``).
    end : End
        The coarse centreline, clamp exit to tip.
    options : TrackerOptions
        ``refine_spacing_mm``.

    Returns
    -------
    Centreline
    """
    points, s_nom = _refine(
        frame.fg,
        end.coarse,
        frame.radius_px,
        march.ref,
        options.refine_spacing_mm * frame.px_per_mm,
    )
    exclusion = abs(end.slope) * frame.radius_px + 1.0 if end.shape == "cut" else 0.0
    return Centreline(points=points, s_nom=s_nom, end_exclusion_px=exclusion)


# ---------------------------------------------------------------------- kernels
def _refine(
    fg: NDArray[np.float32],
    coarse: NDArray[np.float64],
    radius: float,
    ref: float,
    spacing: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Dense sub-pixel centreline from the coarse one, in one vectorized pass.

    The coarse polyline (px, clamp exit first, tip last) is resampled every ``spacing``
    px; at each sample a section across the robot (three rows, 0.5 px steps) gives the
    pair of edges (:mod:`amscr_ros.vision.section`), and the point moves along the
    normal onto their middle. Returns the points (clamp exit, refined samples, tip),
    shape (k, 2) px, and their nominal arc lengths (px) along the coarse polyline.
    """
    seg = np.hypot(*np.diff(coarse, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    coarse = coarse[keep]
    d = np.diff(coarse, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    chord = np.unwrap(np.arctan2(-d[:, 0], -d[:, 1]))
    mid = 0.5 * (cum[:-1] + cum[1:])
    s_d = np.arange(spacing, cum[-1] - 0.5 * spacing, spacing)
    if s_d.size == 0:
        return coarse[[0, -1]], cum[[0, -1]]
    cu = np.interp(s_d, cum, coarse[:, 0])
    cv = np.interp(s_d, cum, coarse[:, 1])
    th = np.interp(s_d, mid, chord)
    nu, nv = np.cos(th), -np.sin(th)
    prof, offs = sample_sections(fg, cu, cv, th, section_half_width(2.0 * radius))
    off, width, strength = section_centres(prof, offs, 2.0 * radius)
    off = np.where(np.abs(off) <= radius, off, 0.0)  # no pair of edges found: keep the guess
    pts = np.stack([cu + off * nu, cv + off * nv], axis=-1)
    out = np.vstack([coarse[:1], pts, coarse[-1:]])
    return out, np.concatenate([[0.0], s_d, [cum[-1]]])
