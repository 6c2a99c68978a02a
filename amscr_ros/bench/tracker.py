"""Benchmark of the tip tracker on synthetic frames (used by ``amscr bench``).

Timing is measured here and reported, never asserted in tests: it depends on the machine
and its load. The frames come from the simulated camera (:mod:`amscr_ros.rig.camera`),
imported inside :func:`bench_tracker` only: the tracker itself (``vision/tip.py``) stays
independent of the rig, and importing this module imports no rig code.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from amscr_ros.vision.errors import TrackerOptionsError
from amscr_ros.vision.tip import TrackerOptions, measure_tip

__all__ = ["bench_tracker"]


def bench_tracker(
    n_frames: int = 200,
    *,
    seed: int = 0,
    effects: Sequence[object] = (),
    options: TrackerOptions = TrackerOptions(),
    warmup: int = 5,
) -> dict[str, Any]:
    """Time :func:`~amscr_ros.vision.tip.measure_tip` on random smooth postures.

    Parameters
    ----------
    n_frames : int
        Number of timed frames (1..100000), each a different random posture with tip
        angles up to +-200 deg, rendered by the default camera before timing starts.
    seed : int
        Seed of the postures (and of the effects' random stream).
    effects : sequence of camera effects
        Applied to every frame before timing (e.g. ``[SensorNoise(3.0)]``); default ideal.
    options : TrackerOptions
        Tracker options.
    warmup : int
        Untimed calls before the timed ones (caches, first-call costs).

    Returns
    -------
    dict
        ``n_frames``; ``median_ms``, ``p95_ms``, ``max_ms``, ``mean_ms``: wall time of
        one measurement (ms, single thread); ``render_median_ms``: time to render one
        ideal frame; ``valid_fraction``; ``max_angle_error_deg``, ``rms_angle_error_deg``,
        ``max_position_error_mm`` over the valid frames.
    """
    if (
        isinstance(n_frames, bool)
        or not isinstance(n_frames, (int, np.integer))
        or not 1 <= n_frames <= 100_000
    ):
        raise TrackerOptionsError(
            f"n_frames must be a whole number in [1, 100000], got {n_frames!r}"
        )
    from amscr_ros.rig.camera import DEFAULT_CAMERA, random_smooth_shape, render_robot
    from amscr_ros.rig.camera_effects import apply_camera_effects

    spec = DEFAULT_CAMERA
    rng = np.random.default_rng(seed)
    frames, truths, render_s = [], [], []
    for _ in range(int(n_frames)):
        shape, tip = random_smooth_shape(rng, spec)
        t0 = time.perf_counter()
        img = render_robot(shape, spec)
        render_s.append(time.perf_counter() - t0)
        if effects:
            out = apply_camera_effects(img, list(effects), rng, 0.0, camera=spec)
            img = img if out is None else out
        frames.append(img)
        truths.append((tip, shape[-1, 0] * 1e3, shape[-1, 1] * 1e3))
    for i in range(min(max(0, int(warmup)), len(frames))):
        measure_tip(frames[i], spec, options=options)

    times, ang_err, pos_err = [], [], []
    for img, (tip, x_mm, y_mm) in zip(frames, truths, strict=True):
        t0 = time.perf_counter()
        res = measure_tip(img, spec, options=options)
        times.append(time.perf_counter() - t0)
        if res.valid:
            ang_err.append(math.degrees(res.tip_angle_rad - tip))
            pos_err.append(math.hypot(res.tip_x_mm - x_mm, res.tip_y_mm - y_mm))
    ms = np.asarray(times) * 1e3
    ang = np.asarray(ang_err)
    return {
        "n_frames": int(n_frames),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "max_ms": float(ms.max()),
        "mean_ms": float(ms.mean()),
        "render_median_ms": float(np.median(render_s) * 1e3),
        "valid_fraction": len(ang_err) / len(frames),
        "max_angle_error_deg": float(np.abs(ang).max()) if ang.size else math.nan,
        "rms_angle_error_deg": float(np.sqrt(np.mean(ang**2))) if ang.size else math.nan,
        "max_position_error_mm": float(max(pos_err)) if pos_err else math.nan,
    }
