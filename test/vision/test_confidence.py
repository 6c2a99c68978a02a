"""The confidence's shape and side features (amscr_ros.vision.confidence)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.rig.camera import DEFAULT_CAMERA, arc_shape, shape_from_angles
from amscr_ros.rig.camera_effects import Background, Lighting, Rod
from amscr_ros.rig.camera_scene import render_frame
from amscr_ros.vision.confidence import side_asymmetry, smooth_shape_residual
from amscr_ros.vision.frame import Frame, prepare_frame
from amscr_ros.vision.march import March, march_centreline
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.world import World


def _world(angles: np.ndarray, tip_offset_deg: float = 0.0) -> World:
    xy = shape_from_angles(angles)[::10] * 1e3  # mm
    d = np.diff(xy, axis=0)
    tip = float(angles[-1])  # the tangent at the tip
    length = float(np.hypot(*d.T).sum())
    return World(xy, tip + math.radians(tip_offset_deg), length)


def test_a_smooth_curve_has_no_residual_and_agrees_at_the_tip():
    u = np.linspace(0.0, 1.0, 1000)
    rms, disagreement = smooth_shape_residual(_world(1.2 * u**2))
    assert rms < 0.05 and disagreement < 0.2


def test_a_tip_tangent_turned_away_from_the_shape_disagrees():
    u = np.linspace(0.0, 1.0, 1000)
    _, disagreement = smooth_shape_residual(_world(1.2 * u**2, tip_offset_deg=4.0))
    assert disagreement == pytest.approx(4.0, abs=0.3)


def test_a_kinked_centreline_has_a_residual():
    u = np.linspace(0.0, 1.0, 1000)
    rms, _ = smooth_shape_residual(_world(np.where(u > 0.5, 0.6, 0.0)))
    assert rms > 2.0  # deg


def _measured(effects: list, seed: int) -> tuple[Frame, March]:
    img = render_frame(
        arc_shape(0.4, n=400), DEFAULT_CAMERA, effects, np.random.default_rng(seed), 0.0
    )
    frame = prepare_frame(img, DEFAULT_CAMERA, TrackerOptions())
    assert isinstance(frame, Frame)
    march = march_centreline(frame, TrackerOptions())
    assert isinstance(march, March)
    return frame, march


def test_a_shadow_on_one_side_is_asymmetric():
    opts = TrackerOptions()
    plain = side_asymmetry(*_measured([Rod()], 1), opts)
    lamp = Lighting(mode="front", elevation_deg=40.0, azimuth_deg=70.0, ambient=0.3)
    shadow = side_asymmetry(*_measured([Background(kind="paper", seed=5), lamp, Rod()], 1), opts)
    assert plain[0] < 0.05 and plain[1] < 0.05
    assert shadow[0] > 2.0 * plain[0] + 0.05


def test_a_refusal_names_the_evidence_that_weighed_most():
    from amscr_ros.vision.confidence import (
        EVIDENCE,
        FEATURES,
        MIN_CONFIDENCE,
        REFERENCE,
        logistic,
        weakest_evidence,
    )

    x = np.array(REFERENCE)
    assert logistic(x) > 0.8  # the typical good frame is trusted
    x[FEATURES.index("tip_disagreement")] = 8.0
    assert weakest_evidence(x) == "tip_disagreement"
    assert logistic(x) < MIN_CONFIDENCE
    assert set(EVIDENCE) == set(FEATURES)


def test_a_calibrated_round_end_leaves_the_cap_to_each_frame():
    import dataclasses

    from amscr_ros.vision.calibration import calibrate_zero_field
    from amscr_ros.vision.tracker import options_for

    img = render_frame(
        arc_shape(0.0, n=400), DEFAULT_CAMERA, [Rod()], np.random.default_rng(3), 0.0
    )
    cal = calibrate_zero_field(img)
    auto = TrackerOptions(tip_cap="auto")
    for end, want in (("round", "auto"), ("flat", "flat"), ("cut", "cut")):
        got = options_for(dataclasses.replace(cal, rod_end=end), auto)
        assert got.tip_cap == want
    assert (
        options_for(
            dataclasses.replace(cal, rod_end="cut"), TrackerOptions(tip_cap="round")
        ).tip_cap
        == "round"
    )
