"""Frame sources: camera frames from image files, folders, videos and V4L2 devices.

:func:`open_source` turns what a user names (a path or a device) into a
:class:`FrameSource`, an iterable and context manager of :class:`SourceFrame`;
:func:`iter_sources` chains several. Everything is read through OpenCV
(``cv2.imread``, ``cv2.VideoCapture``); nothing here knows of ROS, so the ``camera``
node and ``amscr track`` read frames the same way.

What a spec is:

- an image file (:data:`IMAGE_SUFFIXES`): one frame, ``t_s`` None;
- a folder: its image files sorted by name, one frame each (``source`` is the file,
  ``index`` its place in the folder), ``t_s`` None;
- any other file: a video (whatever ``cv2.VideoCapture`` decodes), ``t_s`` =
  ``index / fps`` when the file gives its rate;
- ``/dev/videoN`` or a bare integer (``"0"``): a V4L2 device; ``t_s`` is the time since
  the source was opened (monotonic clock), s.

Bad input (a missing path, a video that does not decode, an empty folder, a device that
does not open) raises :class:`~amscr_ros.vision.errors.SourceError` with one line; a
device that stops delivering frames raises
:class:`~amscr_ros.vision.errors.SourceLost` from :meth:`FrameSource.read`.
"""

from __future__ import annotations

import re
import stat
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.errors import SourceError, SourceLost

__all__ = [
    "IMAGE_SUFFIXES",
    "FrameSource",
    "SourceError",
    "SourceFrame",
    "SourceLost",
    "iter_sources",
    "open_source",
    "read_frame_file",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
"""File name endings read as still images (case-insensitive); anything else is a video."""

SourceKind = Literal["image", "video", "folder", "device"]

_DEVICE = re.compile(r"^(?:/dev/video(\d+)|(\d+))$")


@dataclass(frozen=True)
class SourceFrame:
    """One frame and where it came from.

    Parameters
    ----------
    source : str
        The file (image or video) or device the frame came from.
    index : int
        0-based index within its source (for a folder: the image's place in it; a
        looping file starts again at 0).
    image : ndarray of uint8, shape (H, W) or (H, W, 3)
        The frame, mono or BGR, as OpenCV gives it (16-bit images scaled to 8 bits,
        alpha dropped).
    t_s : float or None
        Time of the frame in the video, s (devices: since the source was opened); None
        for still images.
    """

    source: str
    index: int
    image: NDArray[np.uint8]
    t_s: float | None


def read_frame_file(path: str | Path) -> NDArray[np.uint8]:
    """An image file as uint8, grey (H, W) or BGR (H, W, 3).

    Raises
    ------
    SourceError
        The file does not exist or is not an image OpenCV decodes.
    """
    p = Path(path)
    if not p.is_file():
        raise SourceError(f"image {p} does not exist")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise SourceError(f"image {p} cannot be read (not an image OpenCV decodes)")
    return _as_uint8(img)


def _as_uint8(img: NDArray[Any]) -> NDArray[np.uint8]:
    if img.dtype != np.uint8:
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    elif img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    return np.ascontiguousarray(img, dtype=np.uint8)


class FrameSource:
    """Frames from one source, in order; a context manager and an iterable.

    Made by :func:`open_source`. ``read()`` gives the next :class:`SourceFrame` or None
    at the end of a file (never None for a looping file or a device); ``close()`` is
    safe to call twice.

    Attributes
    ----------
    kind : {"image", "video", "folder", "device"}
        What the source is.
    name : str
        The spec the user gave.
    nominal_fps : float or None
        The video's or device's own frame rate, Hz; None for stills or when unknown.
    """

    kind: SourceKind
    name: str
    nominal_fps: float | None = None

    def __init__(self, name: str) -> None:
        self.name = name
        self._closed = False

    def read(self) -> SourceFrame | None:
        """The next frame, or None at the end of a file."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the file or device (safe twice)."""
        self._closed = True

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def __iter__(self) -> Iterator[SourceFrame]:
        while True:
            frame = self.read()
            if frame is None:
                return
            yield frame

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class _Stills(FrameSource):
    """One image file or a folder of them."""

    def __init__(self, name: str, kind: SourceKind, files: Sequence[Path], loop: bool) -> None:
        super().__init__(name)
        self.kind = kind
        self._files = list(files)
        self._loop = loop
        self._next = 0

    def read(self) -> SourceFrame | None:
        if self._closed:
            return None
        if self._next >= len(self._files):
            if not self._loop:
                return None
            self._next = 0
        i = self._next
        self._next += 1
        path = self._files[i]
        return SourceFrame(str(path), i, read_frame_file(path), None)


class _Capture(FrameSource):
    """A video file or a device through ``cv2.VideoCapture``."""

    def __init__(self, name: str, kind: SourceKind, target: str | int, loop: bool) -> None:
        super().__init__(name)
        self.kind = kind
        self._target = target
        self._loop = loop and kind == "video"
        self._source = f"/dev/video{target}" if isinstance(target, int) else str(target)
        self._cap = self._open()
        fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.nominal_fps = fps if np.isfinite(fps) and 0.0 < fps < 10000.0 else None
        self._index = 0
        self._t0 = time.monotonic()
        # the first frame is read now: a file that opens but does not decode is bad input
        self._pending: NDArray[np.uint8] | None = self._grab()
        if self._pending is None:
            self._cap.release()
            what = "video" if kind == "video" else "device"
            raise SourceError(f"{what} {self._source} opened but gives no frame")

    def _open(self) -> Any:
        if isinstance(self._target, int):
            cap = cv2.VideoCapture(self._target, cv2.CAP_V4L2)
        else:
            cap = cv2.VideoCapture(self._target)
        if not cap.isOpened():
            cap.release()
            if self.kind == "device":
                raise SourceError(f"device {self._source} cannot be opened")
            raise SourceError(
                f"{self._source} cannot be opened as a video (not a format OpenCV decodes)"
            )
        return cap

    def _grab(self) -> NDArray[np.uint8] | None:
        ok, img = self._cap.read()
        if not ok or img is None or img.size == 0:
            return None
        return _as_uint8(img)

    def read(self) -> SourceFrame | None:
        if self._closed:
            return None
        img, self._pending = self._pending, None
        if img is None:
            img = self._grab()
        if img is None and self._loop and self._index > 0:
            self._cap.release()
            self._cap = self._open()
            self._index = 0
            img = self._grab()
        if img is None:
            if self.kind == "device":
                raise SourceLost(f"device {self._source} stopped delivering frames")
            return None
        i = self._index
        self._index += 1
        if self.kind == "device":
            t: float | None = time.monotonic() - self._t0
        else:
            t = i / self.nominal_fps if self.nominal_fps else None
        return SourceFrame(self._source, i, img, t)

    def close(self) -> None:
        if not self._closed:
            self._cap.release()
        super().close()


def _is_image(path: Path) -> bool:
    return path.suffix.lower() in IMAGE_SUFFIXES


def open_source(spec: str | Path, *, loop: bool = False) -> FrameSource:
    """Open an image, a folder of images, a video file or a V4L2 device.

    Parameters
    ----------
    spec : str or Path
        An image file (:data:`IMAGE_SUFFIXES`), a folder of images (sorted by name), a
        video file (anything ``cv2.VideoCapture`` opens) or a device (``/dev/videoN``
        or a bare index such as ``"0"``).
    loop : bool
        Start files again at the end (a camera replaying a file); never devices.

    Returns
    -------
    FrameSource

    Raises
    ------
    SourceError
        The path does not exist, is of an unknown kind, is a folder without images, a
        video that does not decode, or a device that cannot be opened.
    """
    name = str(spec)
    if not name.strip():
        raise SourceError("empty frame source: give an image, a video, a folder or a device")
    m = _DEVICE.match(name) if isinstance(spec, str) else None
    if m is not None and (m.group(2) is not None or not Path(name).is_file()):
        index = int(m.group(1) if m.group(1) is not None else m.group(2))
        return _Capture(name, "device", index, loop=False)
    path = Path(spec)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise SourceError(f"frame source {path} does not exist") from None
    except OSError as err:
        raise SourceError(f"frame source {path} cannot be read: {err.strerror}") from err
    if stat.S_ISDIR(mode):
        files = sorted((p for p in path.iterdir() if p.is_file() and _is_image(p)), key=str)
        if not files:
            raise SourceError(f"folder {path} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        return _Stills(name, "folder", files, loop)
    if stat.S_ISCHR(mode):
        return _Capture(name, "device", name, loop=False)
    if not stat.S_ISREG(mode):
        raise SourceError(
            f"frame source {path} is of an unknown kind (not a file, folder or device)"
        )
    if _is_image(path):
        read_frame_file(path)  # bad input now, not at the first read
        return _Stills(name, "image", [path], loop)
    return _Capture(name, "video", str(path), loop)


def iter_sources(specs: Sequence[str | Path]) -> Iterator[SourceFrame]:
    """The frames of several sources, one after the other (each opened and closed).

    Raises
    ------
    SourceError
        As :func:`open_source`, when a source's turn comes.
    """
    for spec in specs:
        with open_source(spec) as source:
            yield from source
