"""Small shims over OpenCV API differences.

The project runs on opencv-python-headless 4.x and 5.x. Imported by the vision code and
by the rig's camera effects, so that both undistort points the same way.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["undistort_pixels"]

_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)


def undistort_pixels(uv: ArrayLike, k: ArrayLike, d: ArrayLike) -> NDArray[np.float64]:
    """Ideal (undistorted) pixel coordinates of distorted ones, iterated to convergence.

    Parameters
    ----------
    uv : array_like, shape (n, 2)
        Pixel coordinates in the distorted image, px.
    k : array_like, shape (3, 3)
        Intrinsic matrix; the result is expressed with the same matrix (P = K).
    d : array_like, shape (4,) or (5,)
        plumb_bob coefficients (k1, k2, p1, p2[, k3]).

    Returns
    -------
    ndarray, shape (n, 2)
        The ideal pixel coordinates, px (40 iterations at most, to 1e-10).

    Notes
    -----
    OpenCV 4.x runs a fixed 5 iterations in ``undistortPoints`` and offers
    ``undistortPointsIter`` with termination criteria; OpenCV 5 dropped the latter and
    takes ``criteria`` in ``undistortPoints``.
    """
    pts = np.ascontiguousarray(np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2))
    k = np.asarray(k, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    # opencv-python's stubs are those of the installed 4.x: they do not allow R=None in
    # undistortPointsIter (OpenCV does, an identity rotation) and lack 5.x's criteria
    if hasattr(cv2, "undistortPointsIter"):
        out = cv2.undistortPointsIter(pts, k, d, None, k, _CRITERIA)  # type: ignore[call-overload]
    else:
        out = cv2.undistortPoints(pts, k, d, P=k, criteria=_CRITERIA)  # type: ignore[call-overload]
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)
