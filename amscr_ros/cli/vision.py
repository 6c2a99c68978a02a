"""``amscr track`` and ``amscr camera-calibrate``: the tracker on files, without ROS.

``amscr track FILE... [--calibration FILE] [--json]`` measures every frame of images,
videos and folders of images (:func:`amscr_ros.vision.sources.open_source`) with
:class:`amscr_ros.vision.tracker.Tracker`, the code path of the ``tracker`` node: the
camera is the calibration file's (:func:`~amscr_ros.vision.calibration.load_calibration`)
or, without one, the simulated rig's default camera
(:data:`~amscr_ros.rig.camera.DEFAULT_CAMERA`); every tracker option is a flag
(``--tip-cap``, ``--polarity``, ``--fit-window-mm`` ...; defaults of
:class:`~amscr_ros.vision.options.TrackerOptions`, completed by the calibration as
:func:`~amscr_ros.vision.tracker.options_for` says, except that an
``--expected-length-mm`` given wins over the calibrated free length). The tracker's
memory (the last valid tip angle) is reset at the start of each FILE. ``--json`` prints
``{"frames": [{"source", "index", "valid", "tip_deg", "confidence", "reason", "t_s",
...}], "summary": {...}, "calibration": path or null}``.

``amscr camera-calibrate --zero-field IMAGE [--board-images IMAGE... --board COLSxROWS
--square-mm MM] [--plane-image IMAGE] --out FILE`` calibrates a lab camera: the lens from
checkerboard images (:func:`~amscr_ros.vision.calibration.calibrate_intrinsics`), the rig
frame on the image (clamp exit, roll, px/mm) from one frame of the straight robot at zero
field (:func:`~amscr_ros.vision.calibration.calibrate_zero_field`), optionally the jig
plane from a board lying on it (:func:`~amscr_ros.vision.calibration.refine_with_board`);
it writes the YAML file that ``amscr track --calibration`` reads.

A missing file, a video that does not decode, a file that is not a calibration or a frame
that cannot be calibrated from is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from amscr_ros.cli.common import AddCommand, CliError, Handler

MAX_TABLE_ROWS = 40
"""Frames the human table of ``amscr track`` lists before it only counts the rest."""


# ---------------------------------------------------------------------- options
def _tracker_specs() -> tuple[Any, ...]:
    from amscr_ros.params import specs_of
    from amscr_ros.vision.options import TrackerOptions

    return specs_of(TrackerOptions)


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _add_tracker_options(p: argparse.ArgumentParser) -> None:
    """One flag per :class:`TrackerOptions` field, from its range (``spec_field``)."""
    g = p.add_argument_group("tracker options (default: TrackerOptions; see docs/parameters.md)")
    for spec in _tracker_specs():
        help_text = f"{spec.description} ({spec.allowed()}; default {spec.default})"
        help_text = help_text.replace("%", "%%")
        if spec.choices:
            g.add_argument(_flag(spec.name), choices=spec.choices, help=help_text)
        else:
            g.add_argument(_flag(spec.name), type=float, metavar="X", help=help_text)


def _tracker_options(args: argparse.Namespace) -> Any:
    """The :class:`TrackerOptions` of the flags given (TrackerOptionsError names a bad one)."""
    from amscr_ros.vision.errors import TrackerOptionsError
    from amscr_ros.vision.options import TrackerOptions

    given = {
        spec.name: getattr(args, spec.name)
        for spec in _tracker_specs()
        if getattr(args, spec.name, None) is not None
    }
    try:
        return TrackerOptions(**given)
    except TrackerOptionsError as err:
        # name the flag, not the dataclass field
        text = " ".join(str(err).split())
        for name in given:
            text = re.sub(rf"TrackerOptions\.{name}\b=?", _flag(name) + " ", text)
        raise CliError(f"amscr track: {text}") from err


# ------------------------------------------------------------------------ track
def _frame_record(frame: Any, result: Any) -> dict[str, Any]:
    valid = bool(result.valid)
    return {
        "source": frame.source,
        "index": int(frame.index),
        "valid": valid,
        "tip_deg": float(math.degrees(result.tip_angle_rad)) if valid else None,
        "confidence": float(result.confidence),
        "reason": None if valid else result.reason,
        "t_s": frame.t_s,
        "tip_x_mm": float(result.tip_x_mm) if valid else None,
        "tip_y_mm": float(result.tip_y_mm) if valid else None,
        "length_mm": float(result.length_mm) if valid else None,
    }


def _summary(records: list[dict[str, Any]], threshold: float) -> dict[str, Any]:
    tips = np.array([r["tip_deg"] for r in records if r["valid"]], dtype=float)
    conf = np.array([r["confidence"] for r in records if r["valid"]], dtype=float)
    reasons: dict[str, int] = {}
    for r in records:
        if not r["valid"]:
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    return {
        "frames": len(records),
        "valid": int(tips.size),
        "invalid": len(records) - int(tips.size),
        "median_tip_deg": float(np.median(tips)) if tips.size else None,
        "min_tip_deg": float(tips.min()) if tips.size else None,
        "max_tip_deg": float(tips.max()) if tips.size else None,
        "median_confidence": float(np.median(conf)) if conf.size else None,
        "confidence_threshold": threshold,
        "trusted": int(np.sum(conf >= threshold)),
        "reasons": reasons,
    }


def run_track(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every frame of the FILEs (see the module docstring)."""
    from amscr_ros.bench.tracker import CONFIDENCE_THRESHOLD
    from amscr_ros.rig.camera import DEFAULT_CAMERA
    from amscr_ros.vision.calibration import load_calibration
    from amscr_ros.vision.sources import open_source
    from amscr_ros.vision.tracker import Tracker

    options = _tracker_options(args)
    camera: Any = load_calibration(args.calibration) if args.calibration else DEFAULT_CAMERA
    tracker = Tracker(camera, options)
    if args.expected_length_mm is not None and options.expected_length_mm is not None:
        # given on the command line: it wins over the calibration's free length
        tracker.options = dataclasses.replace(
            tracker.options, expected_length_mm=options.expected_length_mm
        )
    records: list[dict[str, Any]] = []
    with contextlib.ExitStack() as stack:
        # every FILE opened first: a bad one is refused before any frame is measured
        sources = [stack.enter_context(open_source(spec)) for spec in args.files]
        for source in sources:
            tracker.reset()
            for frame in source:
                records.append(_frame_record(frame, tracker.measure(frame.image)))
            source.close()
    out = {
        "frames": records,
        "summary": _summary(records, CONFIDENCE_THRESHOLD),
        "calibration": str(args.calibration) if args.calibration else None,
        "camera": {
            "width_px": int(camera.width_px),
            "height_px": int(camera.height_px),
            "px_per_mm": float(camera.px_per_mm),
        },
        "options": {s.name: getattr(tracker.options, s.name) for s in _tracker_specs()},
    }
    if not args.json:
        _print_track(out)
    return out


def _print_track(out: dict[str, Any]) -> None:
    rows = out["frames"]
    print(f"{'source':<32} {'index':>5} {'t s':>7} {'tip deg':>8} {'conf':>5}  reason")
    for r in rows[:MAX_TABLE_ROWS]:
        src = r["source"] if len(r["source"]) <= 32 else "..." + r["source"][-29:]
        t = "-" if r["t_s"] is None else f"{r['t_s']:.3f}"
        tip = "-" if r["tip_deg"] is None else f"{r['tip_deg']:.2f}"
        print(
            f"{src:<32} {r['index']:>5} {t:>7} {tip:>8} {r['confidence']:>5.2f}  "
            f"{r['reason'] or ''}"
        )
    if len(rows) > MAX_TABLE_ROWS:
        print(f"... {len(rows) - MAX_TABLE_ROWS} more frames (all of them with --json)")
    s = out["summary"]
    median = "-" if s["median_tip_deg"] is None else f"{s['median_tip_deg']:.2f} deg"
    camera = out["calibration"] or "the simulated rig's default camera (no --calibration)"
    print(
        f"{s['frames']} frames: {s['valid']} valid, {s['invalid']} invalid; median tip "
        f"{median}; {s['trusted']} with confidence >= {s['confidence_threshold']:g}; "
        f"camera: {camera}"
    )


# ------------------------------------------------------------ camera-calibrate
_BOARD = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def _board(text: str) -> tuple[int, int]:
    m = _BOARD.match(text)
    if m is None or min(int(m.group(1)), int(m.group(2))) < 2:
        raise CliError(
            f"amscr camera-calibrate: --board {text!r} must be COLSxROWS inner corners, "
            "each at least 2 (e.g. 9x6)"
        )
    return int(m.group(1)), int(m.group(2))


def _positive(value: float | None, flag: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise CliError(f"amscr camera-calibrate: {flag} must be a positive number, got {value:g}")


def _read(path: str) -> Any:
    """An image as uint8 (SourceError names a missing or undecodable file)."""
    from amscr_ros.vision.sources import read_frame_file

    return read_frame_file(path)


def run_camera_calibrate(args: argparse.Namespace) -> dict[str, Any]:
    """Calibrate the camera and write the file (see the module docstring)."""
    from amscr_ros.vision.calibration import (
        calibrate_intrinsics,
        calibrate_zero_field,
        refine_with_board,
        save_calibration,
    )

    for flag, value in (
        ("--square-mm", args.square_mm),
        ("--free-length-mm", args.free_length_mm),
        ("--robot-width-mm", args.robot_width_mm),
        ("--clamp-block-width-mm", args.clamp_block_width_mm),
        ("--clamp-block-length-mm", args.clamp_block_length_mm),
        ("--focal-px", args.focal_px),
    ):
        _positive(value, flag)
    boards_needed = bool(args.board_images) or args.plane_image is not None
    if boards_needed and (args.board is None or args.square_mm is None):
        raise CliError(
            "amscr camera-calibrate: --board-images and --plane-image need --board COLSxROWS "
            "and --square-mm MM"
        )
    board = _board(args.board) if args.board is not None else None
    zero = _read(args.zero_field)
    intrinsics = None
    if args.board_images:
        assert board is not None
        images = [_read(p) for p in args.board_images]
        intrinsics = calibrate_intrinsics(
            images, board=board, square_mm=args.square_mm, names=list(args.board_images)
        )
        if images[0].shape[:2] != zero.shape[:2]:
            raise CliError(
                f"amscr camera-calibrate: the board images are {images[0].shape[1]} x "
                f"{images[0].shape[0]} px, the zero-field frame {zero.shape[1]} x "
                f"{zero.shape[0]} px (the same camera and resolution are needed)"
            )
    sources = [Path(args.zero_field).name]
    if args.board_images:
        sources.append(f"{len(args.board_images)} board images")
    cal = calibrate_zero_field(
        zero,
        free_length_mm=args.free_length_mm,
        robot_width_mm=args.robot_width_mm,
        clamp_block_width_mm=args.clamp_block_width_mm,
        clamp_block_length_mm=args.clamp_block_length_mm,
        intrinsics=intrinsics,
        focal_px=args.focal_px,
        source="amscr camera-calibrate: " + ", ".join(sources),
    )
    if args.plane_image is not None:
        assert board is not None
        cal = refine_with_board(
            cal, _read(args.plane_image), board=board, square_mm=args.square_mm
        )
    path = save_calibration(cal, args.out)
    out = {
        "out": str(path),
        "width_px": cal.width_px,
        "height_px": cal.height_px,
        "px_per_mm": cal.px_per_mm,
        "roll_deg": cal.roll_deg,
        "base_px": [cal.base_u_px, cal.base_v_px],
        "reprojection_error_px": cal.reprojection_error_px,
        "board_images_used": intrinsics.images_used if intrinsics is not None else 0,
        "focal_px": cal.focal_px,
        "distortion": None if cal.distortion is None else list(cal.distortion),
        "plane_refined": cal.homography is not None,
        "straightness_px": cal.straightness_px,
        "polarity": cal.polarity,
        "rod_end": cal.rod_end,
        "free_length_mm": cal.free_length_mm,
        "robot_width_mm": cal.robot_width_mm,
    }
    if not args.json:
        reproj = (
            "-"
            if cal.reprojection_error_px is None
            else f"{cal.reprojection_error_px:.3f} px ({out['board_images_used']} board images)"
        )
        print(f"wrote {path}")
        print(
            f"  roll {cal.roll_deg:+.3f} deg, {cal.px_per_mm:.4f} px/mm, clamp exit at "
            f"({cal.base_u_px:.2f}, {cal.base_v_px:.2f}) px; image {cal.width_px} x "
            f"{cal.height_px} px"
        )
        print(
            f"  reprojection error {reproj}; plane board: "
            f"{'yes' if out['plane_refined'] else 'no'}; robot {cal.polarity}, end "
            f"{cal.rod_end}, straight within {cal.straightness_px:.2f} px rms"
        )
    return out


# --------------------------------------------------------------------- register
def register(add: AddCommand) -> dict[str, Handler]:
    """Add ``track`` and ``camera-calibrate``; return their handlers."""
    p = add(
        "track",
        "measure the robot's tip in images, videos or folders of images (the tracker offline)",
        robot=False,
    )
    p.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help="an image, a video (anything OpenCV decodes) or a folder of images",
    )
    p.add_argument(
        "--calibration",
        metavar="FILE",
        help="camera calibration (amscr camera-calibrate); default: the simulated rig's camera",
    )
    _add_tracker_options(p)

    c = add(
        "camera-calibrate",
        "calibrate a lab camera: lens from board images, rig frame from a zero-field frame",
        robot=False,
    )
    c.add_argument(
        "--zero-field",
        required=True,
        metavar="IMAGE",
        help="one frame of the straight robot at zero field, all of it and its clamp in view",
    )
    c.add_argument(
        "--board-images",
        nargs="+",
        metavar="IMAGE",
        help="checkerboard images for the intrinsics and lens distortion (at least 3 usable)",
    )
    c.add_argument("--board", metavar="COLSxROWS", help="inner corners of the board, e.g. 9x6")
    c.add_argument("--square-mm", type=float, metavar="MM", help="side of a board square, mm")
    c.add_argument(
        "--plane-image",
        metavar="IMAGE",
        help="the board lying flat on the jig (refines a tilted camera's plane)",
    )
    c.add_argument(
        "--free-length-mm",
        type=float,
        default=25.0,
        metavar="MM",
        help="robot's free length, clamp exit to tip, mm (default 25)",
    )
    c.add_argument(
        "--robot-width-mm",
        type=float,
        default=1.0,
        metavar="MM",
        help="robot's in-plane width, mm (default 1)",
    )
    c.add_argument(
        "--clamp-block-width-mm",
        type=float,
        default=6.0,
        metavar="MM",
        help="clamp block's width, mm (default 6)",
    )
    c.add_argument(
        "--clamp-block-length-mm",
        type=float,
        default=8.0,
        metavar="MM",
        help="clamp block's length, mm (default 8)",
    )
    c.add_argument(
        "--focal-px",
        type=float,
        metavar="PX",
        help="focal length without board images, px (default: the image width)",
    )
    c.add_argument("--out", required=True, metavar="FILE", help="calibration file to write")
    return {"track": run_track, "camera-calibrate": run_camera_calibrate}


__all__ = ["register", "run_camera_calibrate", "run_track"]
