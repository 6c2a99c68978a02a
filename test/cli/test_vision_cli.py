"""``amscr track`` and ``amscr camera-calibrate`` on frames rendered with a known truth.

The frames come from the lab renderer (amscr_ros.rig.camera_scene) with a known tip angle
or camera pose; the commands must recover it. Then the errors: one line, exit 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from amscr_ros.cli import EXIT_INPUT, EXIT_OK, main
from amscr_ros.rig.camera import DEFAULT_CAMERA, CameraSpec, arc_shape, shape_from_angles
from amscr_ros.rig.camera_effects import Background, CameraPose, Rod
from amscr_ros.rig.camera_scene import image_of_plane, render_frame
from amscr_ros.vision.geometry import image_angle

# tolerances of these tests (the benchmark measures the real accuracy)
TRACK_TOL_DEG = 0.5
VIDEO_TOL_DEG = 1.0  # MJPG-compressed frames
ROLL_TOL_DEG = 0.1
SCALE_RTOL = 0.005
CALIBRATED_TOL_DEG = 1.0

FRAME_KEYS = {"source", "index", "valid", "tip_deg", "confidence", "reason", "t_s"}
SUMMARY_KEYS = {"frames", "valid", "invalid", "median_tip_deg"}


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict | None, str]:
    code = main([*argv, "--json"])
    captured = capsys.readouterr()
    lines = [ln for ln in captured.out.splitlines() if ln.strip()]
    assert len(lines) <= 1, "--json prints exactly one object"
    return code, (json.loads(lines[0]) if lines else None), captured.err


def assert_refused(code: int, out: dict | None, err: str, words: str) -> None:
    assert code == EXIT_INPUT
    assert out is None
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("amscr: error:")
    assert words in lines[0], lines[0]
    assert "Traceback" not in err


def bent(tip_deg: float) -> np.ndarray:
    u = (np.arange(2000) + 0.5) / 2000
    return shape_from_angles(math.radians(tip_deg) * u**1.5)


def true_tip_deg(shape: np.ndarray) -> float:
    d = np.diff(shape, axis=0)
    return math.degrees(float(np.unwrap(np.arctan2(-d[:, 0], d[:, 1]))[-1]))


def render(shape: np.ndarray, camera: CameraSpec = DEFAULT_CAMERA, effects=(), seed=0):
    img = render_frame(shape, camera, list(effects), np.random.default_rng(seed), 0.0)
    assert img is not None
    return img


def write(path: Path, img: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), img)
    return path


# ------------------------------------------------------------------------ track
def test_track_images_recovers_the_tip(tmp_path, capsys):
    angles = (35.0, -80.0, 140.0)
    files = []
    for i, deg in enumerate(angles):
        files.append(str(write(tmp_path / f"f{i}.png", render(bent(deg), seed=i))))
    code, out, err = run(capsys, "track", *files)
    assert code == EXIT_OK, err
    assert out is not None
    assert [f["source"] for f in out["frames"]] == files
    for frame, deg in zip(out["frames"], angles, strict=True):
        assert frame["valid"], frame["reason"]
        assert frame["tip_deg"] == pytest.approx(true_tip_deg(bent(deg)), abs=TRACK_TOL_DEG)
        assert frame["reason"] is None and frame["t_s"] is None and frame["index"] == 0
    s = out["summary"]
    assert (s["frames"], s["valid"], s["invalid"]) == (3, 3, 0)
    assert s["median_tip_deg"] == pytest.approx(true_tip_deg(bent(35.0)), abs=TRACK_TOL_DEG)
    assert out["calibration"] is None


def test_track_json_keys_folder_and_video(tmp_path, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    write(folder / "b.png", render(bent(20.0)))
    write(folder / "a.png", np.full(DEFAULT_CAMERA.shape, 200, np.uint8))  # no robot
    angles = (10.0, 60.0, -45.0)
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(
        str(video),
        cv2.VideoWriter.fourcc(*"MJPG"),
        25.0,
        (DEFAULT_CAMERA.width_px, DEFAULT_CAMERA.height_px),
    )
    for deg in angles:
        writer.write(cv2.cvtColor(render(bent(deg)), cv2.COLOR_GRAY2BGR))
    writer.release()
    code, out, err = run(capsys, "track", str(folder), str(video))
    assert code == EXIT_OK, err
    assert out is not None
    assert {"frames", "summary", "calibration"} <= set(out)
    assert SUMMARY_KEYS <= set(out["summary"])
    frames = out["frames"]
    assert all(FRAME_KEYS <= set(f) for f in frames)
    assert [(Path(f["source"]).name, f["index"]) for f in frames] == [
        ("a.png", 0),
        ("b.png", 1),
        ("clip.avi", 0),
        ("clip.avi", 1),
        ("clip.avi", 2),
    ]
    blank = frames[0]
    assert blank["valid"] is False and blank["tip_deg"] is None and blank["reason"]
    assert frames[1]["valid"] and frames[1]["reason"] is None
    for f, deg in zip(frames[2:], angles, strict=True):
        assert f["valid"], f["reason"]
        assert f["tip_deg"] == pytest.approx(true_tip_deg(bent(deg)), abs=VIDEO_TOL_DEG)
    assert [f["t_s"] for f in frames[2:]] == pytest.approx([0.0, 0.04, 0.08])
    assert (out["summary"]["valid"], out["summary"]["invalid"]) == (4, 1)


def test_track_human_table(tmp_path, capsys):
    path = write(tmp_path / "one.png", render(bent(30.0)))
    assert main(["track", str(path)]) == EXIT_OK
    text = capsys.readouterr().out
    assert "one.png" in text and "1 frames: 1 valid, 0 invalid" in text


def test_track_options_are_flags(tmp_path, capsys):
    path = write(tmp_path / "flat.png", render(bent(50.0), effects=[Rod(end="flat")]))
    code, out, err = run(capsys, "track", str(path), "--tip-cap", "flat", "--polarity", "dark")
    assert code == EXIT_OK, err
    assert out is not None and out["options"]["tip_cap"] == "flat"
    assert out["frames"][0]["tip_deg"] == pytest.approx(true_tip_deg(bent(50.0)), abs=1.0)
    code, out, err = run(capsys, "track", str(path), "--fit-window-mm", "99")
    assert_refused(code, out, err, "--fit-window-mm")
    code, out, err = run(capsys, "track", str(path), "--tip-cap", "square")
    assert_refused(code, out, err, "--tip-cap")


def test_track_missing_file(tmp_path, capsys):
    good = write(tmp_path / "ok.png", render(bent(10.0)))
    code, out, err = run(capsys, "track", str(good), str(tmp_path / "missing.png"))
    assert_refused(code, out, err, "missing.png does not exist")


def test_track_unreadable_video(tmp_path, capsys):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42 this is not really a video" * 20)
    code, out, err = run(capsys, "track", str(bad))
    assert_refused(code, out, err, "broken.mp4")


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ({"camera": {"fx": 800}}, "is not a camera calibration"),
        ("not: [valid: yaml", "cannot be read"),
    ],
)
def test_track_wrong_calibration_file(tmp_path, capsys, content, words):
    frame = write(tmp_path / "f.png", render(bent(10.0)))
    cal = tmp_path / "cal.yaml"
    cal.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    code, out, err = run(capsys, "track", str(frame), "--calibration", str(cal))
    assert_refused(code, out, err, words)
    code, out, err = run(capsys, "track", str(frame), "--calibration", str(tmp_path / "no.yaml"))
    assert_refused(code, out, err, "does not exist")


# ------------------------------------------------------------- camera-calibrate
ROLLED = CameraSpec(px_per_mm=11.0, base_u_px=330.0, base_v_px=330.0)
POSE = CameraPose(roll_deg=1.8)


def pose_truth(camera: CameraSpec, pose: CameraPose) -> tuple[float, float, np.ndarray]:
    base, ahead = image_of_plane([[0.0, 0.0], [0.0, 1.0]], camera, pose)
    du, dv = ahead - base
    return math.degrees(image_angle(du, dv)), math.hypot(du, dv), base


def test_camera_calibrate_recovers_roll_and_scale_then_track(tmp_path, capsys):
    zero = write(tmp_path / "zero.png", render(arc_shape(0.0, n=400), ROLLED, [POSE, Rod()]))
    out_file = tmp_path / "cal" / "camera.yaml"
    code, out, err = run(
        capsys, "camera-calibrate", "--zero-field", str(zero), "--out", str(out_file)
    )
    assert code == EXIT_OK, err
    assert out is not None
    assert {"px_per_mm", "roll_deg", "base_px", "reprojection_error_px", "out"} <= set(out)
    roll, scale, base = pose_truth(ROLLED, POSE)
    assert out["roll_deg"] == pytest.approx(roll, abs=ROLL_TOL_DEG)
    assert out["px_per_mm"] == pytest.approx(scale, rel=SCALE_RTOL)
    assert math.hypot(out["base_px"][0] - base[0], out["base_px"][1] - base[1]) < 1.0
    assert out["reprojection_error_px"] is None  # no board images
    assert Path(out["out"]) == out_file and out_file.is_file()
    # the file drives the tracker: a bent frame of the same rolled camera
    frame = write(tmp_path / "bent.png", render(bent(70.0), ROLLED, [POSE, Rod()], seed=3))
    code, track, err = run(capsys, "track", str(frame), "--calibration", str(out_file))
    assert code == EXIT_OK, err
    assert track is not None and track["calibration"] == str(out_file)
    f = track["frames"][0]
    assert f["valid"], f["reason"]
    assert f["tip_deg"] == pytest.approx(true_tip_deg(bent(70.0)), abs=CALIBRATED_TOL_DEG)
    assert track["options"]["expected_length_mm"] == pytest.approx(25.0)
    # an --expected-length-mm given wins over the calibration's free length
    code, longer, err = run(
        capsys,
        "track",
        str(frame),
        "--calibration",
        str(out_file),
        "--expected-length-mm",
        "40",
    )
    assert longer is not None and longer["options"]["expected_length_mm"] == 40.0
    assert not longer["frames"][0]["valid"] and "40" in longer["frames"][0]["reason"]
    # without the calibration the roll (and the other scale) is not taken out
    code, plain, err = run(capsys, "track", str(frame))
    assert plain is not None
    g = plain["frames"][0]
    assert not g["valid"] or abs(g["tip_deg"] - true_tip_deg(bent(70.0))) > 1.0


def test_camera_calibrate_with_board_images(tmp_path, capsys):
    images = []
    for i, (tilt, axis, roll) in enumerate([(0, 0, 0), (20, 0, 5), (20, 90, -5), (20, 180, 8)]):
        board = Background(
            kind="checkerboard", pitch_mm=2.0, offset_x_mm=-13.0 - i, offset_y_mm=12.0 + i
        )
        pose = CameraPose(roll_deg=roll, tilt_deg=tilt, tilt_axis_deg=axis)
        img = render(arc_shape(0.0, n=20), DEFAULT_CAMERA, [pose, board], seed=i)
        images.append(str(write(tmp_path / f"board{i}.png", img)))
    zero = write(tmp_path / "zero.png", render(arc_shape(0.0, n=400), effects=[Rod()]))
    code, out, err = run(
        capsys,
        "camera-calibrate",
        "--zero-field",
        str(zero),
        "--board-images",
        *images,
        "--board",
        "9x6",
        "--square-mm",
        "2",
        "--out",
        str(tmp_path / "cal.yaml"),
    )
    assert code == EXIT_OK, err
    assert out is not None
    assert out["board_images_used"] == 4
    assert 0.0 < out["reprojection_error_px"] < 0.5
    assert out["focal_px"] == pytest.approx(DEFAULT_CAMERA.focal_px, rel=0.05)
    roll, scale, _ = pose_truth(DEFAULT_CAMERA, CameraPose())
    assert out["roll_deg"] == pytest.approx(roll, abs=ROLL_TOL_DEG)
    assert out["px_per_mm"] == pytest.approx(scale, rel=SCALE_RTOL)


def test_camera_calibrate_refuses_bad_input(tmp_path, capsys):
    blank = write(tmp_path / "blank.png", np.full(DEFAULT_CAMERA.shape, 200, np.uint8))
    out_file = tmp_path / "cal.yaml"
    code, out, err = run(
        capsys, "camera-calibrate", "--zero-field", str(blank), "--out", str(out_file)
    )
    assert_refused(code, out, err, "no robot found")
    assert not out_file.exists()
    curved = write(tmp_path / "curved.png", render(bent(40.0), effects=[Rod()]))
    code, out, err = run(
        capsys, "camera-calibrate", "--zero-field", str(curved), "--out", str(out_file)
    )
    assert_refused(code, out, err, "not straight")
    zero = write(tmp_path / "zero.png", render(arc_shape(0.0, n=400), effects=[Rod()]))
    for extra, words in (
        (["--free-length-mm", "60"], "wide"),
        (["--free-length-mm", "-1"], "--free-length-mm must be a positive number"),
        (["--board-images", str(zero)], "need --board COLSxROWS"),
        (["--board-images", str(zero), "--board", "9by6", "--square-mm", "2"], "COLSxROWS"),
        (["--plane-image", str(zero), "--board", "9x6", "--square-mm", "2"], "not found"),
    ):
        code, out, err = run(
            capsys, "camera-calibrate", "--zero-field", str(zero), "--out", str(out_file), *extra
        )
        assert_refused(code, out, err, words)
    code, out, err = run(
        capsys, "camera-calibrate", "--zero-field", str(tmp_path / "nope.png"), "--out", "x.yaml"
    )
    assert_refused(code, out, err, "nope.png does not exist")
