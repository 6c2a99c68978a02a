"""The tracker's stages, each on its own, and the driver's way of swapping one.

Stages of amscr_ros.vision: frame, march, end, refine, tangent, world, confidence.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from amscr_ros.rig.camera import DEFAULT_CAMERA, arc_shape, render_robot, world_to_pixel
from amscr_ros.vision import DEFAULT_STAGES, Invalid, TrackerOptions, measure_tip
from amscr_ros.vision.confidence import assess
from amscr_ros.vision.end import End, find_end
from amscr_ros.vision.frame import Frame, prepare_frame
from amscr_ros.vision.march import March, march_centreline
from amscr_ros.vision.refine import Centreline, refine_centreline
from amscr_ros.vision.tangent import Tangent, tip_tangent
from amscr_ros.vision.world import World, to_world

SPEC = DEFAULT_CAMERA
OPTIONS = TrackerOptions()
DEG = 60.0
RADIUS_MM = 25.0 / math.radians(DEG)  # the arc's circle is centred at (-R, 0) mm


@pytest.fixture(scope="module")
def arc():
    shape = arc_shape(math.radians(DEG), n=1000)
    return shape, render_robot(shape, SPEC)


def off_arc_px(points_px: np.ndarray) -> np.ndarray:
    """Distance (px) of image points from the rendered arc's circle."""
    centre = world_to_pixel(np.array([-RADIUS_MM * 1e-3, 0.0]), SPEC)
    return np.abs(np.hypot(*(points_px - centre).T) - RADIUS_MM * SPEC.px_per_mm)


def run_to(stage: str, image: np.ndarray, options: TrackerOptions = OPTIONS) -> dict:
    """Run the stages up to ``stage``; their results by name."""
    out: dict = {"frame": prepare_frame(image, SPEC, options)}
    if stage == "frame":
        return out
    out["march"] = march_centreline(out["frame"], options)
    if stage == "march":
        return out
    out["end"] = find_end(out["frame"], out["march"], options)
    if stage == "end":
        return out
    out["centreline"] = refine_centreline(out["frame"], out["march"], out["end"], options)
    out["tangent"] = tip_tangent(out["frame"], out["centreline"], options)
    out["world"] = to_world(out["frame"], out["centreline"], out["tangent"], options)
    return out


def test_frame_foreground_and_clamp(arc):
    _, img = arc
    frame = run_to("frame", img)["frame"]
    assert isinstance(frame, Frame)
    assert frame.polarity == "dark"
    assert frame.contrast == pytest.approx(1.0 - SPEC.robot_grey / SPEC.background_grey, abs=0.02)
    u, v = world_to_pixel(np.array([0.0, 0.003]), SPEC).round().astype(int)
    assert frame.fg[v, u] == pytest.approx(1.0, abs=0.02)  # on the robot
    assert abs(frame.fg[50, 50]) < 0.02  # background
    block = int(SPEC.base_v_px) + 5, int(SPEC.base_v_px + SPEC.clamp_block_length_mm * 10) - 5
    assert np.all(frame.fg[block[0] : block[1], int(SPEC.base_u_px)] == 0.0)  # clamp
    assert (frame.start_u, frame.start_v) == (SPEC.base_u_px, SPEC.base_v_px)


@pytest.mark.parametrize(
    ("image", "words"),
    [
        (np.zeros((4, 4), np.uint8), "shape"),
        (np.zeros(SPEC.shape, np.uint8), "too dark"),
        ("frame", "numpy array"),
    ],
)
def test_frame_refusals(image, words):
    out = prepare_frame(image, SPEC, OPTIONS)
    assert isinstance(out, Invalid) and words in out.reason


def test_march_follows_the_arc(arc):
    _, img = arc
    march = run_to("march", img)["march"]
    assert isinstance(march, March)
    assert march.points.shape[0] > 20 and not march.tie_broken
    assert off_arc_px(march.points).max() < 0.3
    assert math.degrees(march.theta) == pytest.approx(DEG, abs=3.0)  # last chord, before the cap
    assert np.all(np.abs(march.widths / (SPEC.robot_width_mm * SPEC.px_per_mm) - 1.0) < 0.3)


def test_march_refuses_a_fork_without_a_previous_angle():
    from amscr_ros.rig.camera import _draw_rod

    a = math.radians(35.0)
    fork = np.array([0.0, 0.015])
    img = render_robot(
        np.vstack([[0.0, 0.0], fork, fork + 0.010 * np.array([-math.sin(a), math.cos(a)])]), SPEC
    )
    other = world_to_pixel(
        np.vstack([fork, fork + 0.010 * np.array([math.sin(a), math.cos(a)])]), SPEC
    )
    _draw_rod(img, other, 0.5 * SPEC.robot_width_mm * SPEC.px_per_mm, SPEC.robot_grey)
    frame = prepare_frame(img, SPEC, OPTIONS)
    out = march_centreline(frame, OPTIONS)
    assert isinstance(out, Invalid) and "two branches" in out.reason
    assert out.centreline_mm[-1, 1] == pytest.approx(15.0, abs=1.5)  # how far it got
    chosen = march_centreline(frame, OPTIONS, previous_tip_angle_rad=a)
    assert isinstance(chosen, March) and chosen.tie_broken


@pytest.mark.parametrize("cap", ["round", "flat"])
def test_end_finds_the_tip(arc, cap):
    shape, img = arc
    options = TrackerOptions(tip_cap=cap)
    end = run_to("end", img, options)["end"]
    assert isinstance(end, End)
    truth = world_to_pixel(shape[-1], SPEC)
    along = 0.0 if cap == "round" else 0.5 * SPEC.robot_width_mm * SPEC.px_per_mm
    # the round cap ends the centreline at the truth; a flat cut reads the cap as robot
    assert np.hypot(*(end.tip - truth)) == pytest.approx(along, abs=0.5)
    np.testing.assert_array_equal(end.coarse[-1], end.tip)


def test_refine_and_tangent_on_the_arc(arc):
    _, img = arc
    out = run_to("world", img)
    centreline, tangent = out["centreline"], out["tangent"]
    assert isinstance(centreline, Centreline) and isinstance(tangent, Tangent)
    assert off_arc_px(centreline.points[1:-1]).max() < 0.1
    assert np.all(np.diff(centreline.s_nom) > 0.0)
    assert tangent.fit_ok and math.degrees(tangent.angle) == pytest.approx(DEG, abs=0.3)


def test_world_maps_pixels_to_mm(arc):
    shape, img = arc
    out = run_to("world", img)
    world = out["world"]
    assert isinstance(world, World)
    np.testing.assert_allclose(world.centreline_mm[0], [0.0, 0.0])
    np.testing.assert_allclose(world.centreline_mm[-1], shape[-1] * 1e3, atol=0.05)
    assert world.length_mm == pytest.approx(25.0, abs=0.1)
    # with an (ideal) distortion of zero, the same numbers come back
    zero = TrackerOptions(distortion=(0.0, 0.0, 0.0, 0.0))
    again = to_world(out["frame"], out["centreline"], out["tangent"], zero)
    np.testing.assert_allclose(again.centreline_mm, world.centreline_mm, atol=1e-6)


def test_confidence_and_length_check(arc):
    _, img = arc
    out = run_to("world", img)
    args = (out["frame"], out["march"], out["tangent"], out["world"])
    conf = assess(*args, OPTIONS)
    assert isinstance(conf, float) and 0.8 <= conf <= 1.0
    short = assess(*args, TrackerOptions(expected_length_mm=20.0))
    assert isinstance(short, Invalid) and "visible length" in short.reason
    assert short.centreline_mm.shape == out["world"].centreline_mm.shape


def test_a_stage_can_be_swapped(arc):
    _, img = arc
    calls = []

    def no_end(frame, march, options):
        calls.append(march.points.shape)
        return Invalid("no end today")

    res = measure_tip(img, SPEC, stages=dataclasses.replace(DEFAULT_STAGES, end=no_end))
    assert not res.valid and res.reason == "no end today" and len(calls) == 1
    assert measure_tip(img, SPEC, stages=DEFAULT_STAGES).valid
