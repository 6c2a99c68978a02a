"""Cross-sections of the robot: its two edges, found with its known width.

A cross-section is the foreground sampled along the normal of the centreline every
:data:`SAMPLE_PX` px (the robot bright). Its smoothed derivative ``D`` (a derivative of
a Gaussian) has a positive lobe at the robot's left edge and a negative one at its
right edge; the *width template* ``S(c) = D(c - w/2) - D(c + w/2)`` peaks where a pair
of edges the robot's width apart is centred, whatever the levels on either side. So a
shadow beside the robot (a lower step), a highlight on it (edges inside it), a grid
line crossing it or a gradient across it move neither edge, where a threshold or a
centroid would. Each edge is then placed at its derivative's extremum (parabolic
sub-sample), and the centre is their mean.

All functions are vectorized over sections (rows of a 2-D array).
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SAMPLE_PX",
    "derivative",
    "edge_pair",
    "template",
    "template_peaks",
]

SAMPLE_PX = 0.5
"""Spacing of the samples of a cross-section, px."""


def smoothing_px(robot_width_px: float) -> float:
    """Standard deviation (px) of the Gaussian the derivative is taken of."""
    return float(min(1.5, max(0.6, 0.12 * robot_width_px)))


@functools.lru_cache(maxsize=32)
def _kernel(sigma_samples: float) -> NDArray[np.float32]:
    half = int(math.ceil(3.0 * sigma_samples))
    x = np.arange(-half, half + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma_samples) ** 2)
    g /= g.sum()
    d = np.gradient(g)  # derivative per sample of a unit-area Gaussian
    # correlation kernel (cv2.filter2D correlates): out[i] = sum_k k[k] p[i + k]
    return np.asarray(d[::-1] / SAMPLE_PX, dtype=np.float32)[None, :]


def derivative(profiles: NDArray[np.float32], robot_width_px: float) -> NDArray[np.float32]:
    """Smoothed derivative along each section (per px), same shape as ``profiles`` (n, m)."""
    k = _kernel(smoothing_px(robot_width_px) / SAMPLE_PX)
    p = np.ascontiguousarray(profiles, dtype=np.float32)
    out = cv2.filter2D(p, cv2.CV_32F, k, borderType=cv2.BORDER_REPLICATE)
    return np.asarray(out, dtype=np.float32)


def template(d: NDArray[np.float32], robot_width_px: float) -> NDArray[np.float32]:
    """The width template ``S(c) = D(c - w/2) - D(c + w/2)`` for every sample c, (n, m).

    Outside the section the derivative counts as 0.
    """
    n, m = d.shape
    hw = 0.5 * robot_width_px / SAMPLE_PX
    i0 = int(math.floor(hw))
    frac = np.float32(hw - i0)
    pad = i0 + 2
    dp = np.zeros((n, m + 2 * pad), np.float32)
    dp[:, pad : pad + m] = d

    def shifted(offset: int) -> NDArray[np.float32]:
        return dp[:, pad + offset : pad + offset + m]

    left = (1 - frac) * shifted(-i0) + frac * shifted(-i0 - 1)
    right = (1 - frac) * shifted(i0) + frac * shifted(i0 + 1)
    return np.asarray(left - right, dtype=np.float32)


def template_peaks(s_row: NDArray[np.float32], level: float) -> NDArray[np.intp]:
    """Indices of the local maxima of one template row above ``level``."""
    s = s_row
    inner = (s[1:-1] >= s[:-2]) & (s[1:-1] > s[2:]) & (s[1:-1] > level)
    return np.flatnonzero(inner) + 1


def _parabola(
    y0: NDArray[np.float32], y1: NDArray[np.float32], y2: NDArray[np.float32]
) -> NDArray[np.float64]:
    den = (y0 - 2.0 * y1 + y2).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(np.abs(den) > 1e-12, 0.5 * (y0 - y2) / den, 0.0)
    return np.clip(off, -0.5, 0.5)


def edge_pair(
    d: NDArray[np.float32],
    centre: NDArray[np.float64],
    robot_width_px: float,
    profiles: NDArray[np.float32] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The robot's edges in each section near ``centre`` (sample index per row).

    The left edge is first placed at the derivative's maximum within a third of the
    width (at least 2 samples) of ``centre - w/2``, the right edge at its minimum near
    ``centre + w/2``. With ``profiles`` each edge is then refined by the area of the
    step around it (:func:`_area_edge`: exact for any blur and pixel phase, whatever the
    levels on either side); without, by a parabola through the extremum.

    Returns
    -------
    left, right : ndarray, shape (n,)
        Edge positions, samples (fractional).
    strength : ndarray, shape (n,)
        ``D(left) - D(right)``: the sum of the edges' slopes (per px).
    """
    n, m = d.shape
    hw = 0.5 * robot_width_px / SAMPLE_PX
    reach = max(2, int(math.ceil(robot_width_px / 3.0 / SAMPLE_PX)))
    span = np.arange(-reach, reach + 1)
    rows = np.arange(n)

    def extreme(
        target: NDArray[np.float64], sign: float
    ) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float32]]:
        idx = np.clip(np.rint(target)[:, None].astype(np.intp) + span[None, :], 1, m - 2)
        vals = sign * d[rows[:, None], idx]
        i = idx[rows, np.argmax(vals, axis=1)]
        y0, y1, y2 = sign * d[rows, i - 1], sign * d[rows, i], sign * d[rows, i + 1]
        return i, i + _parabola(y0, y1, y2), sign * y1

    il, left, dl = extreme(centre - hw, 1.0)
    ir, right, dr = extreme(centre + hw, -1.0)
    if profiles is not None:
        half = max(4, int(math.ceil(max(2.0, 0.3 * robot_width_px) / SAMPLE_PX)))
        half = min(half, max(2, int(0.5 * (ir - il).min()) if n else half))
        left = _area_edge(profiles, il, half, rising=True, fallback=left)
        right = _area_edge(profiles, ir, half, rising=False, fallback=right)
    return left, right, (dl - dr).astype(np.float64)


def _area_edge(
    p: NDArray[np.float32],
    at: NDArray[np.intp],
    half: int,
    *,
    rising: bool,
    fallback: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Edge position (samples) from the area of the step in ``at - half .. at + half``.

    With the levels lo (outside) and hi (inside) read at the window's ends (two samples
    each), the edge is where a sharp step between them would have the same area. Rows
    whose step is too small to say keep ``fallback``.
    """
    n, m = p.shape
    rows = np.arange(n)[:, None]
    lo_i = np.clip(at - half, 0, m - 1)
    hi_i = np.clip(at + half, 0, m - 1)
    k = np.arange(2 * half + 1)[None, :]
    idx = np.clip(lo_i[:, None] + k, 0, m - 1)
    seg = p[rows, idx].astype(np.float64)
    a_lvl = 0.5 * (seg[:, 0] + seg[:, 1])
    b_lvl = 0.5 * (seg[:, -1] + seg[:, -2])
    # trapezoid area over the window, in samples
    area = seg[:, 1:-1].sum(axis=1) + 0.5 * (seg[:, 0] + seg[:, -1])
    width = float(2 * half)
    step = b_lvl - a_lvl  # > 0 for a rising edge
    with np.errstate(divide="ignore", invalid="ignore"):
        # a sharp step at x (from the window start) has area a_lvl * x + b_lvl * (width - x)
        x = (b_lvl * width - area) / step
    good = (np.abs(step) > 1e-6) & (x >= 0.0) & (x <= width) & ((step > 0) == rising)
    good &= (hi_i - lo_i) == 2 * half
    return np.where(good, lo_i + x, fallback)


def section_half_width(robot_width_px: float) -> float:
    """Half the length (px) of a section that holds both edges and their search ranges."""
    return (
        0.5 * robot_width_px
        + max(2.0, robot_width_px / 3.0)
        + 3.0 * smoothing_px(robot_width_px)
        + 2.0
    )


def sample_sections(
    fg: NDArray[np.float32],
    cu: NDArray[np.float64],
    cv: NDArray[np.float64],
    th: NDArray[np.float64],
    half_px: float,
) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """Sections (n, m) across the centreline at points (cu, cv) with image angles ``th``.

    Each is the mean of three rows (along the centreline, 1 px apart), sampled every
    :data:`SAMPLE_PX` px along the normal ``(cos th, -sin th)`` from ``-half_px`` to
    ``+half_px``; returns them and the offsets (m,) px.
    """
    du, dv = -np.sin(th), -np.cos(th)
    nu, nv = np.cos(th), -np.sin(th)
    offs = np.arange(-half_px, half_px + 1e-9, SAMPLE_PX)
    rows = np.array([-1.0, 0.0, 1.0])
    uu = (
        cu[:, None, None]
        + rows[None, :, None] * du[:, None, None]
        + offs[None, None, :] * nu[:, None, None]
    )
    vv = (
        cv[:, None, None]
        + rows[None, :, None] * dv[:, None, None]
        + offs[None, None, :] * nv[:, None, None]
    )
    n, m = cu.size, offs.size
    prof = cv2.remap(
        fg,
        uu.reshape(n * 3, m).astype(np.float32),
        vv.reshape(n * 3, m).astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    return np.asarray(prof, dtype=np.float32).reshape(n, 3, m).mean(axis=1), offs


def section_centres(
    profiles: NDArray[np.float32], offs: NDArray[np.float64], robot_width_px: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The robot's centre offset (px), width (px) and edge strength in each section.

    The template's peak within a quarter width of the section's middle places the pair
    of edges (:func:`edge_pair`).
    """
    d = derivative(profiles, robot_width_px)
    s = template(d, robot_width_px)
    mid = (offs.size - 1) / 2.0
    reach = max(1, int(math.ceil(0.25 * robot_width_px / SAMPLE_PX)))
    lo, hi = int(mid) - reach, int(mid) + reach + 1
    guess = lo + np.argmax(s[:, lo:hi], axis=1).astype(np.float64)
    left, right, strength = edge_pair(d, guess, robot_width_px, profiles)
    centre = offs[0] + 0.5 * (left + right) * SAMPLE_PX
    return centre, (right - left) * SAMPLE_PX, strength
