"""Frame sources: images, folders, videos written here, looping, and the errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from amscr_ros.vision.errors import SourceError
from amscr_ros.vision.sources import SourceFrame, iter_sources, open_source

W, H = 64, 48


def frame_with(value: int) -> np.ndarray:
    """A BGR frame whose left half is ``value`` and right half dark (a video keeps it)."""
    img = np.zeros((H, W, 3), np.uint8)
    img[:, : W // 2] = value
    return img


def write_video(path: Path, values: list[int], fps: float = 10.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (W, H))
    assert writer.isOpened()
    for v in values:
        writer.write(frame_with(v))
    writer.release()
    return path


def level(frame: SourceFrame) -> float:
    return float(frame.image[:, : W // 4].mean())


def test_image_file(tmp_path: Path) -> None:
    img = np.arange(H * W, dtype=np.uint16).reshape(H, W).astype(np.uint8)
    path = tmp_path / "one.png"
    cv2.imwrite(str(path), img)
    with open_source(path) as src:
        assert src.kind == "image" and src.nominal_fps is None and src.name == str(path)
        frames = list(src)
    assert len(frames) == 1
    f = frames[0]
    assert f.source == str(path) and f.index == 0 and f.t_s is None
    assert f.image.dtype == np.uint8 and f.image.shape == (H, W)
    np.testing.assert_array_equal(f.image, img)


def test_image_16bit_and_alpha(tmp_path: Path) -> None:
    deep = (np.ones((H, W), np.uint16) * 4000).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "deep.png"), deep)
    rgba = np.zeros((H, W, 4), np.uint8)
    rgba[..., 1] = 200
    cv2.imwrite(str(tmp_path / "alpha.png"), rgba)
    [d] = list(open_source(tmp_path / "deep.png"))
    [a] = list(open_source(tmp_path / "alpha.png"))
    assert d.image.dtype == np.uint8 and d.image.max() == 255
    assert a.image.shape == (H, W, 3) and a.image[0, 0, 1] == 200


def test_folder_sorted_by_name(tmp_path: Path) -> None:
    for name, v in (("b.png", 20), ("a.png", 10), ("c.jpg", 30)):
        cv2.imwrite(str(tmp_path / name), np.full((H, W), v, np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    with open_source(tmp_path) as src:
        assert src.kind == "folder"
        frames = list(src)
    assert [Path(f.source).name for f in frames] == ["a.png", "b.png", "c.jpg"]
    assert [f.index for f in frames] == [0, 1, 2]
    assert [int(np.median(f.image)) for f in frames] == pytest.approx([10, 20, 30], abs=2)
    assert all(f.t_s is None for f in frames)


def test_video_written_here(tmp_path: Path) -> None:
    values = [40, 80, 120, 160, 200]
    path = write_video(tmp_path / "clip.avi", values, fps=10.0)
    with open_source(path) as src:
        assert src.kind == "video"
        assert src.nominal_fps == pytest.approx(10.0)
        frames = list(src)
        assert src.read() is None  # stays at the end
    assert [f.index for f in frames] == list(range(len(values)))
    assert [f.t_s for f in frames] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    assert all(f.source == str(path) for f in frames)
    assert all(f.image.shape == (H, W, 3) and f.image.dtype == np.uint8 for f in frames)
    assert [level(f) for f in frames] == pytest.approx(values, abs=8)


def test_video_loops(tmp_path: Path) -> None:
    values = [50, 150, 250]
    path = write_video(tmp_path / "loop.avi", values)
    src = open_source(path, loop=True)
    frames = [src.read() for _ in range(7)]
    src.close()
    src.close()  # safe twice
    assert src.read() is None
    assert all(f is not None for f in frames)
    assert [f.index for f in frames if f] == [0, 1, 2, 0, 1, 2, 0]
    assert [level(f) for f in frames if f] == pytest.approx([50, 150, 250] * 2 + [50], abs=8)


def test_folder_and_image_loop(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "a.png"), np.full((H, W), 7, np.uint8))
    with open_source(tmp_path / "a.png", loop=True) as src:
        got = [src.read() for _ in range(3)]
    assert [f.index for f in got if f] == [0, 0, 0]


def test_iter_sources_in_order(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "still.png"), np.full((H, W), 99, np.uint8))
    video = write_video(tmp_path / "v.avi", [60, 90])
    frames = list(iter_sources([tmp_path / "still.png", video]))
    assert [(Path(f.source).name, f.index) for f in frames] == [
        ("still.png", 0),
        ("v.avi", 0),
        ("v.avi", 1),
    ]


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match=r"nope\.avi does not exist"):
        open_source(tmp_path / "nope.avi")


def test_unreadable_video(tmp_path: Path) -> None:
    bad = tmp_path / "garbage.avi"
    bad.write_bytes(b"this is not a video at all" * 40)
    with pytest.raises(SourceError, match=r"garbage\.avi .*(video|frame)"):
        open_source(bad)


def test_unreadable_image(tmp_path: Path) -> None:
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(SourceError, match=r"broken\.png cannot be read"):
        open_source(bad)


def test_empty_folder(tmp_path: Path) -> None:
    (tmp_path / "readme.txt").write_text("x")
    with pytest.raises(SourceError, match="holds no images"):
        open_source(tmp_path)


def test_empty_spec() -> None:
    with pytest.raises(SourceError, match="empty frame source"):
        open_source("")


def test_device_that_does_not_open() -> None:
    with pytest.raises(SourceError, match=r"device /dev/video9\d cannot be opened"):
        open_source("97")


def test_source_error_is_input_error() -> None:
    from amscr_ros.errors import EXIT_INPUT, exit_status

    assert exit_status(SourceError("x")) == EXIT_INPUT
